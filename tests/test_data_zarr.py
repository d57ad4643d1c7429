"""Diffusion Policy zarr replay buffer reader: the real PushT set, and every kind of bad store."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from ejax.data import errors, zarr_replay

LOWDIM = ["state", "action", "keypoint", "n_contacts"]


def _small(n_steps=12, ends=(5, 12)):
  rng = np.random.RandomState(0)
  data = {
      "state": rng.uniform(0, 512, (n_steps, 5)).astype(np.float32),
      "action": rng.uniform(12, 511, (n_steps, 2)).astype(np.float32),
      "keypoint": rng.uniform(0, 512, (n_steps, 9, 2)).astype(np.float32),
  }
  return data, np.asarray(ends)


def test_pusht_lowdim_facts(pusht_zarr):
  ds = zarr_replay.read(pusht_zarr, LOWDIM)
  assert ds.num_episodes == 206 and ds.num_steps == 25650
  assert ds.lengths.min() == 49 and ds.lengths.max() == 246
  assert ds.data["state"].shape == (25650, 5) and ds.data["action"].shape == (25650, 2)
  assert ds.data["keypoint"].shape == (25650, 9, 2) and ds.data["n_contacts"].shape == (25650, 1)
  assert all(a.dtype == np.float32 for a in ds.data.values())
  assert ds.data["action"].min() == 12.0 and ds.data["action"].max() == 511.0
  assert 0 <= ds.data["n_contacts"].min() and ds.data["n_contacts"].max() <= 2
  assert ds.data["state"][:, 4].min() >= 0 and ds.data["state"][:, 4].max() < 2 * np.pi
  assert sorted(zarr_replay.list_keys(pusht_zarr)) == ["action", "img", "keypoint", "n_contacts", "state"]
  np.testing.assert_array_equal(ds.episode(1)["action"], ds.data["action"][161:279])


def test_pusht_img_uint8_on_a_few_episodes(pusht_zarr):
  ds = zarr_replay.read(pusht_zarr, ["img", "state"], uint8_keys=["img"], episodes=slice(2, 4))
  ends = zarr_replay.read(pusht_zarr, ["action"]).episode_ends
  n = int(ends[3] - ends[1])
  assert ds.num_episodes == 2 and ds.num_steps == n
  assert ds.data["img"].shape == (n, 96, 96, 3) and ds.data["img"].dtype == np.uint8
  raw = zarr_replay.read(pusht_zarr, ["img"], episodes=[2]).data["img"]
  assert raw.dtype == np.float32 and raw.max() > 1.0  # stored as 0..255, not 0..1
  np.testing.assert_array_equal(ds.data["img"][: len(raw)], np.rint(raw).astype(np.uint8))
  np.testing.assert_array_equal(ds.data["state"], zarr_replay.read(pusht_zarr, ["state"]).data["state"][
      ends[1]:ends[3]])


def test_small_store_roundtrip(write_replay_zarr):
  data, ends = _small()
  ds = zarr_replay.read(write_replay_zarr(data, ends), ["keypoint", "action"])
  np.testing.assert_array_equal(ds.data["keypoint"], data["keypoint"])
  np.testing.assert_array_equal(ds.episode_ends, ends)
  sub = zarr_replay.read(write_replay_zarr(data, ends, "b.zarr"), ["action"], episodes=[1])
  np.testing.assert_array_equal(sub.data["action"], data["action"][5:])


def _raises(match_parts, fn, *args, **kwargs) -> errors.DataError:
  with pytest.raises(errors.DataError) as info:
    fn(*args, **kwargs)
  for part in match_parts:
    assert part in str(info.value), (part, str(info.value))
  return info.value


def test_missing_file(tmp_path):
  missing = tmp_path / "none.zarr"
  _raises([str(missing), "does not exist"], zarr_replay.read, missing, ["action"])


def test_not_a_replay_buffer(tmp_path):
  (tmp_path / "plain").mkdir()
  _raises(["plain"], zarr_replay.read, tmp_path / "plain", ["action"])


def test_missing_key_lists_existing(write_replay_zarr):
  data, ends = _small()
  e = _raises(["data/agent_pos", "['action', 'keypoint', 'state']"], zarr_replay.read,
              write_replay_zarr(data, ends), ["agent_pos"])
  assert e.key == "data/agent_pos"


def test_arrays_disagree_in_length(write_replay_zarr):
  data, ends = _small()
  data["action"] = data["action"][:-1]
  _raises(["data/action", "expected 12 steps"], zarr_replay.read, write_replay_zarr(data, ends),
          ["state", "action"])


def test_last_end_not_array_length(write_replay_zarr):
  data, _ = _small()
  _raises(["data/state", "expected 10 steps"], zarr_replay.read, write_replay_zarr(data, [5, 10]), ["state"])


def test_episode_ends_not_increasing(write_replay_zarr):
  data, _ = _small()
  e = _raises(["meta/episode_ends", "strictly increase", "episode 2"], zarr_replay.read,
              write_replay_zarr(data, [5, 9, 7, 12]), ["state"])
  assert e.episode == 2


def test_empty_episode(write_replay_zarr):
  data, _ = _small()
  _raises(["episode 1", "0 steps"], zarr_replay.read, write_replay_zarr(data, [5, 5, 12]), ["state"])


@pytest.mark.parametrize("key,bad", [("action", np.nan), ("keypoint", np.inf), ("state", -np.inf)])
def test_non_finite(write_replay_zarr, key, bad):
  data, ends = _small()
  data[key].reshape(12, -1)[7, 1] = bad
  e = _raises([f"key '{key}'", "episode 1", "finite", "step 2 of the episode"], zarr_replay.read,
              write_replay_zarr(data, ends), ["state", "action", "keypoint"])
  assert e.key == key and e.episode == "1"


def test_corrupt_chunk(write_replay_zarr):
  data, ends = _small()
  path = write_replay_zarr(data, ends)
  with open(path / "data" / "action" / "1.0", "r+b") as f:
    f.write(b"\xff" * 16)
  _raises([str(path), "data/action", "corrupt"], zarr_replay.read, path, ["state", "action"])


def test_truncated_chunk(write_replay_zarr):
  data, ends = _small()
  path = write_replay_zarr(data, ends)
  chunk = path / "data" / "keypoint" / "2.0.0"
  with open(chunk, "r+b") as f:
    f.truncate(os.path.getsize(chunk) // 2)
  _raises(["data/keypoint", "corrupt or truncated"], zarr_replay.read, path, ["keypoint"])


def test_missing_chunk_file(write_replay_zarr):
  data, ends = _small()
  path = write_replay_zarr(data, ends)
  os.remove(path / "data" / "state" / "1.0")
  _raises(["data/state", "truncated"], zarr_replay.read, path, ["state"])


def test_missing_chunks_allowed_when_written_sparse(write_replay_zarr):
  data, ends = _small()
  data["state"][4:8] = 0.0  # one all-zero chunk: zarr 3 skips it when write_empty_chunks=False
  path = write_replay_zarr(data, ends, empty_chunks=False)
  _raises(["data/state", "allow_missing_chunks"], zarr_replay.read, path, ["state"])
  ds = zarr_replay.read(path, ["state"], allow_missing_chunks=True)
  np.testing.assert_array_equal(ds.data["state"], data["state"])


def test_missing_episode_ends(write_replay_zarr):
  data, ends = _small()
  path = write_replay_zarr(data, ends)
  shutil.rmtree(path / "meta" / "episode_ends")
  _raises(["meta/episode_ends"], zarr_replay.read, path, ["state"])


def test_uint8_out_of_range(write_replay_zarr):
  img = np.full((12, 4, 4, 3), 100.0, np.float32)
  img[6, 0, 0, 0] = 300.0
  _raises(["data/img", "0..255"], zarr_replay.read, write_replay_zarr({"img": img}, [5, 12]), ["img"],
          uint8_keys=["img"])
