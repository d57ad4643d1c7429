"""PushT dynamics: the kinematic agent's PD law, MJX vs CPU MuJoCo, and one-step fidelity vs pymunk."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import env_jit

from envs.pusht import fidelity, physics


@pytest.fixture(scope="module")
def transitions(pusht_zarr):
  tr = fidelity.transitions(fidelity.load_demos(pusht_zarr))
  moved = np.flatnonzero(tr["moved"])
  pick = np.random.default_rng(0).choice(moved, 256, replace=False)
  return {k: v[pick] for k, v in tr.items()}


@pytest.fixture(scope="module")
def mjx_next(pusht_env, transitions):
  return fidelity.mjx_one_step(pusht_env, transitions, chunk=256)


def test_agent_check_value(pusht_jit):
  reset_to, step = pusht_jit
  state = reset_to(jnp.array([100.0, 100.0, 300.0, 200.0, 1.0]))
  state = step(state, jnp.array([256.0, 256.0]))
  np.testing.assert_allclose(np.asarray(state.obs["agent_pos"]), [146.1248, 146.1248], atol=1e-4)
  np.testing.assert_allclose(np.asarray(state.obs["state"][:2]), [146.1248, 146.1248], atol=1e-4)


def test_agent_follows_reference_pd_law(pusht_jit, pusht_reference):
  reset_to, step = pusht_jit
  rng = np.random.default_rng(0)
  init = np.array([120.0, 380.0, 300.0, 200.0, 0.3])
  actions = rng.uniform(20, 490, (25, 2))
  state, ref_env = reset_to(jnp.asarray(init)), pusht_reference.make_env()
  pusht_reference.reset_to(ref_env, init)
  pos, vel = init[:2].copy(), np.zeros(2)
  for a in actions:
    state = step(state, jnp.asarray(a))
    for _ in range(physics.N_SUBSTEPS):
      pos, vel = physics.pd_update(pos, vel, a)
    ref_env.step(a)
    ref_pos, _ = pusht_reference.agent_state(ref_env)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-9)  # our host PD law is the reference's
    np.testing.assert_allclose(np.asarray(state.obs["agent_pos"]), pos, atol=2e-3)  # float32


def test_agent_reproduces_recorded_positions(pusht_zarr):
  demos = fidelity.load_demos(pusht_zarr)
  pos, _ = fidelity.agent_pd_states(demos)
  assert np.abs(pos - demos["state"][:, :2]).max() < 1e-4  # float32 storage of the recorded states


def test_mjx_step_matches_cpu_mujoco(pusht_env, transitions, mjx_next):
  """Same model, same substep order: jit(vmap) MJX float32 vs mujoco.mj_step float64, contact-rich inputs."""
  got = mjx_next
  expected = fidelity.cpu_one_step(pusht_env.mj_model, transitions)
  pos_err, ang_err = fidelity.pose_errors(got, expected)
  assert np.median(pos_err) < 1e-3 and pos_err.max() < 0.05
  assert ang_err.max() < 1e-3


def test_mjx_substep_matches_mj_step(pusht_env):
  """One raw substep (agent pushing the block) agrees with mj_step on qpos/qvel."""
  import mujoco

  mj_data = mujoco.MjData(pusht_env.mj_model)
  mj_data.qpos[:] = [240.0, 300.0, 256.0, 300.0 + 12.0, 0.2]  # agent overlapping the bar's lower face
  mj_data.qvel[:] = [30.0, 60.0, 0.0, 0.0, 0.0]
  data = pusht_env._data0.replace(qpos=jnp.asarray(mj_data.qpos, jnp.float32),
                                  qvel=jnp.asarray(mj_data.qvel, jnp.float32))
  data = env_jit(pusht_env, physics.step, static_argnums=3)(pusht_env.mjx_model, data,
                                                         jnp.array([250.0, 330.0]), 1)
  physics.cpu_step(pusht_env.mj_model, mj_data, [250.0, 330.0], n_substeps=1)
  np.testing.assert_allclose(np.asarray(data.qpos), mj_data.qpos, atol=2e-3)
  np.testing.assert_allclose(np.asarray(data.qvel), mj_data.qvel, rtol=1e-3, atol=2e-2)
  assert np.abs(mj_data.qvel[2:]).max() > 1.0  # the contact actually pushed


def test_one_step_matches_stateless_pymunk(pusht_reference, transitions, mjx_next):
  """The port's own model error: MJX vs the reference on identical inputs (moved transitions)."""
  got = mjx_next
  expected = fidelity.pymunk_one_step(transitions)
  pos_err, ang_err = fidelity.pose_errors(got, expected)
  assert np.median(pos_err) <= 0.05 and np.percentile(pos_err, 95) <= 0.1
  rec_err, _ = fidelity.pose_errors(got, transitions["next_block"])
  assert np.median(rec_err) <= 0.25  # vs the recorded next state (hidden pymunk velocity limits this)


def test_wall_squeeze_stays_near_pymunk(pusht_env, pusht_reference):
  """The pusher drives the block into a wall (the worst of envs.pusht.wall_squeeze's cases before the softer
  block-wall contacts: MuJoCo threw the block 149 px in one env step, pymunk 36 px). The per-step block
  displacement stays near pymunk's, on CPU MuJoCo and under MJX."""
  from envs.pusht import wall_squeeze

  case = wall_squeeze.squeeze_cases()[45]
  ref = wall_squeeze.pymunk_rollout(pusht_reference.make_env(), case)
  ref_max = wall_squeeze.displacements(ref["block"]).max()
  cpu = wall_squeeze.cpu_rollout(pusht_env.mj_model, case)
  mjx_poses = wall_squeeze.mjx_rollouts(pusht_env.mj_model, [case])[0]
  assert 30.0 < ref_max < 45.0  # the case is a squeeze in the reference too
  assert wall_squeeze.displacements(cpu).max() <= 1.6 * ref_max
  assert wall_squeeze.displacements(mjx_poses).max() <= 1.6 * ref_max
  np.testing.assert_allclose(mjx_poses[:, :2], cpu[:, :2], atol=0.5)  # float32 MJX vs float64 MuJoCo
