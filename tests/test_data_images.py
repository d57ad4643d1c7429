"""Device-resident image windows: the frames a batch gets are the recorded frames of its window's steps."""

import jax.numpy as jnp
import ml_collections
import numpy as np

from ejax.data import images, zarr_replay


def test_image_windows_align_with_recorded_frames(pusht_zarr):
  cfg = ml_collections.ConfigDict(dict(
      format="zarr", path=str(pusht_zarr), obs_keys=("state[0:2]",), action_key="action", obs_horizon=2,
      horizon=16, n_action_steps=8, val_ratio=0.02, max_train_episodes=3, split_seed=42, filter_key="",
      val_set="held_out", image_key="img"))
  train, val, stats, info = images.build(cfg)
  assert info["image_shape"] == [96, 96, 3] and info["obs_dim"] == 2
  assert train.img_TxHxWxC.dtype == jnp.uint8
  idx_B = jnp.array([0, 5, train.num_windows - 1])
  batch = images.gather(train, idx_B, obs_horizon=2)
  assert batch["image"].shape == (3, 2, 96, 96, 3) and batch["image"].dtype == jnp.float32
  assert float(batch["image"].min()) >= 0.0 and float(batch["image"].max()) <= 1.0
  # the same steps, read independently from the store
  raw = zarr_replay.read(pusht_zarr, ["img", "state"], uint8_keys=["img"], episodes=info["train_episodes"])
  steps = np.asarray(train.lowdim.win_WxH)[np.asarray(idx_B), :2]
  frames_u8 = np.round(np.asarray(batch["image"]) * 255.0).astype(np.uint8)
  np.testing.assert_array_equal(frames_u8, raw.data["img"][steps])
  agent_px = stats["obs"]
  np.testing.assert_allclose((np.asarray(batch["obs"]) - agent_px["offset"]) / agent_px["scale"],
                             raw.data["state"][steps][..., :2], atol=1e-3)
  assert val.img_TxHxWxC.shape[0] == val.lowdim.obs_TxO.shape[0]


def test_mirrored_copies_come_with_mirrored_frames(pusht_zarr):
  """data.augment=pusht_mirror on the image pipeline: every training step's mirrored copy sees the mirrored
  frame and the mirrored agent position, row for row."""
  from envs.pusht import mirror
  cfg = ml_collections.ConfigDict(dict(
      format="zarr", path=str(pusht_zarr), obs_keys=("state[0:2]",), action_key="action", obs_horizon=2,
      horizon=16, n_action_steps=8, val_ratio=0.02, max_train_episodes=2, split_seed=42, filter_key="",
      val_set="held_out", image_key="img", augment="pusht_mirror"))
  train, val, stats, info = images.build(cfg)
  n = info["num_train_steps"] // 2
  assert info["num_train_episodes_augmented"] == 4 and train.img_TxHxWxC.shape[0] == 2 * n
  img = np.asarray(train.img_TxHxWxC)
  np.testing.assert_array_equal(img[n:], mirror.mirror_frames(img[:n]))
  agent = (np.asarray(train.lowdim.obs_TxO) - stats["obs"]["offset"]) / stats["obs"]["scale"]
  np.testing.assert_allclose(agent[n:], mirror.mirror_xy(agent[:n]), atol=1e-3)
  assert val.img_TxHxWxC.shape[0] == val.lowdim.obs_TxO.shape[0]  # validation unchanged
