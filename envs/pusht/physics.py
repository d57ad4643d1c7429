"""PushT physics on MuJoCo MJX: the reference's substep order, written as pure functions of (model, data).

The reference (pymunk, damping 0) does per substep: agent velocity += PD acceleration * dt; then
`space.step`: integrate positions with the current velocities, detect contacts, zero the block's velocity,
solve contact impulses. So the block's velocity from one solve moves it at the *next* step. MuJoCo's Euler
step (solve at qpos, then qpos += dt * qvel) is therefore one position update ahead: we carry MuJoCo's qpos
and report the block at qpos - dt * qvel, which is where pymunk's body sits (pusht_mjx_notes.md).

qpos layout: [agent_x, agent_y, block_cog_x, block_cog_y, block_angle]; the agent's qpos/qvel always hold the
reference's exact kinematic state (position after integration, velocity after the PD update).
"""

from __future__ import annotations

import importlib.resources

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs.pusht import geometry

K_P, K_V = 100.0, 20.0
DT = 0.01
N_SUBSTEPS = 10
AGENT, BLOCK = slice(0, 2), slice(2, 5)
# Wall inner faces (segments at 5 / 506, radius 2), moved out by the hull points' radius (0.001 in the xml).
WALL_LO, WALL_HI, HULL_RADIUS = 7.0, 504.0, 0.001
_S = float(np.sqrt(0.5))
# mocap quaternions (w, x, y, z) turning a plane's +z normal to +x, -x, +y, -y.
_QUAT_PX, _QUAT_NX = (_S, 0.0, _S, 0.0), (_S, 0.0, -_S, 0.0)
_QUAT_PY, _QUAT_NY = (_S, -_S, 0.0, 0.0), (_S, _S, 0.0, 0.0)


def load_mj_model(iterations: int = 100, ls_iterations: int = 50, tolerance: float = 1e-10) -> mujoco.MjModel:
  """The scene (package data) with the given constraint-solver budget."""
  xml = importlib.resources.files("envs.pusht").joinpath("pusht.xml").read_text()
  mj_model = mujoco.MjModel.from_xml_string(xml)
  mj_model.opt.iterations = iterations
  mj_model.opt.ls_iterations = ls_iterations
  mj_model.opt.tolerance = tolerance
  assert abs(mj_model.opt.timestep - DT) < 1e-12
  return mj_model


def pd_update(pos_2, vel_2, target_2):
  """One reference substep of the kinematic agent: semi-implicit PD (velocity first, then position)."""
  vel_2 = vel_2 + DT * (K_P * (target_2 - pos_2) - K_V * vel_2)
  return pos_2 + DT * vel_2, vel_2


def wall_mocap(block_cog_2, xp=jnp):
  """Mocap pose of the two wall planes: the left or right wall, the top or bottom one, whichever is nearer
  the block (it spans at most 153 px, so it can never touch two opposite walls). (2, 3) pos, (2, 4) quat."""
  lo_x, lo_y = block_cog_2[0] < 256.0, block_cog_2[1] < 256.0
  lo, hi = WALL_LO - HULL_RADIUS, WALL_HI + HULL_RADIUS
  pos_2x3 = xp.stack([
    xp.stack([xp.where(lo_x, lo, hi), 0.0 * lo_x, 0.0 * lo_x]),
    xp.stack([0.0 * lo_y, xp.where(lo_y, lo, hi), 0.0 * lo_y]),
  ])
  quat_2x4 = xp.stack([
    xp.where(lo_x, xp.asarray(_QUAT_PX), xp.asarray(_QUAT_NX)),
    xp.where(lo_y, xp.asarray(_QUAT_PY), xp.asarray(_QUAT_NY)),
  ])
  return pos_2x3, quat_2x4


def _mj_substep(model: mjx.Model, data: mjx.Data, agent_pos_2, agent_vel_2) -> mjx.Data:
  """One physics substep with the agent at its (already integrated) kinematic state, block at rest."""
  qpos = data.qpos.at[AGENT].set(agent_pos_2)
  qvel = data.qvel.at[AGENT].set(agent_vel_2).at[BLOCK].set(0.0)  # damping 0: no carried block momentum
  mocap_pos, mocap_quat = wall_mocap(qpos[2:4])
  data = data.replace(
    qpos=qpos, qvel=qvel, mocap_pos=mocap_pos.astype(qpos.dtype), mocap_quat=mocap_quat.astype(qpos.dtype)
  )
  data = mjx.step(model, data)
  # Contacts never move the kinematic agent: restore its exact state.
  return data.replace(qpos=data.qpos.at[AGENT].set(agent_pos_2), qvel=data.qvel.at[AGENT].set(agent_vel_2))


