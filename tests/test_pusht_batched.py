"""Batched rollouts in one compiled graph, freezing of done episodes, non-finite physics."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import OPTIMISED, env_jit

from envs.pusht import seeds

GOAL_START = jnp.array([60.0, 60.0, 256.0, 256.0, np.pi / 4])  # block exactly on the goal, agent far away


def _assert_same(a, b):
  jax.tree_util.tree_map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), np.asarray(y)), a, b)


def test_success_ends_and_freezes(pusht_jit):
  reset_to, step = pusht_jit
  state = reset_to(GOAL_START, legacy=False)
  assert not bool(state.done) and float(state.metrics["coverage"]) > 0.999
  state = step(state, jnp.array([60.0, 60.0]))
  assert bool(state.done) and float(state.metrics["success"]) == 1.0 and float(state.reward) == 1.0
  assert float(state.metrics["max_reward"]) == 1.0 and not bool(state.info["truncated"])
  frozen = step(state, jnp.array([300.0, 300.0]))  # would move the agent if not frozen
  _assert_same(frozen, state)


def test_time_limit(pusht_jit, pusht_env):
  reset_to, step = pusht_jit
  state = reset_to(jnp.array([100.0, 100.0, 300.0, 300.0, 0.5]))
  state = step(state, jnp.array([120.0, 100.0]))
  assert int(state.info["steps"]) == 1 and not bool(state.done)
  state = state.replace(info={**state.info, "steps": jnp.int32(pusht_env.max_steps - 1)})
  state = step(state, jnp.array([120.0, 100.0]))
  assert bool(state.done) and bool(state.info["truncated"]) and float(state.metrics["success"]) == 0.0
  _assert_same(step(state, jnp.array([400.0, 400.0])), state)


def test_nonfinite_ends_as_failure_keeping_last_finite_state(pusht_jit):
  reset_to, step = pusht_jit
  state = step(reset_to(jnp.array([100.0, 100.0, 300.0, 300.0, 0.5])), jnp.array([150.0, 120.0]))
  bad = step(state, jnp.array([jnp.nan, 100.0]))
  assert bool(bad.done) and float(bad.metrics["nonfinite"]) == 1.0 and float(bad.metrics["success"]) == 0.0
  assert float(bad.reward) == 0.0
  _assert_same(bad.data, state.data)  # the last finite physics state is kept
  _assert_same(bad.obs, state.obs)
  _assert_same(step(bad, jnp.array([200.0, 200.0])), bad)


@pytest.mark.slow
def test_jit_vmap_1024_envs_300_steps(pusht_env):
  n_envs, n_steps = 1024, 150  # run twice: 300 steps, one trace
  key_reset, key_act = jax.random.split(jax.random.key(0))
  state = env_jit(pusht_env, jax.vmap(pusht_env.reset))(jax.random.split(key_reset, n_envs))
  # Random targets wandering around the workspace; env 0 is fed NaN from step 50 (must not poison others).
  act_TxBx2 = jax.random.uniform(key_act, (n_steps, n_envs, 2), minval=20.0, maxval=490.0)
  act_TxBx2 = act_TxBx2.at[50:, 0, 0].set(jnp.nan)
  # (the same action block is replayed for steps 150..299)

  @chex.assert_max_traces(n=1)
  def rollout(state, act_TxBx2):
    def body(state, act_Bx2):
      state = jax.vmap(pusht_env.step)(state, act_Bx2)
      return state, state.obs["state"]

    return jax.lax.scan(body, state, act_TxBx2)

  # legacy CPU emitters (envs.base.compiler_options): 124 s for this test, not 163; and XLA's optimisations,
  # which the suite otherwise skips (conftest.FAST_COMPILE): 300 steps of 1,024 envs run 2x slower without
  rollout = jax.jit(rollout, compiler_options={**pusht_env.compiler_options, **OPTIMISED})

  mid, obs1_TxBx5 = rollout(state, act_TxBx2)
  final, obs2_TxBx5 = rollout(mid, act_TxBx2)  # same shapes: no retrace
  assert np.isfinite(np.asarray(obs1_TxBx5)).all() and np.isfinite(np.asarray(obs2_TxBx5)).all()
  assert np.asarray(final.done).all()
  nonfinite = np.asarray(final.metrics["nonfinite"])
  assert nonfinite[0] == 1.0 and nonfinite[1:].sum() == 0.0
  assert np.asarray(final.info["steps"])[1:].max() <= pusht_env.max_steps


def test_dp_seed_batch_reset_shapes(pusht_env):
  init_Nx5 = jnp.asarray(seeds.initial_states(seeds.dp_test_seeds(4)))
  shapes = jax.eval_shape(jax.vmap(pusht_env.reset_to), init_Nx5)
  assert shapes.obs["state"].shape == (4, 5) and shapes.obs["keypoint"].shape == (4, 9, 2)
  assert shapes.obs["agent_pos"].shape == (4, 2) and shapes.done.shape == (4,)
  assert set(shapes.metrics) == {"reward", "coverage", "success", "max_coverage", "max_reward", "nonfinite"}
