"""What Lift, Can and Square share: the Panda scene, 20 Hz OSC_POSE control, robomimic observations.

A task supplies its objects (MJCF + contact pairs), how to place them from an initial-state vector, its
success test and its `object` observation; this class does the rest as pure functions:

    env = envs.robomimic.lift.Lift()
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, 1000))
    state = jax.jit(jax.vmap(env.step))(state, action_Bx7)   # robomimic delta actions in [-1, 1]

Actions (``action_mode``): ``"delta"`` (robomimic's datasets, robosuite's default) takes 7-D
[dpos 3, drot axis-angle 3, gripper] in [-1, 1], scaled and added to the current end-effector pose;
``"abs"`` (robosuite's control_delta=False, Diffusion Policy's abs_action) takes 10-D [goal pos 3, goal
rotation 6-D 6, gripper] (``osc.set_goal_abs``), the registry's ``lift_abs`` / ``can_abs`` / ``square_abs``.
Either way the goal is held for the control step's substeps; only the gripper command is clipped to [-1, 1]
in abs mode.

Initial-state vector (what `reset_to` takes, `initial_states` draws): [arm joint noise 7, task's
object parameters...]. Control: 20 Hz, `n_substeps` physics substeps of 0.05 / n_substeps s; per substep
the kinematics are refreshed, the OSC torques recomputed toward the goal set at the policy step, and the
gripper command moved toward open/closed at robosuite's rate (full travel in 0.4 s).
reward = 1 on success (robosuite's sparse reward), done on success, at `max_steps` or on non-finite
physics; a done state is frozen.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs import base, mjrender
from envs.robomimic import osc, panda

CONTROL_DT = 0.05  # 20 Hz
GRIPPER_TRAVEL_S = 0.4  # robosuite: 0.01 of the [-1, 1] command per 2 ms step


EPISODE_CHUNK_CPU = 250


class ArmTask:
  """Base of the robomimic tasks. Subclasses set NAME, OBJECT_DIM, INIT_DIM and implement
  objects_xml(), pairs_xml(), sample_object_init(key), place_objects(qpos, init), success(data),
  object_obs(data, eef_pos_3, eef_mat_3x3)."""

  NAME = ""
  BASE_POS_3 = panda.BASE_POS_3
  OBJECT_DIM = 0
  INIT_DIM = 0  # object parameters in the initial-state vector
  # the videos' view: the workspace from the front left, above the table (world z of the table top ~0.8 m)
  CAMERA = mjrender.Camera(lookat=(0.0, 0.0, 0.95), distance=1.7, azimuth=135.0, elevation=-30.0)
  FINGER_TIPS = False  # add panda.TIP_GEOMS (finger outline capsules) for the task's pairs

  ACTION_MODES = {"delta": 7, "abs": 10}  # action size of each mode

  def __init__(self, max_steps: int = 400, n_substeps: int = 10, solver_iterations: int = 6,
               ls_iterations: int = 6, action_mode: str = "delta"):
    if action_mode not in self.ACTION_MODES:
      raise ValueError(f"unknown action_mode {action_mode!r}; valid: {sorted(self.ACTION_MODES)}")
    self.action_mode = action_mode
    self.max_steps = int(max_steps)
    self.n_substeps = int(n_substeps)
    self.mj_model = self.load_mj_model(solver_iterations, ls_iterations)
    self.mjx_model = mjx.put_model(self.mj_model)
    self._data0 = mjx.make_data(self.mjx_model)
    self._qpos0 = jnp.asarray(self.mj_model.qpos0, jnp.float32)
    self.eef_site = self.mj_model.site("eef").id
    self.action_size = self.ACTION_MODES[action_mode]
    self.observation_shapes = {
      "robot0_eef_pos": (3,), "robot0_eef_quat": (4,), "robot0_gripper_qpos": (2,),
      "robot0_gripper_qvel": (2,), "robot0_joint_pos": (7,), "robot0_joint_pos_cos": (7,),
      "robot0_joint_pos_sin": (7,), "robot0_joint_vel": (7,), "object": (self.OBJECT_DIM,),
    }

  @property
  def compiler_options(self) -> dict:
    return base.compiler_options()

  @property
  def episode_chunk(self) -> int | None:
    """On CPU, evaluations run EPISODE_CHUNK_CPU episodes at a time (``ejax.evaluate.in_chunks``): a step
    vmapped over 750 or more Lift episodes, jitted with ``compiler_options``, never finishes there (XLA's
    CPU runtime waits with every thread idle; 500 finish, Can and Square too). Elsewhere None: one vmap."""
    return EPISODE_CHUNK_CPU if jax.default_backend() == "cpu" else None

  def load_mj_model(self, solver_iterations: int = 6, ls_iterations: int = 6) -> mujoco.MjModel:
    xml = panda.scene_xml(self.NAME, self.objects_xml(), self.pairs_xml(), CONTROL_DT / self.n_substeps,
                          solver_iterations, ls_iterations, self.BASE_POS_3, self.FINGER_TIPS)
    return mujoco.MjModel.from_xml_string(xml)

  # -- reset ---------------------------------------------------------------------------------------
  def sample_initial_state(self, key) -> jax.Array:
    key_arm, key_obj = jax.random.split(key)
    noise_7 = panda.INIT_NOISE * jax.random.normal(key_arm, (7,))
    return jnp.concatenate([noise_7, self.sample_object_init(key_obj)]).astype(jnp.float32)

  def initial_states(self, num: int, seed_start: int = 100000) -> np.ndarray:
    """Evaluation episodes: episode i draws from jax.random.key(seed_start + i) (the same on any
    batch size or device count)."""
    keys = jax.vmap(jax.random.key)(jnp.arange(seed_start, seed_start + num))
    return np.asarray(jax.jit(jax.vmap(self.sample_initial_state))(keys))

  def reset(self, key) -> base.State:
    return self.reset_to(self.sample_initial_state(key))

  def initial_qpos(self, init):
    qpos = self._qpos0.at[panda.ARM].set(jnp.asarray(panda.HOME_QPOS_7, jnp.float32) + init[:7])
    qpos = qpos.at[panda.FINGERS].set(jnp.array([0.5, -0.5]) * panda.FINGER_RANGE)
    return self.place_objects(qpos, init[7:])

  def reset_to(self, init) -> base.State:
    init = jnp.asarray(init, jnp.float32)
    qpos = self.initial_qpos(init)
    ctrl = self._data0.ctrl.at[panda.FINGERS].set(jnp.array([0.5, -0.5]) * panda.FINGER_RANGE)
    data = self._data0.replace(qpos=qpos, ctrl=ctrl)
    data = mjx.forward(self.mjx_model, data)
    zero = jnp.zeros((), jnp.float32)
    metrics = {"reward": zero, "success": zero, "max_reward": zero, "nonfinite": zero}
    info = {"steps": jnp.zeros((), jnp.int32), "truncated": jnp.zeros((), bool),
            "null_qpos": qpos[panda.ARM]}
    return base.State(data=data, obs=self._observe(data), reward=zero, done=jnp.zeros((), bool),
                      metrics=metrics, info=info)

  # -- recordings ----------------------------------------------------------------------------------
  control_hz = 1.0 / CONTROL_DT

  def record_state(self, state: base.State) -> jax.Array:
    """What an evaluation trace keeps per step (MCAP ``state``, what ``render_state`` draws): qpos."""
    return state.data.qpos

  @property
  def renders(self) -> bool:
    """Whether ``render_state`` can draw here (an offscreen EGL context; ``envs.mjrender``)."""
    return mjrender.available()

  def render_state(self, qpos, size: int = 256) -> np.ndarray:
    """A video frame (size, size, 3) uint8 of the scene at a recorded ``qpos`` (host side, EGL)."""
    renderers = self.__dict__.setdefault("_renderers", {})
    if size not in renderers:
      renderers[size] = mjrender.Renderer(self.mj_model, size, self.CAMERA)
    return renderers[size](qpos)

  # -- diagnosis (ejax.diagnose's episodes.csv) -------------------------------------------------------
  OBJECT_QPOS = slice(panda.NQ_ROBOT, panda.NQ_ROBOT + 7)  # every task's one free object: pos 3, quat 4
  STILL_STEPS = 20  # the episode's last 1 s, over which ``arm_travel_end_rad`` is summed

  @property
  def initial_state_names(self) -> tuple[str, ...]:
    return tuple(f"arm_noise_{i}" for i in range(7)) + ("object_x", "object_y", "object_yaw")

  map_units = "m"

  def start_positions(self, init_NxS) -> np.ndarray:
    """Where the object starts on the table, (N, 2) world x, y in m (``initial_qpos``'s placement: Can's
    initial state is an offset within its bin). For ``ejax.diagnose``'s map."""
    qpos_NxQ = jax.vmap(self.initial_qpos)(jnp.asarray(init_NxS, jnp.float32))
    return np.asarray(qpos_NxQ[:, self.OBJECT_QPOS][:, :2], np.float64)

  @staticmethod
  def start_angles(init_NxS) -> np.ndarray:
    """The object's start yaw, (N,) rad (about the world z axis)."""
    return np.asarray(init_NxS)[:, 9]

  @classmethod
  def trace_features(cls, initial_NxS, qpos_TxNxQ, length_N) -> dict[str, np.ndarray]:
    """What each recorded episode did (host side, over its steps until done), measured from where things
    were after its first step: the object's highest rise, its rise at the end and its farthest slide (m; a
    highest rise of ~0: never lifted; an end rise of ~0 after a lift: dropped to the table), the arm's
    joint travel over its last STILL_STEPS steps (rad; ~0 with no success: the arm came to rest, the policy
    at a fixed point of its own chunks), and the finger gap at the end (m; 0.08 open, ~0 closed on
    nothing)."""
    del initial_NxS  # the object parameters, not a pose: the first recorded qpos is the reference
    qpos = np.asarray(qpos_TxNxQ, np.float64)
    length_N = np.asarray(length_N)
    t_T = np.arange(qpos.shape[0])
    live_TxN = t_T[:, None] < length_N[None, :]
    obj_TxNx3 = qpos[:, :, cls.OBJECT_QPOS][..., :3]
    end_NxQ = at_end(qpos, length_N)
    rise = np.where(live_TxN, obj_TxNx3[..., 2] - obj_TxNx3[:1, :, 2], -np.inf).max(0)
    rise_end = end_NxQ[:, cls.OBJECT_QPOS][:, 2] - obj_TxNx3[0, :, 2]
    slide = np.where(live_TxN, np.linalg.norm(obj_TxNx3[..., :2] - obj_TxNx3[:1, :, :2], axis=-1), 0).max(0)
    step_TxN = np.abs(np.diff(qpos[:, :, panda.ARM], axis=0)).sum(-1)  # travel into step t + 1
    end_TxN = (t_T[1:, None] < length_N[None, :]) & (t_T[1:, None] >= length_N[None, :] - cls.STILL_STEPS)
    fingers_Nx2 = end_NxQ[:, panda.FINGERS]
    return {"object_rise_m": rise, "object_rise_end_m": rise_end, "object_slide_m": slide,
            "arm_travel_end_rad": np.where(end_TxN, step_TxN, 0).sum(0),
            "finger_gap_end_m": fingers_Nx2[:, 0] - fingers_Nx2[:, 1]}

  # -- physics -------------------------------------------------------------------------------------
  def eef_pose(self, data: mjx.Data):
    return data.site_xpos[self.eef_site], data.site_xmat[self.eef_site].reshape(3, 3)

  def arm_torques(self, data: mjx.Data, goal_pos_3, goal_mat_3x3, null_qpos_7):
    """OSC torques from `data`'s kinematics (fwd_position + fwd_velocity done)."""
    eef_pos_3, eef_mat_3x3 = self.eef_pose(data)
    jac_6x7 = osc.site_jacobian(data.xanchor[:7], data.xaxis[:7], eef_pos_3)
    mass_7x7 = mjx.full_m(self.mjx_model, data)[:7, :7]
    tau_7 = osc.torques(goal_pos_3, goal_mat_3x3, eef_pos_3, eef_mat_3x3, jac_6x7, data.qpos[panda.ARM],
                        data.qvel[panda.ARM], mass_7x7, data.qfrc_bias[panda.ARM], null_qpos_7)
    return jnp.clip(tau_7, -panda.TORQUE_LIMIT_7, panda.TORQUE_LIMIT_7)

  def gripper_ctrl(self, ctrl_2, grip):
    """robosuite's PandaGripper.format_action: the finger targets move toward closed (grip > 0) or open
    (grip < 0) by a fixed amount per substep."""
    rate = panda.FINGER_RANGE * CONTROL_DT / (self.n_substeps * GRIPPER_TRAVEL_S)
    sign = jnp.sign(grip)
    return jnp.clip(ctrl_2 + jnp.array([-1.0, 1.0]) * rate * sign, jnp.array([0.0, -panda.FINGER_RANGE]),
                    jnp.array([panda.FINGER_RANGE, 0.0]))

  def new_goal(self, eef_pos_3, eef_mat_3x3, action):
    """The OSC goal an action sets at the policy step (``action_mode``) -> (pos (3,), mat (3, 3))."""
    if self.action_mode == "abs":
      return osc.set_goal_abs(action[:9])
    return osc.set_goal(eef_pos_3, eef_mat_3x3, action[:6])

  def clip_action(self, action):
    """robosuite clips a delta action to its input range [-1, 1]; an absolute goal is taken as it is
    (only its gripper command is clipped)."""
    if self.action_mode == "abs":
      return action.at[-1].set(jnp.clip(action[-1], -1.0, 1.0))
    return jnp.clip(action, -1.0, 1.0)

  def substep(self, data: mjx.Data, action, goal, null_qpos_7, first):
    """One physics substep: fresh kinematics, then (at the policy step) the goal, torques, integration.
    Equals mj_forward; set ctrl; mj_step on CPU MuJoCo."""
    m = self.mjx_model
    data = mjx.fwd_position(m, data)
    data = mjx.fwd_velocity(m, data)
    eef_pos_3, eef_mat_3x3 = self.eef_pose(data)
    new_pos_3, new_mat_3x3 = self.new_goal(eef_pos_3, eef_mat_3x3, action)
    goal_pos_3 = jnp.where(first, new_pos_3, goal[0])
    goal_mat_3x3 = jnp.where(first, new_mat_3x3, goal[1])
    tau_7 = self.arm_torques(data, goal_pos_3, goal_mat_3x3, null_qpos_7)
    ctrl = jnp.concatenate([tau_7, self.gripper_ctrl(data.ctrl[panda.FINGERS], action[-1])])
    data = data.replace(ctrl=ctrl.astype(data.ctrl.dtype))
    data = mjx.fwd_actuation(m, data)
    data = mjx.fwd_acceleration(m, data)
    data = mjx.solve(m, data)
    data = mjx.implicit(m, data)
    return data, (goal_pos_3, goal_mat_3x3)

  def cpu_step(self, m: mujoco.MjModel, d: mujoco.MjData, action, null_qpos_7) -> None:
    """The same control step on CPU MuJoCo (the parity tests' reference; mutates `d`): per substep
    mj_forward, the same OSC (Jacobian from mj_jacSite, mass matrix from mj_fullM), then mj_step."""
    sid = self.eef_site
    action = np.asarray(action)
    for i in range(self.n_substeps):
      mujoco.mj_forward(m, d)
      pos_3, mat_3x3 = d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()
      if i == 0:
        goal = self.new_goal(pos_3, mat_3x3, action)
      jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
      mujoco.mj_jacSite(m, d, jacp, jacr, sid)
      mass = np.zeros((m.nv, m.nv))
      mujoco.mj_fullM(m, d, mass)
      tau_7 = osc.torques(*goal, pos_3, mat_3x3, np.vstack([jacp[:, :7], jacr[:, :7]]), d.qpos[:7],
                          d.qvel[:7], mass[:7, :7], d.qfrc_bias[:7], null_qpos_7)
      d.ctrl[:7] = np.clip(tau_7, -panda.TORQUE_LIMIT_7, panda.TORQUE_LIMIT_7)
      d.ctrl[panda.FINGERS] = self.gripper_ctrl(d.ctrl[panda.FINGERS], action[-1])
      mujoco.mj_step(m, d)

  def cpu_replay(self, start: base.State, act_Tx7) -> np.ndarray:
    """Actions replayed on CPU MuJoCo (float64, its C collision and solver) from an MJX state with the
    same controller (cpu_step). -> qpos after each action, (T, nq)."""
    m = self.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(start.data.qpos)
    d.ctrl[:] = np.asarray(start.data.ctrl)
    null_qpos_7 = np.asarray(start.info["null_qpos"])
    qpos_TxQ = []
    for a_7 in np.asarray(act_Tx7):
      self.cpu_step(m, d, a_7, null_qpos_7)
      qpos_TxQ.append(d.qpos.copy())
    return np.stack(qpos_TxQ)

  def eef_positions(self, qpos_NxQ) -> np.ndarray:
    """(N, 3) end-effector site positions of N recorded qpos: CPU MuJoCo's kinematics, on the host."""
    m = self.mj_model
    d = mujoco.MjData(m)
    eef_Nx3 = np.zeros((len(qpos_NxQ), 3))
    for n, qpos_Q in enumerate(np.asarray(qpos_NxQ)):  # one kinematics call per recorded qpos
      d.qpos[:] = qpos_Q
      mujoco.mj_kinematics(m, d)
      eef_Nx3[n] = d.site_xpos[self.eef_site]
    return eef_Nx3

  def physics_step(self, data: mjx.Data, action, null_qpos_7) -> mjx.Data:
    goal = (jnp.zeros(3), jnp.eye(3))

    def body(carry, i):
      data, goal = carry
      data, goal = self.substep(data, action, goal, null_qpos_7, i == 0)
      return (data, goal), None

    (data, _), _ = jax.lax.scan(body, (data, goal), jnp.arange(self.n_substeps))
    return mjx.kinematics(self.mjx_model, data)  # fresh poses for the observation

  # -- step ----------------------------------------------------------------------------------------
  def step(self, state: base.State, action) -> base.State:
    action = self.clip_action(jnp.asarray(action, jnp.float32))
    data = self.physics_step(state.data, action, state.info["null_qpos"])
    finite = jnp.isfinite(data.qpos).all() & jnp.isfinite(data.qvel).all()
    data = jax.tree_util.tree_map(lambda new, old: jnp.where(finite, new, old), data, state.data)
    success = finite & self.success(data)
    reward = success.astype(jnp.float32)
    steps = state.info["steps"] + 1
    truncated = steps >= self.max_steps
    metrics = {
      "reward": reward,
      "success": success.astype(jnp.float32),
      "max_reward": jnp.maximum(state.metrics["max_reward"], reward),
      "nonfinite": jnp.maximum(state.metrics["nonfinite"], (~finite).astype(jnp.float32)),
    }
    info = {"steps": steps, "truncated": truncated & ~success & finite, "null_qpos": state.info["null_qpos"]}
    new = base.State(data=data, obs=self._observe(data), reward=reward, done=success | truncated | ~finite,
                     metrics=metrics, info=info)
    return base.freeze_where(state.done, state, new)

  def episode_results(self, state: base.State) -> dict[str, jax.Array]:
    """Per-episode evaluation outputs of a final (batched) state."""
    return {"max_reward": state.metrics["max_reward"], "success": state.metrics["max_reward"],
            "length": state.info["steps"], "nonfinite": state.metrics["nonfinite"]}

  # -- observations --------------------------------------------------------------------------------
  def _observe(self, data: mjx.Data) -> dict[str, jax.Array]:
    eef_pos_3, eef_mat_3x3 = self.eef_pose(data)
    quat_wxyz = osc.mat_to_quat_wxyz(eef_mat_3x3)
    q_7, v_7 = data.qpos[panda.ARM], data.qvel[panda.ARM]
    return {
      "robot0_eef_pos": eef_pos_3,
      "robot0_eef_quat": jnp.concatenate([quat_wxyz[1:], quat_wxyz[:1]]),  # robosuite's xyzw
      "robot0_gripper_qpos": data.qpos[panda.FINGERS],
      "robot0_gripper_qvel": data.qvel[panda.FINGERS],
      "robot0_joint_pos": q_7, "robot0_joint_pos_cos": jnp.cos(q_7), "robot0_joint_pos_sin": jnp.sin(q_7),
      "robot0_joint_vel": v_7,
      "object": self.object_obs(data, eef_pos_3, eef_mat_3x3),
    }

  # -- task hooks ----------------------------------------------------------------------------------
  def objects_xml(self) -> str:
    raise NotImplementedError

  def pairs_xml(self) -> str:
    raise NotImplementedError

  def sample_object_init(self, key) -> jax.Array:
    raise NotImplementedError

  def place_objects(self, qpos, obj_init):
    raise NotImplementedError

  def success(self, data: mjx.Data) -> jax.Array:
    raise NotImplementedError

  def object_obs(self, data: mjx.Data, eef_pos_3, eef_mat_3x3) -> jax.Array:
    raise NotImplementedError


