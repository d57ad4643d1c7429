"""zarr -> Robomimic HDF5 conversion: the arrays survive the round trip exactly; bad input exits non-zero."""

from __future__ import annotations

import numpy as np

from ejax.data import convert, robomimic_hdf5, zarr_replay


def test_roundtrip_synthetic(write_replay_zarr, tmp_path):
  rng = np.random.RandomState(0)
  data = {"state": rng.normal(size=(9, 5)).astype(np.float32),
          "keypoint": rng.normal(size=(9, 9, 2)).astype(np.float32),
          "action": rng.normal(size=(9, 2)).astype(np.float32)}
  src = write_replay_zarr(data, [2, 6, 9])
  summary = convert.convert(src, tmp_path / "out.hdf5", ["keypoint", "state"], "action")
  assert summary["episodes"] == 3 and summary["steps"] == 9
  ds = robomimic_hdf5.read(tmp_path / "out.hdf5", ["keypoint", "state"], optional=["dones"])
  assert ds.episode_names == ("demo_0", "demo_1", "demo_2")
  np.testing.assert_array_equal(ds.episode_ends, [2, 6, 9])
  np.testing.assert_array_equal(ds.data["dones"], [0, 1, 0, 0, 0, 1, 0, 0, 1])
  for key in ("keypoint", "state"):
    assert ds.data[f"obs/{key}"].dtype == np.float32
    np.testing.assert_array_equal(ds.data[f"obs/{key}"], data[key])
  np.testing.assert_array_equal(ds.data["actions"], data["action"])
  assert ds.meta["env_args"]["converted_from"].endswith("replay.zarr")


def test_frames_convert_to_compressed_uint8_and_feed_the_image_loader(write_replay_zarr, tmp_path):
  """DP stores img as 0..255 floats; the HDF5 holds them as gzip'd uint8 the image loader reads."""
  import h5py
  import ml_collections

  from ejax.data import images
  rng = np.random.RandomState(1)
  img = rng.randint(0, 256, size=(9, 12, 12, 3)).astype(np.float32)
  data = {"img": img, "state": rng.normal(size=(9, 5)).astype(np.float32),
          "action": rng.normal(size=(9, 2)).astype(np.float32)}
  dst = tmp_path / "img.hdf5"
  convert.convert(write_replay_zarr(data, [4, 9]), dst, ["img", "state"], "action")
  with h5py.File(dst) as f:
    assert f["data/demo_1/obs/img"].dtype == np.uint8 and f["data/demo_1/obs/img"].compression == "gzip"
    assert f["data/demo_1/obs/img"].chunks == (5, 12, 12, 3)  # whole frames per chunk
  cfg = ml_collections.ConfigDict({"format": "robomimic_hdf5", "path": str(dst), "image_key": "img",
                                   "action_key": "actions", "filter_key": ""})
  np.testing.assert_array_equal(images.read_frames(cfg, [1]), img[4:].astype(np.uint8))


def test_roundtrip_pusht_lowdim(pusht_zarr, tmp_path):
  dst = tmp_path / "pusht.hdf5"
  assert convert.main([str(pusht_zarr), str(dst), "--obs-keys", "keypoint", "state", "--no-progress"]) == 0
  src = zarr_replay.read(pusht_zarr, ["keypoint", "state", "action"])
  ds = robomimic_hdf5.read(dst, ["keypoint", "state"])
  assert ds.num_episodes == 206 and ds.episode_names[10] == "demo_10"
  np.testing.assert_array_equal(ds.episode_ends, src.episode_ends)
  np.testing.assert_array_equal(ds.data["obs/keypoint"], src.data["keypoint"])
  np.testing.assert_array_equal(ds.data["obs/state"], src.data["state"])
  np.testing.assert_array_equal(ds.data["actions"], src.data["action"])


def test_cli_bad_input_exits_nonzero(write_replay_zarr, tmp_path, capsys):
  assert convert.main([str(tmp_path / "missing.zarr"), str(tmp_path / "o.hdf5")]) == 2
  assert "missing.zarr" in capsys.readouterr().err
  zeros = lambda *shape: np.zeros(shape, np.float32)
  src = write_replay_zarr({"state": zeros(4, 5), "action": zeros(4, 2)}, [4])
  assert convert.main([str(src), str(tmp_path / "o.hdf5"), "--obs-keys", "keypoint", "--no-progress"]) == 2
  err = capsys.readouterr().err
  assert "data/keypoint" in err and "['action', 'state']" in err
  assert not (tmp_path / "o.hdf5").exists()
