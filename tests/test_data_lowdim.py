"""lowdim.build: the trainer's data entry point, on real PushT and on a Robomimic file."""

from __future__ import annotations

import json

import ml_collections
import numpy as np
import pytest

from ejax.data import episodes, errors, lowdim, normalize, robomimic_hdf5, sequence, windows


def _pusht_cfg(path, **overrides):
  cfg = ml_collections.ConfigDict(dict(
      format="zarr", path=str(path), obs_keys=("keypoint", "state[0:2]"), action_key="action",
      obs_horizon=2, horizon=16, n_action_steps=8, val_ratio=0.02, max_train_episodes=90, split_seed=42,
      filter_key=None))
  cfg.update(overrides)
  return cfg


@pytest.fixture(scope="module")
def pusht_built(pusht_zarr):
  return lowdim.build(_pusht_cfg(pusht_zarr))


def test_pusht_dp_config(pusht_built, pusht_zarr):
  train, val, stats, info = pusht_built
  assert info["obs_dim"] == 20 and info["action_dim"] == 2
  # DP: 4 held out (round(206 * 0.02)), the other 202 downsampled to 90; val = every episode not trained on.
  assert info["num_train_episodes"] == 90 and info["num_val_episodes"] == 116
  assert info["num_held_out_episodes"] == 4
  assert info["num_train_windows"] == train.num_windows == 10726
  assert info["num_val_windows"] == val.num_windows == 13482
  assert info["num_train_steps"] == 11356 and info["source"] == str(pusht_zarr)
  assert train.obs_TxO.shape == (11356, 20) and train.act_TxA.shape == (11356, 2)
  assert train.win_WxH.shape == (10726, 16) and str(train.win_WxH.dtype) == "int32"
  assert np.abs(np.asarray(train.obs_TxO)).max() <= 1 + 1e-5
  assert np.abs(np.asarray(train.act_TxA)).max() <= 1 + 1e-5
  assert np.asarray(train.obs_TxO).min() < -0.999 and np.asarray(train.obs_TxO).max() > 0.999
  assert set(info["train_episodes"]).isdisjoint(info["val_episodes"])
  json.dumps(normalize.to_json(stats))  # stats go into checkpoints as JSON
  assert stats["obs"]["scale"].shape == (20,) and stats["action"]["min"].shape == (2,)


def test_pusht_batch_is_dp_sample(pusht_built, pusht_zarr):
  """A gathered window equals DP's padded sample of the same episode, after unnormalising."""
  from ejax.data import zarr_replay
  train, _, stats, info = pusht_built
  ds = zarr_replay.read(pusht_zarr, ["keypoint", "state", "action"])
  first = info["train_episodes"][0]
  ep = ds.episode(first)
  batch = windows.gather(train, np.array([0, 1]), obs_horizon=2)
  obs = normalize.unnormalize(np.asarray(batch["obs"]), stats["obs"])
  act = normalize.unnormalize(np.asarray(batch["action"]), stats["action"])
  want_obs = np.concatenate([ep["keypoint"].reshape(-1, 18), ep["state"][:, :2]], axis=1)
  np.testing.assert_allclose(obs[0], want_obs[[0, 0]], atol=1e-3)  # first window: step 0 repeated
  np.testing.assert_allclose(act[0], ep["action"][[0] + list(range(15))], atol=1e-3)
  np.testing.assert_allclose(act[1], ep["action"][:16], atol=1e-3)


def test_pusht_stats_on_all_and_held_out_val(pusht_zarr):
  train, val, stats, info = lowdim.build(_pusht_cfg(pusht_zarr, stats_on="all", val_set="held_out",
                                                    max_train_episodes=0))
  assert info["num_train_episodes"] == 202 and info["num_val_episodes"] == 4
  from ejax.data import zarr_replay
  act = zarr_replay.read(pusht_zarr, ["action"]).data["action"]  # fitted on every episode, as DP does
  np.testing.assert_array_equal(stats["action"]["min"], act.min(0))
  np.testing.assert_array_equal(stats["action"]["max"], act.max(0))


def _robomimic_file(tmp_path, lengths=(20, 25, 18, 30, 22)):
  rng = np.random.RandomState(0)
  eps = [{"actions": rng.uniform(-1, 1, (n, 7)).astype(np.float32),
          "obs/robot0_eef_pos": rng.normal(size=(n, 3)).astype(np.float32),
          "obs/object": rng.normal(size=(n, 10)).astype(np.float32)} for n in lengths]
  ds = episodes.from_episodes(eps, "test")
  names = [f"demo_{i}" for i in range(len(lengths))]
  path = robomimic_hdf5.write(tmp_path / "lift.hdf5", ds, masks={"train": names[:4], "valid": names[4:]})
  return path, ds


def _robo_cfg(path, **overrides):
  cfg = ml_collections.ConfigDict(dict(
      format="robomimic_hdf5", path=str(path), obs_keys=("object", "robot0_eef_pos"), action_key="actions",
      obs_horizon=2, horizon=16, n_action_steps=8, val_ratio=0.25, max_train_episodes=None, split_seed=1,
      filter_key=None))
  cfg.update(overrides)
  return cfg


def test_robomimic_build(tmp_path):
  path, ds = _robomimic_file(tmp_path)
  train, val, stats, info = lowdim.build(_robo_cfg(path))
  assert info["obs_dim"] == 13 and info["action_dim"] == 7
  assert info["num_train_episodes"] == 4 and info["num_val_episodes"] == 1
  lengths = ds.lengths
  tr = np.array(info["train_episodes"])
  assert train.num_windows == sequence.windows_per_episode(lengths[tr], 16, 1, 7).sum()
  assert train.obs_TxO.shape == (lengths[tr].sum(), 13)
  masked = lowdim.build(_robo_cfg(path, filter_key="mask/train"))[3]
  assert masked["num_episodes"] == 4
  assert lowdim.build(_robo_cfg(path, filter_key=""))[3]["num_episodes"] == 5  # "" = no filter
  _, no_val, _, none = lowdim.build(_robo_cfg(path, val_ratio=0.0))
  assert none["num_train_episodes"] == 5 and none["num_val_windows"] == no_val.num_windows == 0


def test_build_errors(tmp_path, write_replay_zarr):
  path, _ = _robomimic_file(tmp_path)
  with pytest.raises(errors.DataError, match=r"obs/joint_pos.*\['object', 'robot0_eef_pos'\]"):
    lowdim.build(_robo_cfg(path, obs_keys=("joint_pos",)))
  with pytest.raises(errors.DataError, match="mask/nope"):
    lowdim.build(_robo_cfg(path, filter_key="mask/nope"))
  with pytest.raises(errors.DataError, match="no training window"):
    lowdim.build(_robo_cfg(path, horizon=64, n_action_steps=8))
  with pytest.raises(ValueError, match="format"):
    lowdim.build(_robo_cfg(path, format="csv"))
  act = np.zeros((10, 2), np.float32)
  act[3, 0] = np.nan
  zeros = lambda *shape: np.zeros(shape, np.float32)
  store = write_replay_zarr({"state": zeros(10, 5), "keypoint": zeros(10, 9, 2), "action": act}, [4, 10])
  with pytest.raises(errors.DataError, match="episode 0.*key 'action'"):
    lowdim.build(_pusht_cfg(store, max_train_episodes=None))