def at_end(x_TxNx___: np.ndarray, length_N) -> np.ndarray:
  """Each episode's row at its last live step (t = length - 1) of a recorded (T, N, ...) trace."""
  x = np.asarray(x_TxNx___)
  return x[np.clip(np.asarray(length_N) - 1, 0, x.shape[0] - 1), np.arange(x.shape[1])]


def tilt_deg(quat_wxyz___x4) -> np.ndarray:
  """Angle between a body's z axis and the world's, in degrees, from its (..., 4) wxyz quaternions (host)."""
  q = np.asarray(quat_wxyz___x4, np.float64)
  return np.degrees(np.arccos(np.clip(1 - 2 * (q[..., 1] ** 2 + q[..., 2] ** 2), -1, 1)))


def relative_pose(eef_pos_3, eef_mat_3x3, obj_pos_3, obj_mat_3x3):
  """The object's pose in the end-effector frame (robosuite's obj_to_eef pos / quat xyzw)."""
  rel_pos_3 = eef_mat_3x3.T @ (obj_pos_3 - eef_pos_3)
  return rel_pos_3, quat_wxyz_to_xyzw(osc.mat_to_quat_wxyz(eef_mat_3x3.T @ obj_mat_3x3))


def quat_wxyz_to_xyzw(q_4):
  return jnp.concatenate([q_4[1:], q_4[:1]])


def yaw_quat_wxyz(yaw):
  return jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
