"""PushT's mirror symmetry (envs.pusht.mirror) and the pusht_mirror data augmentation that uses it."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import env_jit

from ejax.data import augment, lowdim
from envs.pusht import geometry, mirror


def test_the_reflection_by_hand_and_twice_is_identity():
  np.testing.assert_allclose(mirror.mirror_xy(np.array([[100.0, 30.0]])), [[482.0, 412.0]])
  np.testing.assert_allclose(mirror.mirror_pose(np.array([256.0, 256.0, np.pi / 4])), [256, 256, np.pi / 4])
  s = np.random.default_rng(0).uniform([0, 0, 100, 100, -7], [512, 512, 400, 400, 7], (50, 5))
  np.testing.assert_allclose(mirror.mirror_state(mirror.mirror_state(s)), s, atol=1e-9)


def test_coverage_and_the_t_outline_are_mirror_invariant():
  rng = np.random.default_rng(1)
  poses = np.concatenate([rng.normal(256, 40, (64, 2)), rng.uniform(-np.pi, np.pi, (64, 1))], 1)
  cov = jax.vmap(geometry.coverage)(jnp.asarray(poses))
  cov_m = jax.vmap(geometry.coverage)(jnp.asarray(mirror.mirror_pose(poses)))
  assert float(cov.max()) > 0.3  # some of them overlap the goal a lot
  np.testing.assert_allclose(cov_m, cov, atol=1e-4)
  # the mirrored block's 8 corners are the original corners' mirror images (as a set)
  for p in poses[:8]:
    corners_m = np.asarray(geometry.corners(jnp.asarray(mirror.mirror_pose(p))))
    mirrored = mirror.mirror_xy(np.asarray(geometry.corners(jnp.asarray(p))))
    d = np.linalg.norm(corners_m[:, None] - mirrored[None], axis=-1)
    assert d.min(1).max() < 1e-3


def test_keypoints_np_matches_the_envs_keypoints():
  poses = np.array([[200.0, 300.0, 0.3], [256.0, 256.0, -2.0]])
  for p, kp in zip(poses, mirror.keypoints_np(poses)):
    np.testing.assert_allclose(kp, geometry.keypoints(jnp.asarray(p)), atol=1e-3)


def test_mirrored_frames_are_what_the_renderer_draws_of_the_mirrored_scene(pusht_zarr):
  import zarr

  from envs.pusht import raster
  root = zarr.open_group(str(pusht_zarr), mode="r")
  state, recorded = np.asarray(root["data/state"][::2000]), np.asarray(root["data/img"][::2000])
  render = jax.jit(jax.vmap(raster.render))
  drawn_mirrored = np.asarray(render(jnp.asarray(mirror.mirror_state(state), jnp.float32)), np.float64)
  drawn = np.asarray(render(jnp.asarray(state, jnp.float32)))
  # only single edge pixels differ (ties on a boundary): measured MAE 0.39 per pixel-channel (0..255)
  assert np.abs(drawn_mirrored - mirror.mirror_frames(drawn)).mean() < 1.0
  assert np.abs(drawn_mirrored - np.swapaxes(drawn, 1, 2)).mean() > 5.0  # a wrong map is far off
  # a recorded frame mirrored is as good an observation of the mirrored scene (measured MAE 0.54)
  assert np.abs(drawn_mirrored - mirror.mirror_frames(recorded)).mean() < 1.5


def test_mjx_dynamics_commute_with_the_mirror(pusht_env, pusht_zarr):
  """A recorded push replayed from its start and from the mirrored start with mirrored actions: the
  mirrored run is the original's mirror image (the 1 px wall offset is far from this block)."""
  import zarr
  root = zarr.open_group(str(pusht_zarr), mode="r")
  state, action = np.asarray(root["data/state"][:60]), np.asarray(root["data/action"][:60])
  init_2x5 = jnp.asarray(np.stack([state[0], mirror.mirror_state(state[0])]), jnp.float32)
  act_Tx2x2 = jnp.asarray(np.stack([action, mirror.mirror_xy(action)], 1), jnp.float32)

  @functools.partial(env_jit, pusht_env)
  def run(init_2x5, act_Tx2x2):
    # legacy=False: the block's origin exactly where the state says (DP's legacy reset order shifts it by a
    # rotation about the centre of gravity, so a mirrored reset vector is not the mirrored scene)
    s = jax.vmap(lambda x: pusht_env.reset_to(x, legacy=False))(init_2x5)
    def body(s, a):
      s = jax.vmap(pusht_env.step)(s, a)
      return s, s.obs["state"]
    return jax.lax.scan(body, s, act_Tx2x2)[1]

  traj_Tx2x5 = np.asarray(run(init_2x5, act_Tx2x2), np.float64)
  moved = np.hypot(*(traj_Tx2x5[-1, 0, 2:4] - state[0, 2:4]))
  assert moved > 20  # the block was pushed (43 px)
  expected = mirror.mirror_state(traj_Tx2x5[:, 0])
  np.testing.assert_allclose(traj_Tx2x5[:, 1, :4], expected[:, :4], atol=0.01)  # px (measured: 2e-4)
  np.testing.assert_allclose(np.angle(np.exp(1j * (traj_Tx2x5[:, 1, 4] - expected[:, 4]))), 0, atol=1e-4)


