"""Per-seed initial states: Diffusion Policy's RandomState draws and gym-pusht's reset, through reset_to."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from conftest import env_jit

from envs.pusht import fidelity, seeds


def _ref_dp_draw(seed):
  """DP's pusht_env.reset, verbatim."""
  rs = np.random.RandomState(seed=seed)
  return np.array([rs.randint(50, 450), rs.randint(50, 450), rs.randint(100, 400), rs.randint(100, 400),
                   rs.randn() * 2 * np.pi - np.pi])


RESET_BATCH = 256  # every test's starts padded to one batch (the 206 demos fit): one reset graph compiled


@functools.cache
def _batched_reset_to(env):
  return env_jit(env, jax.vmap(env.reset_to))


def _reset_states(env, init_Nx5) -> np.ndarray:
  """obs["state"] (N, 5) of ``env.reset_to`` from each row, in one call of the file's one vmapped graph (the
  rows past N repeat the last start; each env's reset is its own)."""
  init_Nx5 = np.asarray(init_Nx5)
  n = len(init_Nx5)
  padded_Bx5 = np.concatenate([init_Nx5, np.repeat(init_Nx5[-1:], max(RESET_BATCH - n, 0), axis=0)])
  return np.asarray(_batched_reset_to(env)(jnp.asarray(padded_Bx5)).obs["state"])[:n]


def _state_err(got_5, expected_5):
  dang = (got_5[4] - expected_5[4] + np.pi) % (2 * np.pi) - np.pi
  return max(np.abs(got_5[:4] - expected_5[:4]).max(), abs(dang))


def test_dp_seed_draws():
  test_seeds = seeds.dp_test_seeds(5)
  assert test_seeds.tolist() == [100000, 100001, 100002, 100003, 100004]
  init = seeds.initial_states(test_seeds)
  assert init.shape == (5, 5)
  for seed, row in zip(test_seeds, init, strict=True):
    np.testing.assert_array_equal(row, _ref_dp_draw(int(seed)))


def test_dp_test_seeds_reset_like_the_reference(pusht_env, pusht_reference):
  """reset_to (legacy order + settling substep) == gym-pusht's reset_to_state, DP's legacy path."""
  init = seeds.initial_states(seeds.dp_test_seeds(8))
  got_Nx5 = _reset_states(pusht_env, init)
  ref_env = pusht_reference.make_env()
  for row, got in zip(init, got_Nx5, strict=True):
    assert _state_err(got, pusht_reference.reset_to(ref_env, row)) < 1e-3


def test_gym_pusht_seeded_reset(pusht_env, pusht_reference):
  """gym-pusht's own reset(seed=s) draws, reproduced host-side and written through reset_to."""
  test_seeds = [0, 1, 7, 100000]
  init = seeds.gym_pusht_initial_states(test_seeds)
  got_Nx5 = _reset_states(pusht_env, init)
  ref_env = pusht_reference.make_env()
  for seed, got in zip(test_seeds, got_Nx5, strict=True):
    expected, _ = ref_env.reset(seed=seed)
    assert _state_err(got, np.asarray(expected)) < 1e-3


def test_demos_start_from_dp_seed_resets(pusht_env, pusht_zarr):
  """Each demo's first recorded state is a legacy reset from RandomState(episode index)."""
  demos = fidelity.load_demos(pusht_zarr)
  first = demos["state"][np.concatenate([[0], demos["episode_ends"][:-1]])]
  got_Nx5 = _reset_states(pusht_env, seeds.initial_states(range(len(first))))
  err = np.array([_state_err(g, e) for g, e in zip(got_Nx5, first, strict=True)])
  # Starts where the agent overlaps the block are pushed apart by the settling substep, where MuJoCo's soft
  # contact resolves the penetration differently from pymunk's: looser there.
  assert np.median(err) < 1e-3 and np.mean(err < 1e-2) > 0.9
