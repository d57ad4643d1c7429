"""Square (NutAssemblySquare) on MJX: robosuite's on-peg success test on hand-made states, the nut resting
on the table where robosuite places it, robomimic's 14-D object observation, MJX-vs-CPU parity through a
handle grasp (one compiled scan). square:smoke training and evaluating: tests/test_robomimic_abs.py."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs import registry
from envs.robomimic import experts, osc, square


@pytest.fixture(scope="module")
def env():
  return registry.make("square", max_steps=60)


def _settled(env, init, steps=100):
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(env.initial_qpos(jnp.asarray(init, jnp.float32)))
  for _ in range(steps):  # 0.5 s, arm held by gravity-compensating torques
    mujoco.mj_forward(m, d)
    d.ctrl[:7] = d.qfrc_bias[:7]
    mujoco.mj_step(m, d)
  mujoco.mj_forward(m, d)
  return m, d


@pytest.mark.parametrize("xyz, inside", [
  ((0.23, 0.1, 0.83), True),     # resting on the table around the peg
  ((0.25, 0.08, 0.86), True),    # partway down, off-centre within 3 cm
  ((0.23, 0.1, 0.88), False),    # still above table top + 0.05
  ((0.27, 0.1, 0.83), False),    # 4 cm off in x
  ((0.23, 0.135, 0.83), False),  # 3.5 cm off in y
  ((0.23, -0.1, 0.83), False),   # on the round peg
])
def test_success_is_robosuites_on_peg_test(env, xyz, inside):
  qpos = env._data0.qpos.at[square.NUT_QPOS].set(jnp.array([*xyz, 1.0, 0.0, 0.0, 0.0]))
  assert bool(env.success(env._data0.replace(qpos=qpos))) == inside


def test_nut_rests_where_robosuite_places_it_and_drops_down_the_peg(env):
  init = np.zeros(10)
  init[7:] = [-0.112, 0.2, 2.0]
  m, d = _settled(env, init)
  pos = d.qpos[square.NUT_QPOS][:3]
  np.testing.assert_allclose(pos, [-0.112, 0.2, square.TABLE_TOP + square.NUT_HALF_THICK], atol=2e-3)
  assert not bool(env.success(mjx.put_data(m, d)))
  init_Nx3 = np.asarray(jax.vmap(env.sample_object_init)(jax.random.split(jax.random.key(0), 64)))
  assert init_Nx3[:, 0].min() >= -0.115 and init_Nx3[:, 0].max() <= -0.11
  assert init_Nx3[:, 1].min() >= 0.11 and init_Nx3[:, 1].max() <= 0.225
  # a nut let go centred over the peg (rotated 30 degrees: the square ring still fits) slides down it
  d.qpos[square.NUT_QPOS] = [*square.PEG_POS_3[:2], square.PEG_TOP + 0.02, np.cos(0.26), 0, 0, np.sin(0.26)]
  d.qvel[:] = 0
  for _ in range(200):
    mujoco.mj_step(m, d)
  mujoco.mj_forward(m, d)
  assert bool(env.success(mjx.put_data(m, d))), d.qpos[square.NUT_QPOS]
  # ... and one let go 3 cm off the peg's axis catches on the peg's top and does not go around it
  px, py, _ = square.PEG_POS_3
  d.qpos[square.NUT_QPOS] = [px + 0.03, py, square.PEG_TOP + 0.02, 1, 0, 0, 0]
  d.qvel[:] = 0
  for _ in range(200):
    mujoco.mj_step(m, d)
  mujoco.mj_forward(m, d)
  assert d.qpos[square.NUT_QPOS][2] > square.TABLE_TOP + 0.05 and not bool(env.success(mjx.put_data(m, d)))


def test_object_obs_is_the_nut_pose_and_its_pose_in_the_eef_frame(env):
  m, d = _settled(env, np.array([0] * 7 + [-0.113, 0.15, 1.0]), steps=20)
  obj = np.asarray(env._observe(mjx.put_data(m, d))["object"])
  assert obj.shape == (14,) and env.observation_shapes["object"] == (14,)
  eef_pos, eef_mat = d.site_xpos[env.eef_site], d.site_xmat[env.eef_site].reshape(3, 3)
  nut_pos, nut_quat = d.qpos[square.NUT_QPOS][:3], d.qpos[square.NUT_QPOS][3:]
  np.testing.assert_allclose(obj[:3], nut_pos, atol=1e-5)
  np.testing.assert_allclose(obj[3:7], [*nut_quat[1:], nut_quat[0]], atol=1e-5)  # xyzw
  np.testing.assert_allclose(obj[7:10], eef_mat.T @ (nut_pos - eef_pos), atol=1e-5)
  rel_q = obj[10:]
  nut_mat = np.asarray(osc.quat_wxyz_to_mat(jnp.asarray(nut_quat)))
  np.testing.assert_allclose(osc.quat_wxyz_to_mat(jnp.concatenate([rel_q[3:], rel_q[:3]])),
                             eef_mat.T @ nut_mat, atol=1e-5)


@pytest.mark.parametrize("nut_yaw", [0.1, -0.3, 1.2, 2.0, 3.0, -2.5, -1.7])
def test_expert_yaws_grasp_across_the_handle_and_turn_at_most_a_quarter(nut_yaw):
  grasp, final, carry = (float(v) for v in experts.square_yaws(jnp.float32(nut_yaw)))
  assert -np.pi / 2 <= grasp < np.pi / 2
  np.testing.assert_allclose(np.cos(2 * (grasp - nut_yaw)), 1.0, atol=1e-5)  # grasp = nut yaw mod pi
  np.testing.assert_allclose(np.cos(4 * final), 1.0, atol=1e-5)              # a multiple of pi/2 ...
  assert np.cos(final) < 0.5                                                  # ... handle not along +x
  assert abs(carry - grasp) <= np.pi / 2 + 1e-5 and abs(carry) <= np.pi / 2 + 1e-5


@pytest.fixture(scope="module")
def grasp_trace(env):
  """The Square expert (no noise, fixed pace) on a nut whose handle points at the arm: down, pinch the
  handle, lift, 36 steps."""
  init = np.zeros(10)
  init[7:] = [0.06, 0.0, np.pi]  # the handle (pointing -x) at (0, 0)
  return experts.trace(env, "square", init, 36, hover=0.04, gain=1.3, depth=0.003, squeeze=6, noise=0.0,
                     grasp_x=0.06, carry_z=1.0)


def test_mjx_matches_cpu_mujoco_through_a_handle_grasp(env, grasp_trace):
  """Arm, fingers and nut of the MJX run against CPU MuJoCo through approach, pinch and lift."""
  start, act_Tx7, qpos_TxQ, phase_T = grasp_trace
  nut_z = qpos_TxQ[:, square.NUT_QPOS][:, 2]
  assert phase_T[-1] >= experts.S_LIFT and nut_z[-1] > nut_z[0] + 0.05  # lifted by the handle in MJX
  cpu_TxQ = env.cpu_replay(start, act_Tx7)
  assert cpu_TxQ[-1, square.NUT_QPOS][2] > nut_z[0] + 0.05  # lifted on CPU too
  err = np.abs(cpu_TxQ - qpos_TxQ)  # measured: <= 2.3e-6 rad / 3.3e-8 m / 3.0e-6 m (CPU)
  assert err[:, :7].max() < 2e-4, err[:, :7].max()                                # arm joints, rad
  assert err[:, 7:9].max() < 2e-5, err[:, 7:9].max()                              # fingers, m
  assert err[:, square.NUT_QPOS][:, :3].max() < 2e-4, err[:, square.NUT_QPOS][:, :3].max()  # nut, m
