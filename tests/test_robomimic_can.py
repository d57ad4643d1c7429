"""Can (PickPlaceCan) on MJX: robosuite's success region, the can standing in its bin, robomimic's 14-D
object observation (pose in the eef frame), MJX-vs-CPU parity through a grasp (one compiled scan), and
can:smoke training and evaluating in the MJX env."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs import registry
from envs.robomimic import can, osc


@pytest.fixture(scope="module")
def env():
  return registry.make("can", max_steps=60)


def _settled(env, init):
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(env.initial_qpos(jnp.asarray(init, jnp.float32)))
  d.ctrl[:7] = 0.0
  for _ in range(100):  # 0.5 s, arm held by gravity-compensating torques
    mujoco.mj_forward(m, d)
    d.ctrl[:7] = d.qfrc_bias[:7]
    mujoco.mj_step(m, d)
  mujoco.mj_forward(m, d)
  return m, d


def test_can_stands_in_bin1_where_robosuite_places_it(env):
  init = np.zeros(10)
  init[7:] = [0.1, -0.15, 1.0]  # x, y offset in bin1, yaw
  _, d = _settled(env, init)
  pos = d.qpos[can.CAN_QPOS][:3]
  np.testing.assert_allclose(pos[:2], [can.BIN1_2[0] + 0.1, can.BIN1_2[1] - 0.15], atol=2e-3)
  assert abs(pos[2] - (can.FLOOR + can.CAN_HALF_HEIGHT)) < 2e-3  # upright on the floor
  init_Nx3 = np.asarray(jax.vmap(env.sample_object_init)(jax.random.split(jax.random.key(0), 64)))
  assert np.abs(init_Nx3[:, 0]).max() <= can.RANGE_X and np.abs(init_Nx3[:, 1]).max() <= can.RANGE_Y


@pytest.mark.parametrize("xyz, inside", [
  ((0.2, 0.4, 0.86), True), ((0.12, 0.3, 0.89), True),
  ((0.2, -0.25, 0.86), False),  # still in bin1
  ((0.05, 0.4, 0.86), False),   # bin2, wrong quadrant
  ((0.2, 0.4, 0.95), False),    # above the bin (still carried high)
])
def test_success_is_robosuites_quadrant_test(env, xyz, inside):
  qpos = env._data0.qpos.at[can.CAN_QPOS].set(jnp.array([*xyz, 1.0, 0.0, 0.0, 0.0]))
  assert bool(env.success(env._data0.replace(qpos=qpos))) == inside


def test_object_obs_is_the_can_pose_in_the_eef_frame(env):
  m, d = _settled(env, np.zeros(10))
  data = mjx.put_data(m, d)
  obj = np.asarray(env._observe(data)["object"])
  assert obj.shape == (14,)
  eef_pos, eef_mat = d.site_xpos[env.eef_site], d.site_xmat[env.eef_site].reshape(3, 3)
  can_pos = d.qpos[can.CAN_QPOS][:3]
  np.testing.assert_allclose(obj[:3], can_pos, atol=1e-5)
  np.testing.assert_allclose(obj[7:10], eef_mat.T @ (can_pos - eef_pos), atol=1e-5)
  rel_q = obj[10:]  # xyzw of eef_mat^T @ can_mat
  can_mat = np.asarray(osc.quat_wxyz_to_mat(jnp.asarray(d.qpos[can.CAN_QPOS][3:])))
  np.testing.assert_allclose(osc.quat_wxyz_to_mat(jnp.concatenate([rel_q[3:], rel_q[:3]])),
                             eef_mat.T @ can_mat, atol=1e-5)


def test_can_smoke_config_trains_and_evaluates_in_the_mjx_env(tmp_path, write_robomimic_demos):
  """can:smoke reads the same robomimic keys (object 14-D), trains, and evaluates closed-loop in the MJX
  Can."""
  import json

  from ejax import config, train
  path = write_robomimic_demos(tmp_path / "can.hdf5", object_dim=14, seed=2)
  cfg = config.apply_overrides(config.load("can:smoke"), [f"data.path={path}"])
  assert cfg.eval.env == "can" and cfg.eval.max_steps == 8 and tuple(cfg.data.obs_keys)[0] == "object"
  _, state = train.train(cfg, tmp_path / "run", progress=False)
  assert int(state.step) == 10
  report = json.loads((tmp_path / "run" / "report.json").read_text())
  assert report["train_steps"] == 10
  final = report["final_eval"]
  assert final["episodes"] == 2 and final["nonfinite"] == 0
  assert final["mean_length"] == 8  # no can in bin2 after 8 random steps: ran to the limit


@pytest.fixture(scope="module")
def grasp_trace(env):
  """The Can expert (no noise, fixed pace) on a can placed under the start pose: down, pinch, lift."""
  from envs.robomimic import experts
  init = np.zeros(10)
  init[7:] = [-0.142, 0.15, 0.3]  # the can at (-0.042, -0.1), under the start eef
  return experts.trace(env, "can", init, 40, hover=0.04, gain=1.3, depth=0.014, squeeze=6, yaw=0.2, noise=0.0)


def test_mjx_matches_cpu_mujoco_through_a_can_grasp(env, grasp_trace):
  """The MJX run's actions replayed on CPU MuJoCo with the same controller: the gripper comes down,
  pinches the can and lifts it, and arm, fingers and can agree."""
  from envs.robomimic import experts
  start, act_Tx7, qpos_TxQ, phase_T = grasp_trace
  can_z = qpos_TxQ[:, can.CAN_QPOS][:, 2]
  assert phase_T[-1] >= experts.C_LIFT and can_z[-1] > can_z[0] + 0.05  # lifted in MJX
  cpu_TxQ = env.cpu_replay(start, act_Tx7)
  assert cpu_TxQ[-1, can.CAN_QPOS][2] > can_z[0] + 0.05  # lifted on CPU too
  err = np.abs(cpu_TxQ - qpos_TxQ)  # measured: <= 2.3e-6 rad / 3.3e-8 m / 3.0e-6 m (CPU)
  assert err[:, :7].max() < 2e-4, err[:, :7].max()                          # arm joints, rad
  assert err[:, 7:9].max() < 2e-5, err[:, 7:9].max()                        # fingers, m
  assert err[:, can.CAN_QPOS][:, :3].max() < 2e-4, err[:, can.CAN_QPOS][:, :3].max()  # can position, m