def step(model: mjx.Model, data: mjx.Data, target_2, n_substeps: int = N_SUBSTEPS) -> mjx.Data:
  """One env step: `n_substeps` PD + physics substeps toward the absolute target (px), in lax.scan."""
  target_2 = jnp.asarray(target_2, data.qpos.dtype)

  def body(data, _):
    pos_2, vel_2 = pd_update(data.qpos[AGENT], data.qvel[AGENT], target_2)
    return _mj_substep(model, data, pos_2, vel_2), None

  data, _ = jax.lax.scan(body, data, None, length=n_substeps)
  return data


def write_state(model: mjx.Model, data: mjx.Data, state_5, legacy: bool = True, settle: bool = True):
  """Write (agent_x, agent_y, block_x, block_y, block_angle) as the reference's `_set_state` does.

  legacy=True (gym-pusht, DP's test envs): position is written before the angle, and pymunk rotates about
  the centre of gravity, so the block's origin lands at (x + 45 sin a, y + 45 (1 - cos a)),
  its cog at (x, y + 45).
  legacy=False (DP's replay order): angle first, the origin lands exactly at (x, y).
  settle=True ends with the reference's one physics substep (agent at rest), which can push overlapping
  bodies apart; settle=False places the bodies only (teacher forcing from recorded states).
  """
  state_5 = jnp.asarray(state_5, data.qpos.dtype)
  agent_2, xy_2, angle = state_5[:2], state_5[2:4], state_5[4]
  if legacy:
    cog_2 = xy_2 + jnp.asarray(geometry.COG_LOCAL, state_5.dtype)
  else:
    cog_2 = geometry.origin_to_cog(state_5[2:5])[:2]
  qpos = jnp.concatenate([agent_2, cog_2, angle[None]])
  data = data.replace(qpos=qpos, qvel=jnp.zeros_like(data.qvel))
  if settle:
    data = _mj_substep(model, data, agent_2, jnp.zeros_like(agent_2))
  return data


def set_physics_state(data: mjx.Data, agent_pos_2, agent_vel_2, block_pose_3) -> mjx.Data:
  """Place the agent (with velocity) and the block (reference pose = origin, at rest), no substep."""
  dtype = data.qpos.dtype
  cog_3 = geometry.origin_to_cog(jnp.asarray(block_pose_3, dtype))
  qpos = jnp.concatenate([jnp.asarray(agent_pos_2, dtype), cog_3])
  qvel = jnp.zeros_like(data.qvel).at[AGENT].set(jnp.asarray(agent_vel_2, dtype))
  return data.replace(qpos=qpos, qvel=qvel)


def block_pose(data: mjx.Data):
  """The block where the reference has it: (origin x, origin y, angle), angle not wrapped."""
  cog_3 = data.qpos[BLOCK] - DT * data.qvel[BLOCK]
  return geometry.cog_to_origin(cog_3)


def agent_pos(data: mjx.Data):
  return data.qpos[AGENT]


def is_finite(data: mjx.Data):
  return jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))


# CPU MuJoCo twin of `step` (for parity tests and fidelity), same substep order.
def cpu_step(mj_model: mujoco.MjModel, mj_data: mujoco.MjData, target_2, n_substeps: int = N_SUBSTEPS):
  target_2 = np.asarray(target_2, np.float64)
  for _ in range(n_substeps):
    pos_2, vel_2 = pd_update(mj_data.qpos[AGENT].copy(), mj_data.qvel[AGENT].copy(), target_2)
    mj_data.qpos[AGENT], mj_data.qvel[AGENT], mj_data.qvel[BLOCK] = pos_2, vel_2, 0.0
    mj_data.mocap_pos[:], mj_data.mocap_quat[:] = wall_mocap(mj_data.qpos[2:4], xp=np)
    mujoco.mj_step(mj_model, mj_data)
    mj_data.qpos[AGENT], mj_data.qvel[AGENT] = pos_2, vel_2
  return mj_data


def cpu_set_physics_state(mj_data: mujoco.MjData, agent_pos_2, agent_vel_2, block_pose_3) -> None:
  """CPU twin of ``set_physics_state``: agent (with velocity), block at rest at reference pose (origin)."""
  b = np.asarray(block_pose_3, np.float64)
  cog_2 = b[:2] + np.array([-np.sin(b[2]), np.cos(b[2])]) * geometry.COG_LOCAL[1]
  mj_data.qpos[:] = [*agent_pos_2, *cog_2, b[2]]
  mj_data.qvel[:] = [*agent_vel_2, 0.0, 0.0, 0.0]


def cpu_block_pose(mj_data: mujoco.MjData) -> np.ndarray:
  cog_3 = mj_data.qpos[BLOCK] - DT * mj_data.qvel[BLOCK]
  c, s = np.cos(cog_3[2]), np.sin(cog_3[2])
  return np.array([cog_3[0] + s * geometry.COG_LOCAL[1], cog_3[1] - c * geometry.COG_LOCAL[1], cog_3[2]])
