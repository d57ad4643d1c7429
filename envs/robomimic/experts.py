"""Scripted experts for the robomimic tasks: pure functions of (observation, expert state, key), vmapped.

They read only robomimic observations (robot0_eef_pos / quat, object), never the simulator, and draw
per-episode parameters (hover height, speed, grasp depth, how long to squeeze, which of the cube's
equivalent grasp yaws to take, noise level) plus per-step action noise, so demonstrations vary in path
and timing and the grasp yaw is genuinely bimodal.

    init_fn, act_fn = experts.make("lift")
    expert_state = jax.vmap(init_fn)(keys_B)
    action_Bx7, expert_state = jax.vmap(act_fn)(obs_B, expert_state, keys_B)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.robomimic import osc

APPROACH, DESCEND, GRASP, LIFT = 0, 1, 2, 3
DOWN_3x3 = jnp.diag(jnp.array([1.0, -1.0, -1.0]))  # gripper z axis pointing down, fingers along world y


def yaw_of_quat_xyzw(q_4):
  x, y, z, w = q_4
  return jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap(angle, period):
  """angle into [-period / 2, period / 2)."""
  return jnp.mod(angle + period / 2, period) - period / 2


def rz(yaw):
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_action(eef_pos_3, eef_quat_xyzw, target_pos_3, target_mat_3x3, pos_gain, rot_gain):
  """Delta action in [-1, 1]^6 steering toward a target pose (a P-controller in action units)."""
  cur_3x3 = osc.quat_wxyz_to_mat(jnp.concatenate([eef_quat_xyzw[3:], eef_quat_xyzw[:3]]))
  rot_err_3 = osc.mat_to_axisangle(target_mat_3x3 @ cur_3x3.T)
  dpos = pos_gain * (target_pos_3 - eef_pos_3) / osc.POS_SCALE
  drot = rot_gain * rot_err_3 / osc.ROT_SCALE
  return jnp.clip(jnp.concatenate([dpos, drot]), -1.0, 1.0), jnp.linalg.norm(rot_err_3)


# -- Lift ------------------------------------------------------------------------------------------
def lift_init(key):
  ks = jax.random.split(key, 8)
  u = lambda k, lo, hi: jax.random.uniform(k, (), minval=lo, maxval=hi)
  return {
    "phase": jnp.zeros((), jnp.int32), "timer": jnp.zeros((), jnp.int32),
    "hover": u(ks[0], 0.03, 0.09),            # approach height above the cube centre
    "gain": u(ks[1], 0.6, 1.4),               # speed of the whole motion
    "depth": u(ks[2], -0.008, 0.004),         # grasp height offset from the cube centre
    "squeeze": jax.random.randint(ks[3], (), 6, 12),  # steps closing the gripper before lifting
    "alt_yaw": jax.random.bernoulli(ks[4], 0.3),      # take the other of the two nearest grasp yaws
    "noise": u(ks[5], 0.0, 0.15),              # per-step action noise std (action units)
    "lift": u(ks[6], 0.08, 0.15),              # how high to lift
    "grasp_pos": jnp.zeros(3),
  }


def lift_act(obs, es, key):
  eef_pos_3, eef_quat = obs["robot0_eef_pos"], obs["robot0_eef_quat"]
  cube_pos_3, cube_quat = obs["object"][:3], obs["object"][3:7]
  yaw = wrap(yaw_of_quat_xyzw(cube_quat), jnp.pi / 2)           # nearest of the 4 symmetric yaws
  yaw = jnp.where(es["alt_yaw"], yaw - jnp.sign(yaw) * jnp.pi / 2, yaw)
  target_mat = rz(yaw) @ DOWN_3x3
  phase, timer = es["phase"], es["timer"]
  hover_3 = cube_pos_3 + jnp.array([0.0, 0.0, es["hover"]])
  grasp_3 = cube_pos_3 + jnp.array([0.0, 0.0, es["depth"]])
  lift_3 = es["grasp_pos"] + jnp.array([0.0, 0.0, es["lift"]])
  target_3 = jnp.select([phase == APPROACH, phase == DESCEND, phase == GRASP], [hover_3, grasp_3, grasp_3],
                        lift_3)
  action_6, rot_err = pose_action(eef_pos_3, eef_quat, target_3, target_mat, es["gain"], es["gain"])
  noise_6 = es["noise"] * jax.random.normal(key, (6,))
  action_6 = jnp.clip(action_6 + noise_6, -1.0, 1.0)
  grip = jnp.where(phase >= GRASP, 1.0, -1.0)
  dist = jnp.linalg.norm(target_3 - eef_pos_3)
  xy_dist = jnp.linalg.norm((target_3 - eef_pos_3)[:2])
  advance = jnp.select(
    [phase == APPROACH, phase == DESCEND, phase == GRASP],
    [(dist < 0.02) & (rot_err < 0.1), (xy_dist < 0.008) & (dist < 0.01), timer >= es["squeeze"]], False)
  new_phase = jnp.minimum(phase + advance.astype(jnp.int32), LIFT)
  es = dict(es, phase=new_phase, timer=jnp.where(advance, 0, timer + 1),
            grasp_pos=jnp.where((phase == GRASP) & advance, eef_pos_3, es["grasp_pos"]))
  return jnp.concatenate([action_6, grip[None]]), es


# -- Can -------------------------------------------------------------------------------------------
C_APPROACH, C_DESCEND, C_GRASP, C_LIFT, C_CARRY, C_LOWER, C_RELEASE, C_RETREAT = range(8)
CARRY_Z = 1.02
# Where the can is put down: inside its quadrant (x in (0.1, 0.295), y in (0.28, 0.525)) on the side nearer
# the arm; the quadrant's far corner is at the edge of the Panda's reach with the gripper pointing down.
DROP_XY = (0.145, 0.34)
GRASP_XY_TOL = 0.004  # close the gripper once the eef is this close (xy) to the can's axis
NOISE_AT_GRASP = 0.3  # action-noise scale while descending onto the can and closing
# Success (robosuite's) needs the eef more than can.RELEASE_DIST (4.24 cm) from the can, and the pinch
# holds it 1-2 cm from the can's centre: once the can is down the expert opens the gripper where it is,
# then, with the fingers clear of the can's side, rises straight up (as a human demonstrator backs off).
RELEASE_OPEN = 0.075  # finger gap (robot0_gripper_qpos[0] - [1], 0.08 fully open) at which it rises
RELEASE_MAX_STEPS = 12  # ... or after this many steps of opening (the command opens fully in 8)


def can_init(key):
  ks = jax.random.split(key, 9)
  u = lambda k, lo, hi, shape=(): jax.random.uniform(k, shape, minval=lo, maxval=hi)
  return {
    "phase": jnp.zeros((), jnp.int32), "timer": jnp.zeros((), jnp.int32),
    # hover: the open pads (their bottom 8 mm below the eef) pass over the can's top (+6 cm) by 1-5 cm on the
    # way there. From a hover of 4-7 cm the leading finger swept into the can's top and knocked it over (14 of
    # 128 episodes, once the can no longer sank through the floor; it had been grasped from under it).
    # grasp on the upper part of the can's straight side: below ~+0.9 cm the hand's body meets its top
    "hover": u(ks[0], 0.08, 0.12), "gain": u(ks[1], 0.6, 1.4), "depth": u(ks[2], 0.010, 0.018),
    "squeeze": jax.random.randint(ks[3], (), 6, 12), "yaw": u(ks[4], -0.6, 0.6),
    "noise": u(ks[5], 0.0, 0.15), "carry_z": u(ks[6], CARRY_Z - 0.02, CARRY_Z + 0.04),
    "drop_xy": u(ks[7], -0.015, 0.015, (2,)), "grasp_pos": jnp.zeros(3), "release_pos": jnp.zeros(3),
  }


def can_act(obs, es, key):
  from envs.robomimic import can as can_task
  eef_pos_3, eef_quat = obs["robot0_eef_pos"], obs["robot0_eef_quat"]
  can_3 = obs["object"][:3]
  target_mat = rz(es["yaw"]) @ DOWN_3x3
  phase, timer = es["phase"], es["timer"]
  drop_xy = jnp.array(DROP_XY) + es["drop_xy"]
  targets = [
    can_3 + jnp.array([0.0, 0.0, es["hover"]]),
    can_3 + jnp.array([0.0, 0.0, es["depth"]]),
    es["grasp_pos"],
    jnp.concatenate([es["grasp_pos"][:2], es["carry_z"][None]]),
    jnp.concatenate([drop_xy, es["carry_z"][None]]),
    jnp.concatenate([drop_xy, (can_task.FLOOR + can_task.CAN_HALF_HEIGHT - 0.005 + es["depth"])[None]]),
    es["release_pos"],  # open the gripper where the can was put down
    jnp.concatenate([es["release_pos"][:2], es["carry_z"][None]]),  # then straight up
  ]
  target_3 = jnp.select([phase == i for i in range(C_RETREAT)], targets[:C_RETREAT], targets[C_RETREAT])
  action_6, rot_err = pose_action(eef_pos_3, eef_quat, target_3, target_mat, es["gain"], es["gain"])
  # less noise while the fingers close: the pads are 17 mm wide, and a can pinched off their centre line
  # (as the 8 mm tolerance and full noise left it) slipped out of the pinch during the carry; and while the
  # open fingers (7 mm clear of the can's side each) let go and rise past it
  noise = es["noise"] * jnp.where((phase == C_DESCEND) | (phase == C_GRASP) | (phase >= C_RELEASE),
                                  NOISE_AT_GRASP, 1.0)
  action_6 = jnp.clip(action_6 + noise * jax.random.normal(key, (6,)), -1.0, 1.0)
  grip = jnp.where((phase >= C_GRASP) & (phase < C_RELEASE), 1.0, -1.0)
  err_3 = target_3 - eef_pos_3
  dist, xy_dist = jnp.linalg.norm(err_3), jnp.linalg.norm(err_3[:2])
  gap = obs["robot0_gripper_qpos"][0] - obs["robot0_gripper_qpos"][1]
  advance = jnp.select(
    [phase == C_APPROACH, phase == C_DESCEND, phase == C_GRASP, phase == C_LIFT, phase == C_CARRY,
     phase == C_LOWER, phase == C_RELEASE],
    [(dist < 0.02) & (rot_err < 0.1), (xy_dist < GRASP_XY_TOL) & (dist < 0.01), timer >= es["squeeze"],
     eef_pos_3[2] > es["carry_z"] - 0.03, xy_dist < 0.025,
     # down: at the target (the can on the floor), or the can within 5 mm of resting on it
     (dist < 0.01) | (can_3[2] < can_task.FLOOR + can_task.CAN_HALF_HEIGHT + 0.005),
     (gap > RELEASE_OPEN) | (timer >= RELEASE_MAX_STEPS)], False)
  es = dict(es, phase=jnp.minimum(phase + advance.astype(jnp.int32), C_RETREAT),
            timer=jnp.where(advance, 0, timer + 1),
            grasp_pos=jnp.where((phase == C_DESCEND) & advance, eef_pos_3, es["grasp_pos"]),
            release_pos=jnp.where((phase == C_LOWER) & advance, eef_pos_3, es["release_pos"]))
  return jnp.concatenate([action_6, grip[None]]), es


# -- Square ----------------------------------------------------------------------------------------
S_APPROACH, S_DESCEND, S_GRASP, S_LIFT, S_CARRY, S_LOWER = range(6)


def square_init(key):
  ks = jax.random.split(key, 9)
  u = lambda k, lo, hi: jax.random.uniform(k, (), minval=lo, maxval=hi)
  return {
    "phase": jnp.zeros((), jnp.int32), "timer": jnp.zeros((), jnp.int32),
    "hover": u(ks[0], 0.04, 0.10), "gain": u(ks[1], 0.6, 1.4),
    "depth": u(ks[2], 0.0, 0.005),              # grasp height above the handle's centre
    "squeeze": jax.random.randint(ks[3], (), 6, 12), "noise": u(ks[4], 0.0, 0.15),
    # carried with the nut's bottom 2.5-6.5 cm above the peg top (0.95)
    "carry_z": u(ks[5], 1.00, 1.04),
    # where along the handle (from the ring centre) the pads close: clear of the ring (its outer face is at
    # 0.04375, the pads are 8.5 mm half-wide) and of the handle's end (0.07925)
    "grasp_x": u(ks[6], 0.056, 0.064),
    "grasp_pos": jnp.zeros(3), "grasp_yaw": jnp.zeros(()), "carry_yaw": jnp.zeros(()),
    "final_yaw": jnp.zeros(()),
  }


def square_yaws(nut_yaw):
  """-> (gripper yaw to grasp the handle at, nut yaw to put it on the peg with, gripper yaw then).

  The pads close across the handle (the gripper's finger axis along the nut's y): gripper yaw = nut yaw
  mod pi, taken in [-pi/2, pi/2). The nut goes onto the peg at the multiple of pi/2 nearest its yaw (the
  ring is square), except with the handle pointing away from the arm (+x, where the handle's end is past
  the Panda's reach with the gripper pointing down): then +-pi/2. So the gripper turns by at most pi/2
  and ends within [-pi/2, pi/2]."""
  k = jnp.mod(jnp.round(nut_yaw / (jnp.pi / 2)), 4)
  k = jnp.where(k == 0, jnp.where(wrap(nut_yaw, 2 * jnp.pi) >= 0, 1.0, 3.0), k)
  final_yaw = k * jnp.pi / 2
  grasp_yaw = wrap(nut_yaw, jnp.pi)
  return grasp_yaw, final_yaw, grasp_yaw + wrap(final_yaw - nut_yaw, 2 * jnp.pi)


def square_act(obs, es, key):
  from envs.robomimic import square as sq
  eef_pos_3, eef_quat = obs["robot0_eef_pos"], obs["robot0_eef_quat"]
  nut_3, nut_quat = obs["object"][:3], obs["object"][3:7]
  nut_yaw = yaw_of_quat_xyzw(nut_quat)
  phase, timer = es["phase"], es["timer"]
  grasp_yaw, final_yaw, carry_yaw = square_yaws(nut_yaw)
  handle_xy = nut_3[:2] + es["grasp_x"] * jnp.array([jnp.cos(nut_yaw), jnp.sin(nut_yaw)])
  # over the peg: the eef where it puts the ring's centre on the peg's axis, from the nut's pose as seen now
  over_peg_xy = jnp.array(sq.PEG_POS_3[:2]) + (eef_pos_3 - nut_3)[:2]
  z = lambda v: jnp.reshape(v, (1,))
  targets = [
    jnp.concatenate([handle_xy, z(nut_3[2] + es["hover"])]),
    jnp.concatenate([handle_xy, z(nut_3[2] + es["depth"])]),
    es["grasp_pos"],
    jnp.concatenate([es["grasp_pos"][:2], z(es["carry_z"])]),
    jnp.concatenate([over_peg_xy, z(es["carry_z"])]),
    # push the nut down the peg: aim the eef so the nut would rest on the table
    jnp.concatenate([over_peg_xy, z(eef_pos_3[2] + sq.TABLE_TOP + sq.NUT_HALF_THICK - 0.01 - nut_3[2])]),
  ]
  target_3 = jnp.select([phase == i for i in range(5)], targets[:5], targets[5])
  yaw = jnp.where(phase <= S_DESCEND, grasp_yaw,
                  jnp.where(phase >= S_CARRY, es["carry_yaw"], es["grasp_yaw"]))
  action_6, rot_err = pose_action(eef_pos_3, eef_quat, target_3, rz(yaw) @ DOWN_3x3, es["gain"], es["gain"])
  ring_err = jnp.linalg.norm(nut_3[:2] - jnp.array(sq.PEG_POS_3[:2]))
  precise = ((phase == S_DESCEND) | (phase == S_GRASP) | (phase == S_LOWER)
             | ((phase == S_CARRY) & (ring_err < 0.03)))
  noise = es["noise"] * jnp.where(precise, NOISE_AT_GRASP, 1.0)
  action_6 = jnp.clip(action_6 + noise * jax.random.normal(key, (6,)), -1.0, 1.0)
  grip = jnp.where(phase >= S_GRASP, 1.0, -1.0)
  err_3 = target_3 - eef_pos_3
  dist, xy_dist = jnp.linalg.norm(err_3), jnp.linalg.norm(err_3[:2])
  yaw_err = jnp.abs(wrap(nut_yaw - es["final_yaw"], jnp.pi / 2))
  advance = jnp.select(
    [phase == S_APPROACH, phase == S_DESCEND, phase == S_GRASP, phase == S_LIFT, phase == S_CARRY],
    [(dist < 0.02) & (rot_err < 0.1), (xy_dist < GRASP_XY_TOL) & (dist < 0.008), timer >= es["squeeze"],
     eef_pos_3[2] > es["carry_z"] - 0.02, (ring_err < 0.004) & (yaw_err < 0.08)], False)
  at_grasp = (phase == S_DESCEND) & advance
  es = dict(es, phase=jnp.minimum(phase + advance.astype(jnp.int32), S_LOWER),
            timer=jnp.where(advance, 0, timer + 1),
            grasp_pos=jnp.where(at_grasp, eef_pos_3, es["grasp_pos"]),
            grasp_yaw=jnp.where(at_grasp, grasp_yaw, es["grasp_yaw"]),
            carry_yaw=jnp.where(at_grasp, carry_yaw, es["carry_yaw"]),
            final_yaw=jnp.where(at_grasp, final_yaw, es["final_yaw"]))
  return jnp.concatenate([action_6, grip[None]]), es


EXPERTS = {"lift": (lift_init, lift_act), "can": (can_init, can_act), "square": (square_init, square_act)}


def make(task: str):
  """-> (init_fn(key) -> expert state, act_fn(obs, expert state, key) -> (action_7, expert state))."""
  if task not in EXPERTS:
    raise KeyError(f"no scripted expert for task {task!r}; known: {sorted(EXPERTS)}")
  return EXPERTS[task]


def trace(env, task: str, init, num_steps: int, **expert_params):
  """The task's expert with fixed parameters (e.g. noise=0.0) from one initial state, the reset and the
  steps in one compiled call (on this repo's CPU: ~23 s to compile for Square; an un-jitted reset_to,
  op by op, costs more than that). -> (start state, actions (T, 7), qpos (T, nq), expert phases (T,)),
  as numpy."""
  init_fn, act_fn = make(task)

  def body(carry, key):
    state, es = carry
    a_7, es = act_fn(state.obs, es, key)
    state = env.step(state, a_7)
    return (state, es), (a_7, state.data.qpos, es["phase"])

  def run(init_I):
    start = env.reset_to(init_I)
    es = init_fn(jax.random.key(0))
    es = dict(es, **{k: jnp.asarray(v, es[k].dtype) for k, v in expert_params.items()})
    _, out = jax.lax.scan(body, (start, es), jax.random.split(jax.random.key(1), num_steps))
    return start, out

  start, (act_Tx7, qpos_TxQ, phase_T) = jax.device_get(
    jax.jit(run, compiler_options=env.compiler_options)(jnp.asarray(init, jnp.float32)))
  return start, act_Tx7, qpos_TxQ, phase_T