def test_augment_appends_mirrored_copies_of_training_episodes_only():
  lengths = np.array([3, 2, 4])
  state = np.arange(9 * 5, dtype=np.float32).reshape(9, 5) + 100
  obs = {"state": state, "keypoint": mirror.keypoints_np(state[:, 2:5]).astype(np.float32)}
  act = np.arange(18, dtype=np.float32).reshape(9, 2)
  train = np.array([True, False, True])
  out_len, out_obs, out_act, copy_of = augment.apply(("pusht_mirror",), lengths, obs, act, train)
  assert list(out_len) == [3, 2, 4, 3, 4] and list(copy_of) == [0, 1, 2, 0, 2]
  np.testing.assert_array_equal(out_obs["state"][:9], state)  # originals untouched, in order
  train_steps = np.r_[0:3, 5:9]
  np.testing.assert_allclose(out_obs["state"][9:], mirror.mirror_state(state[train_steps]), rtol=1e-6)
  np.testing.assert_allclose(out_act[9:], mirror.mirror_xy(act[train_steps]))
  np.testing.assert_allclose(out_obs["keypoint"][9:], mirror.keypoints_np(out_obs["state"][9:, 2:5]),
                             atol=1e-3)
  with pytest.raises(ValueError, match="unknown data.augment 'flip'"):
    augment.apply(("flip",), lengths, obs, act, train)
  with pytest.raises(ValueError, match=r"cannot mirror observation keys \['img'\]"):
    augment.apply(("pusht_mirror",), lengths, {**obs, "img": np.zeros((9, 4, 4, 3))}, act, train)


def test_pusht_pipeline_trains_on_twice_the_episodes(pusht_zarr):
  from ejax import config
  cfg = config.load("pusht")
  cfg.data.path = str(pusht_zarr)
  assert cfg.data.augment == "pusht_mirror"  # the default since it measured +0.089 (benchmarks/RESULTS.md)
  cfg.data.augment = ""
  train, val, stats, info = lowdim.build(cfg.data)
  cfg.data.augment = "pusht_mirror"
  train_m, val_m, stats_m, info_m = lowdim.build(cfg.data)
  assert info_m["num_train_episodes"] == info["num_train_episodes"] == 90
  assert info_m["num_train_episodes_augmented"] == 180 and info_m["augment"] == "pusht_mirror"
  assert train_m.num_windows == 2 * train.num_windows
  assert val_m.num_windows == val.num_windows  # validation is never copied
  assert info_m["num_train_steps"] == 2 * info["num_train_steps"]
