"""Coverage, keypoints and frames of the JAX PushT geometry against gym-pusht (shapely) and the demos."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import zarr

from envs.pusht import geometry


def _random_poses(n, seed=0):
  rng = np.random.default_rng(seed)
  poses = np.stack([rng.uniform(140, 370, n), rng.uniform(140, 370, n), rng.uniform(-np.pi, np.pi, n)], -1)
  near = n // 5  # near the goal, where success is decided
  poses[:near, :2] = 256 + rng.normal(0, 4, (near, 2))
  poses[:near, 2] = np.pi / 4 + rng.normal(0, 0.05, near)
  return poses


def test_coverage_matches_gym_pusht_on_1000_poses(pusht_reference):
  poses = _random_poses(1000)
  ref_env = pusht_reference.make_env()
  expected = np.array([pusht_reference.coverage(ref_env, p) for p in poses])
  got = np.asarray(jax.jit(jax.vmap(geometry.coverage))(jnp.asarray(poses, jnp.float32)))
  assert np.abs(got - expected).max() <= 1e-4
  assert (expected > 0.95).any() and (expected == 0).any()  # the sample spans success and no overlap


def test_coverage_reward_edge_cases():
  # jitted: op by op, the polygon clipping compiled ~150 one-op graphs (10 s of this test's 19 s)
  cov = jax.jit(jax.vmap(geometry.coverage))(jnp.array([[256.0, 256.0, np.pi / 4], [60.0, 60.0, 0.0]]))
  np.testing.assert_allclose(np.asarray(cov), [1.0, 0.0], atol=1e-6)
  np.testing.assert_allclose(np.asarray(geometry.reward_from_coverage(jnp.array([0.5, 0.95, 1.0]))),
                             [0.5 / 0.95, 1.0, 1.0], rtol=1e-6)


def test_corners_match_gym_pusht_keypoints(pusht_reference):
  ref_env = pusht_reference.make_env(obs_type="environment_state_agent_pos")
  for pose in _random_poses(5, seed=1):
    ref_env.block.angle, ref_env.block.position = float(pose[2]), (float(pose[0]), float(pose[1]))
    expected = ref_env.get_obs()["environment_state"].reshape(8, 2)
    np.testing.assert_allclose(np.asarray(geometry.corners(jnp.asarray(pose))), expected, atol=1e-3)


def test_keypoints_match_demonstrations(pusht_zarr):
  root = zarr.open(str(pusht_zarr), mode="r")
  idx = np.arange(0, 25650, 97)
  state, expected = root["data/state"][:][idx], root["data/keypoint"][:][idx]
  got = np.asarray(jax.vmap(geometry.keypoints)(jnp.asarray(state[:, 2:5])))
  err = np.linalg.norm(got - expected, axis=-1).max(-1)
  # Most frames agree to float32 storage; ~10% of recorded keypoints are off by 0.01-2 px from their state.
  assert np.median(err) < 1e-3 and np.mean(err < 5e-2) > 0.98


def test_origin_cog_round_trip():
  poses = jnp.asarray(_random_poses(16, seed=2), jnp.float32)
  back = jax.vmap(geometry.cog_to_origin)(jax.vmap(geometry.origin_to_cog)(poses))
  np.testing.assert_allclose(np.asarray(back), np.asarray(poses), atol=1e-4)
  cog = geometry.origin_to_cog(jnp.array([0.0, 0.0, np.pi / 2]))
  np.testing.assert_allclose(np.asarray(cog), [-45.0, 0.0, np.pi / 2], atol=1e-5)
