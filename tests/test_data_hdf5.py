"""Robomimic HDF5 reader and writer: full and minimal layouts, numeric demo order, bad files."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

from ejax.data import episodes, errors, robomimic_hdf5


def _episodes(lengths=(4, 6, 5), seed=0, extras=True):
  rng = np.random.RandomState(seed)
  out = []
  for n in lengths:
    ep = {
        "actions": rng.uniform(-1, 1, (n, 7)).astype(np.float32),
        "obs/robot0_eef_pos": rng.normal(size=(n, 3)).astype(np.float32),
        "obs/object": rng.normal(size=(n, 10)).astype(np.float32),
    }
    if extras:
      ep["states"] = rng.normal(size=(n, 32))
      ep["next_obs/robot0_eef_pos"] = rng.normal(size=(n, 3)).astype(np.float32)
      ep["next_obs/object"] = rng.normal(size=(n, 10)).astype(np.float32)
      ep["rewards"] = (np.arange(n) == n - 1).astype(np.float64)
      ep["dones"] = (np.arange(n) == n - 1).astype(np.int64)
    out.append(ep)
  return out


def _write_full(path, lengths=(4, 6, 5), names=None):
  ds = episodes.from_episodes(_episodes(lengths), "test")
  names = names or [f"demo_{i}" for i in range(len(lengths))]
  env_args = {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}}
  masks = {"train": names[:-1], "valid": names[-1:]}
  robomimic_hdf5.write(path, ds, env_args=env_args, masks=masks, demo_names=names)
  return ds, names


def test_full_layout_roundtrip(tmp_path):
  path = tmp_path / "full.hdf5"
  src, names = _write_full(path)
  with h5py.File(path, "r") as f:  # the layout itself, as Robomimic tools expect it
    assert f["data"].attrs["total"] == 15
    assert json.loads(f["data"].attrs["env_args"])["env_name"] == "Lift"
    assert f["data/demo_1"].attrs["num_samples"] == 6
    assert f["mask/train"].dtype.kind == "S" and list(f["mask/valid"][()]) == [b"demo_2"]
    assert f["data/demo_0/obs/object"].shape == (4, 10)
  ds = robomimic_hdf5.read(path, ["robot0_eef_pos", "object"], next_obs=True,
                           optional=["states", "rewards", "dones"])
  for key in src.data:
    np.testing.assert_array_equal(ds.data[key], src.data[key])
  assert ds.episode_names == tuple(names)
  assert ds.meta["env_args"]["env_kwargs"] == {"control_freq": 20}
  assert ds.meta["masks"] == ["train", "valid"] and ds.meta["total"] == 15
  assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_filter_key_and_numeric_order(tmp_path):
  path = tmp_path / "order.hdf5"
  names = ["demo_10", "demo_2", "demo_1"]
  src, _ = _write_full(path, lengths=(3, 4, 5), names=names)
  ds = robomimic_hdf5.read(path, ["object"])
  assert ds.episode_names == ("demo_1", "demo_2", "demo_10")
  np.testing.assert_array_equal(ds.lengths, [5, 4, 3])
  np.testing.assert_array_equal(ds.episode(2)["obs/object"], src.episode(0)["obs/object"])
  train = robomimic_hdf5.read(path, ["object"], filter_key="mask/train")  # demo_10, demo_2
  assert train.episode_names == ("demo_2", "demo_10")
  assert robomimic_hdf5.read(path, ["object"], filter_key="valid").episode_names == ("demo_1",)


def test_minimal_file_single_state_key(tmp_path):
  """A file in the wild: only obs/state and actions; no states, env_args, masks, rewards or attrs."""
  path = tmp_path / "minimal.hdf5"
  rng = np.random.RandomState(1)
  with h5py.File(path, "w") as f:
    for i, n in enumerate((7, 3)):
      f.create_dataset(f"data/demo_{i}/obs/state", data=rng.normal(size=(n, 5)))
      f.create_dataset(f"data/demo_{i}/actions", data=rng.normal(size=(n, 2)))
  ds = robomimic_hdf5.read(path, ["state"], optional=["states", "rewards", "dones"])
  assert sorted(ds.data) == ["actions", "obs/state"]
  np.testing.assert_array_equal(ds.lengths, [7, 3])
  assert ds.meta == {"env_args": None, "total": None, "masks": []}
  with pytest.raises(errors.DataError, match=r"masks in the file: none"):
    robomimic_hdf5.read(path, ["state"], filter_key="mask/train")


def test_writer_fills_rewards_and_dones(tmp_path):
  ds = episodes.from_episodes(_episodes((3, 2), extras=False), "test")
  path = robomimic_hdf5.write(tmp_path / "w.hdf5", ds)
  back = robomimic_hdf5.read(path, ["object"], optional=["rewards", "dones"])
  np.testing.assert_array_equal(back.data["dones"], [0, 0, 1, 0, 1])
  np.testing.assert_array_equal(back.data["rewards"], np.zeros(5))


def test_writer_is_atomic(tmp_path):
  path = tmp_path / "keep.hdf5"
  _write_full(path)
  before = path.read_bytes()
  bad = episodes.from_episodes(_episodes((3,), extras=False), "test")
  with pytest.raises(ValueError, match="not written"):
    robomimic_hdf5.write(path, bad, masks={"train": ["demo_9"]})
  bad.data["actions"][1, 0] = np.nan  # fails validation before any byte is written
  with pytest.raises(errors.DataError, match="finite"):
    robomimic_hdf5.write(path, bad)
  assert path.read_bytes() == before
  assert sorted(os.listdir(tmp_path)) == ["keep.hdf5"]


def _raises(parts, fn, *args, **kwargs) -> errors.DataError:
  with pytest.raises(errors.DataError) as info:
    fn(*args, **kwargs)
  for part in parts:
    assert part in str(info.value), (part, str(info.value))
  return info.value


def test_missing_file(tmp_path):
  _raises(["nope.hdf5", "does not exist"], robomimic_hdf5.read, tmp_path / "nope.hdf5", ["state"])


def test_not_hdf5(tmp_path):
  path = tmp_path / "text.hdf5"
  path.write_text("not an hdf5 file\n" * 100)
  _raises(["text.hdf5", "not HDF5 or truncated"], robomimic_hdf5.read, path, ["object"])


def test_truncated_file(tmp_path):
  path = tmp_path / "cut.hdf5"
  _write_full(path)
  size = os.path.getsize(path)
  with open(path, "r+b") as f:
    f.truncate(size // 2)
  _raises(["cut.hdf5"], robomimic_hdf5.read, path, ["object"])


def test_missing_obs_key_lists_existing(tmp_path):
  path = tmp_path / "full.hdf5"
  _write_full(path)
  e = _raises(["obs/robot0_eef_quat", "demo_0", "['object', 'robot0_eef_pos']"], robomimic_hdf5.read, path,
              ["robot0_eef_quat"])
  assert e.episode == "demo_0" and e.key == "obs/robot0_eef_quat"


def test_missing_filter_key_lists_masks(tmp_path):
  path = tmp_path / "full.hdf5"
  _write_full(path)
  _raises(["mask/20_percent", "['train', 'valid']"], robomimic_hdf5.read, path, ["object"],
          filter_key="mask/20_percent")


def test_missing_next_obs_when_asked(tmp_path):
  ds = episodes.from_episodes(_episodes((3,), extras=False), "test")
  path = robomimic_hdf5.write(tmp_path / "w.hdf5", ds)
  _raises(["next_obs/object", "demo_0"], robomimic_hdf5.read, path, ["object"], next_obs=True)


def _write_raw(path, demos):
  with h5py.File(path, "w") as f:
    for name, arrays in demos.items():
      for key, value in arrays.items():
        f.create_dataset(f"data/{name}/{key}", data=value)


def test_lengths_disagree_within_demo(tmp_path):
  path = tmp_path / "len.hdf5"
  _write_raw(path, {"demo_0": {"actions": np.zeros((4, 2)), "obs/state": np.zeros((4, 5))},
                    "demo_1": {"actions": np.zeros((5, 2)), "obs/state": np.zeros((6, 5))}})
  e = _raises(["demo_1", "obs/state", "expected 5 steps"], robomimic_hdf5.read, path, ["state"])
  assert e.key == "obs/state"


def test_empty_demo(tmp_path):
  path = tmp_path / "empty.hdf5"
  _write_raw(path, {"demo_0": {"actions": np.zeros((4, 2)), "obs/state": np.zeros((4, 5))},
                    "demo_1": {"actions": np.zeros((0, 2)), "obs/state": np.zeros((0, 5))}})
  _raises(["demo_1", "0 steps"], robomimic_hdf5.read, path, ["state"])


@pytest.mark.parametrize("key,bad", [("actions", np.nan), ("obs/state", np.inf)])
def test_non_finite(tmp_path, key, bad):
  path = tmp_path / "nan.hdf5"
  arrays = {"actions": np.zeros((4, 2)), "obs/state": np.zeros((4, 5))}
  arrays[key] = arrays[key].copy()
  arrays[key][2, 1] = bad
  _write_raw(path, {"demo_0": {"actions": np.zeros((3, 2)), "obs/state": np.zeros((3, 5))}, "demo_3": arrays})
  e = _raises(["demo_3", key, "finite", "step 2"], robomimic_hdf5.read, path, ["state"])
  assert e.key == key


def test_num_samples_mismatch(tmp_path):
  path = tmp_path / "n.hdf5"
  _write_raw(path, {"demo_0": {"actions": np.zeros((4, 2)), "obs/state": np.zeros((4, 5))}})
  with h5py.File(path, "a") as f:
    f["data/demo_0"].attrs["num_samples"] = 9
  _raises(["demo_0", "num_samples"], robomimic_hdf5.read, path, ["state"])


def test_written_file_has_the_usual_permissions(tmp_path):
  """The atomic temp file is created 0600; the finished file gets 0666 minus the umask, as open() would."""
  ds = episodes.Dataset(data={"obs/x": np.zeros((3, 2), np.float32), "actions": np.zeros((3, 2), np.float32)},
                        episode_ends=np.array([3]), source="test")
  path = robomimic_hdf5.write(tmp_path / "d.hdf5", ds)
  umask = os.umask(0)
  os.umask(umask)
  assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask
