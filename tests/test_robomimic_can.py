"""Can (PickPlaceCan) on MJX: robosuite's success test (the bin quadrant, and the gripper away from the
can), the can standing in its bin, robomimic's 14-D object observation (pose in the eef frame), MJX-vs-CPU
parity through a grasp (one compiled scan), the can and the fingers against the bin floor and walls (one
compiled call, with CPU parity), and the default config's policy. can:smoke training and evaluating:
tests/test_robomimic_abs.py."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs import registry
from envs.robomimic import can, osc, panda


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
  # (the eef site of the bare data is at the origin, > 0.9 m from every can here: the gripper is away)
  qpos = env._data0.qpos.at[can.CAN_QPOS].set(jnp.array([*xyz, 1.0, 0.0, 0.0, 0.0]))
  assert bool(env.success(env._data0.replace(qpos=qpos))) == inside


def test_success_needs_the_gripper_away_from_the_can(env, grasp_trace):
  """robosuite's _check_success also asks r_reach = 1 - tanh(10 |eef - can|) < 0.6, i.e. the eef site more
  than 4.24 cm from the can's body position. The can in its quadrant of bin2 with the gripper holding it
  (the eef where the grasp trace's pinch holds it, measured on CPU MuJoCo: ~1.4 cm above the can's centre)
  is no success; the same can with the gripper 20 cm above it is one, and the edge lies at 4.24 cm."""
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = grasp_trace[2][-1]  # the can lifted in the pinch
  mujoco.mj_kinematics(m, d)
  held_3 = d.site_xpos[env.eef_site] - d.qpos[can.CAN_QPOS][:3]
  assert np.linalg.norm(held_3) < 0.03, held_3
  can_3 = np.array([0.2, 0.4, can.FLOOR + can.CAN_HALF_HEIGHT])  # standing in its quadrant of bin2
  qpos = env._data0.qpos.at[can.CAN_QPOS].set(jnp.asarray([*can_3, 1.0, 0.0, 0.0, 0.0]))
  data = env._data0.replace(qpos=qpos)
  assert bool(env.in_target_bin(data))

  def success_with_eef_at(eef_3):
    return bool(env.success(data.replace(site_xpos=data.site_xpos.at[env.eef_site].set(eef_3))))

  assert not success_with_eef_at(can_3 + held_3)  # held: in the bin, but no success
  assert success_with_eef_at(can_3 + np.array([0.0, 0.0, 0.2]))  # let go, the gripper far above
  np.testing.assert_allclose(can.RELEASE_DIST, np.arctanh(0.4) / 10)
  for direction in np.eye(3):
    assert not success_with_eef_at(can_3 + (can.RELEASE_DIST - 1e-3) * direction)
    assert success_with_eef_at(can_3 + (can.RELEASE_DIST + 1e-3) * direction)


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


@pytest.mark.parametrize("exp,object_dim,num_params", [
    ("can", 14, 1_971_466), ("square", 14, 1_971_466), ("lift", 10, 1_970_183),
    ("square:delta", 14, 1_970_695), ("can:delta", 14, 1_970_695)])
def test_default_config_is_the_policy_results_measured(exp, object_dim, num_params):
  """Each arm task's default config builds the 1.97 M-parameter policy of RESULTS.md's runs (the
  parameter counts their report.json and group_sweep.json files record), at 8,000 steps of batch 64:
  Lift on 7-D deltas at noise 0, Can and Square on 10-D absolute goals at the trained noise 1; the `large`
  variant keeps PushT's backbone, the library's optimiser and the task's action space."""
  from ejax import config
  from ejax.model import policy_net
  from experiments import _base
  cfg = config.load(exp)
  absolute = cfg.data.action_key == "actions_abs"
  assert absolute == (exp in ("can", "square"))
  assert cfg.eval.env == exp.split(":")[0] + ("_abs" if absolute else "")
  net = policy_net.build(cfg.model, action_dim=10 if absolute else 7, obs_horizon=cfg.data.obs_horizon,
                         horizon=cfg.data.horizon)
  shapes = jax.eval_shape(lambda k: policy_net.init_params(net, k, object_dim + 3 + 4 + 2), jax.random.key(0))
  assert policy_net.count_params(shapes) == num_params
  assert (cfg.train.num_steps, cfg.train.batch_size, cfg.optim.lr) == (8000, 64, 1e-3)
  assert cfg.model.noise_scale == (1.0 if absolute else 0.0)
  assert cfg.eval.max_steps == 400 and cfg.eval.num_envs == 1000
  task = exp.split(":")[0]
  large, pusht = config.load(f"{task}:large"), config.load("pusht")
  assert (large.model.width, large.model.depth, large.model.head_width, large.train.batch_size) == (
      pusht.model.width, pusht.model.depth, pusht.model.head_width, pusht.train.batch_size)
  assert large.optim.lr == _base.base_config().optim.lr == 1e-4  # the library's, not PushT's 4e-4
  assert large.train.num_epochs == 1000 and large.train.num_steps == 0
  default = config.load(task)
  assert (large.data.action_key, large.eval.env, large.model.noise_scale) == (
      default.data.action_key, default.eval.env, default.model.noise_scale)


def test_robomimic_config_names_a_bad_action_space():
  from experiments import lift
  with pytest.raises(ValueError, match="actions must be 'delta' or 'abs', got 'absolute'"):
    lift.robomimic_config("square", "default", actions="absolute")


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


# -- the can and the fingers against the bin floor and walls (MJX) ----------------------------------
_S = float(np.sqrt(0.5))
_WALL_X = can.BIN1_2[0] - can.BIN_SIZE_2[0] / 2 + can.WALL_HALF_THICK  # bin1's -x wall, inner face
_WALL_Y = can.BIN1_2[1] + can.BIN_SIZE_2[1] / 2 - can.WALL_HALF_THICK  # bin1's +y wall (towards bin2)
_UP_Z, _LYING_Z = can.FLOOR + can.CAN_HALF_HEIGHT, can.FLOOR + can.CAN_RADIUS
_AT_X, _AT_Y = _WALL_X + can.CAN_RADIUS, _WALL_Y - can.CAN_RADIUS  # can centre touching the wall
# name: (can qpos: pos, quat wxyz; can qvel: linear, angular; gripper driven into bin1's +y wall)
_FREE = {
  "upright_drop": ([0.1, -0.25, _UP_Z + 0.05, 1, 0, 0, 0], [0] * 6, False),
  "lying_drop": ([0.1, -0.25, _LYING_Z + 0.05, _S, _S, 0, 0], [0] * 6, False),
  "upright_into_x_wall": ([_AT_X + 0.01, -0.25, _UP_Z, 1, 0, 0, 0], [-1, 0, 0, 0, 0, 0], False),
  "lying_into_y_wall": ([0.1, _AT_Y - 0.01, _LYING_Z, _S, 0, _S, 0], [0, 1, 0, 0, 0, 0], False),
  "gripper_into_y_wall": ([0.2, -0.4, _UP_Z, 1, 0, 0, 0], [0] * 6, True),
}
_FREE_STEPS, _DESCEND_STEPS = 30, 10


@pytest.fixture(scope="module")
def free_runs(env):
  """Every case of _FREE from the arm's start pose in one compiled call (30 steps, 1.5 s): the can set
  free in bin1, the arm holding still; or the open gripper lowered until its fingertips are 5 cm above
  the floor (10 steps), then driven at full speed toward bin1's +y wall.
  -> {name: (start state, actions (T, 7), qpos (T, nq), finger tip capsules' centres (T, 2, 3))}."""
  q_Cx7, v_Cx6, push_C = (jnp.array([c[i] for c in _FREE.values()], jnp.float32) for i in range(3))
  tips = jnp.array([env.mj_model.geom(g).id for g in panda.TIP_GEOMS])

  def run(q_7, v_6, push):
    start = env.reset_to(jnp.zeros(10))
    # (each substep starts with fresh kinematics, so the moved can needs no forward pass here)
    start = start.replace(data=start.data.replace(qpos=start.data.qpos.at[can.CAN_QPOS].set(q_7),
                                                  qvel=start.data.qvel.at[panda.NV_ROBOT:].set(v_6)))

    def body(state, t):
      dz = (can.FLOOR + 0.058 - state.obs["robot0_eef_pos"][2]) / osc.POS_SCALE
      a_7 = jnp.array([0.0, jnp.where(t >= _DESCEND_STEPS, 1.0, 0.0), jnp.clip(dz, -1, 1), 0, 0, 0, -1.0])
      a_7 = jnp.where(push > 0, a_7, jnp.zeros(7))
      state = env.step(state, a_7)
      return state, (a_7, state.data.qpos, state.data.geom_xpos[tips])

    return start, jax.lax.scan(body, start, jnp.arange(_FREE_STEPS))[1]

  start, (act, qpos, tip) = jax.device_get(
    jax.jit(jax.vmap(run), compiler_options=env.compiler_options)(q_Cx7, v_Cx6, push_C))
  return {name: (jax.tree.map(lambda x, i=i: x[i], start), act[i], qpos[i], tip[i])
          for i, name in enumerate(_FREE)}


def test_a_dropped_can_comes_to_rest_on_the_bin_floor(free_runs):
  """Dropped from 5 cm, the can rests on the floor upright (centre 6 cm up) or on its side (3.3 cm up)
  and stays there; before the side capsule touched the floor, a can on its side sank through it."""
  for name, rest_z in (("upright_drop", _UP_Z), ("lying_drop", _LYING_Z)):
    can_z_T = free_runs[name][2][:, can.CAN_QPOS][:, 2]
    np.testing.assert_allclose(can_z_T[-10:], rest_z, atol=1.5e-3, err_msg=name)  # the last 0.5 s
    assert can_z_T.min() > rest_z - 0.015, (name, can_z_T.min())  # the impact sinks it < 1.5 cm


def test_a_can_pushed_into_a_wall_stops_at_it(free_runs):
  """Sent at 1 m/s toward bin1's -x wall (standing) and +y wall (on its side, rolling), the can reaches the
  wall's inner face and goes no further than contact softness lets it (< 5 mm into a 2 cm wall); it ends
  inside the bin. Without the can-wall pairs it went on through the wall."""
  x_T = free_runs["upright_into_x_wall"][2][:, can.CAN_QPOS][:, 0]
  assert _AT_X - 5e-3 < x_T.min() < _AT_X + 1e-3 and x_T[-1] > _AT_X - 1e-3, (x_T.min() - _AT_X, x_T[-1])
  y_T = free_runs["lying_into_y_wall"][2][:, can.CAN_QPOS][:, 1]
  assert _AT_Y - 1e-3 < y_T.max() < _AT_Y + 5e-3 and y_T[-1] < _AT_Y + 1e-3, (y_T.max() - _AT_Y, y_T[-1])


def test_the_fingers_are_stopped_by_a_wall(free_runs):
  """The open gripper driven sideways at full speed into bin1's +y wall, fingertips below its top: the
  leading finger reaches the wall's inner face and stops there (its servo gives way, so the finger is
  pushed shut, as a real one would be), never into the wall or through it into bin2."""
  _, _, _, tip_Tx2x3 = free_runs["gripper_into_y_wall"]
  bottom_T = tip_Tx2x3[:, :, 2].min(1) - (0.0445 - 0.0085) / 2 - 0.0085  # capsule's lowest point
  assert bottom_T[_DESCEND_STEPS:].max() < can.FLOOR + 2 * can.WALL_HALF_HEIGHT - 0.03  # well below the top
  face_T = tip_Tx2x3[:, :, 1].max(1) + 0.0085  # the leading finger's outer face
  assert _WALL_Y - 3e-3 < face_T.max() < _WALL_Y + 3e-3, face_T.max() - _WALL_Y


def test_mjx_matches_cpu_mujoco_on_the_floor_and_at_the_wall(env, free_runs):
  """The drops and the gripper against the wall replayed on CPU MuJoCo (float64, its C collision) with the
  same controller: same resting heights and the same stop at the wall (the grasp parity's tolerances;
  measured: arm <= 7.5e-7 rad, fingers <= 3.7e-7 m, can <= 2.5e-5 m, the largest at the upright impact)."""
  for name in ("upright_drop", "lying_drop", "gripper_into_y_wall"):
    start, act_Tx7, qpos_TxQ, _ = free_runs[name]
    err = np.abs(env.cpu_replay(start, act_Tx7) - qpos_TxQ)
    assert err[:, :7].max() < 2e-4, (name, err[:, :7].max())                             # arm joints, rad
    assert err[:, 7:9].max() < 2e-5, (name, err[:, 7:9].max())                           # fingers, m
    assert err[:, can.CAN_QPOS][:, :3].max() < 2e-4, (name, err[:, can.CAN_QPOS][:, :3].max())  # can, m
