"""robosuite's OSC_POSE operational-space controller as pure JAX functions (one arm, 7 joints).

Defaults are robosuite's: kp 150 for position and orientation, damping ratio 1 (kd = 2 sqrt(kp)),
input range [-1, 1] scaled to 0.05 m / 0.5 rad, uncoupled position/orientation (separate task-space
inertias), null-space posture torques toward the initial joints (kp 10, kd 2 sqrt(10)) and gravity /
Coriolis compensation with qfrc_bias.

A 7-D robomimic action [dpos 3, drot axis-angle 3, gripper 1] sets, at the policy step, the goal
pos = eef_pos + 0.05 * a[:3] and orientation R(0.5 * a[3:6]) @ eef_mat; every physics substep then
recomputes the torques toward that fixed goal from fresh kinematics (robosuite's sim.forward() before
each substep's controller call).

Absolute actions (robosuite's ``control_delta=False``, as Diffusion Policy trains its robomimic policies): a
10-D action [goal pos 3 (world frame), goal rotation 6 (the 6-D form below), gripper 1] is the goal itself,
unscaled (``set_goal_abs``). The 6-D form is the rotation matrix's first two rows (pytorch3d's
``matrix_to_rotation_6d``, which Diffusion Policy uses); it has no wrap-around, unlike an axis-angle near pi,
and any 6 numbers map back to a rotation (Gram-Schmidt).
"""

from __future__ import annotations

import jax.numpy as jnp

KP = 150.0
DAMPING_RATIO = 1.0
POS_SCALE, ROT_SCALE = 0.05, 0.5  # output_max (input_max = 1)
NULL_KP = 10.0


def scale_action(action_6):
  """[-1, 1]^6 -> (dpos metres (3,), drot axis-angle radians (3,)), clipped as robosuite does."""
  a_6 = jnp.clip(action_6, -1.0, 1.0)
  return a_6[:3] * POS_SCALE, a_6[3:6] * ROT_SCALE


def _safe_norm(x, eps=1e-12):
  sq = jnp.sum(x * x, axis=-1)
  safe = jnp.where(sq > eps, sq, 1.0)
  return jnp.where(sq > eps, jnp.sqrt(safe), 0.0)


def axisangle_to_mat(aa_3):
  """Rodrigues' formula, exact identity (and finite gradients) at zero rotation."""
  angle = _safe_norm(aa_3)
  small = angle < 1e-9
  axis_3 = aa_3 / jnp.where(small, 1.0, angle)
  k = jnp.array([[0.0, -axis_3[2], axis_3[1]], [axis_3[2], 0.0, -axis_3[0]], [-axis_3[1], axis_3[0], 0.0]])
  r = jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)
  return jnp.where(small, jnp.eye(3), r)


def mat_to_axisangle(r_3x3):
  """Inverse of axisangle_to_mat for angles in [0, pi) (via the quaternion, stable near 0)."""
  quat_4 = mat_to_quat_wxyz(r_3x3)
  quat_4 = quat_4 * jnp.where(quat_4[0] < 0, -1.0, 1.0)
  sin_half = _safe_norm(quat_4[1:])
  angle = 2.0 * jnp.arctan2(sin_half, quat_4[0])
  return quat_4[1:] * jnp.where(sin_half > 1e-9, angle / jnp.where(sin_half > 1e-9, sin_half, 1.0), 2.0)


def quat_wxyz_to_mat(q_4):
  w, x, y, z = q_4 / _safe_norm(q_4)
  return jnp.array([
    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
  ])


def mat_to_quat_wxyz(r_3x3):
  """Rotation matrix -> unit quaternion (w, x, y, z), Shepperd's branch-free form via the largest pivot."""
  m = r_3x3
  t = jnp.array([1.0 + m[0, 0] + m[1, 1] + m[2, 2], 1.0 + m[0, 0] - m[1, 1] - m[2, 2],
                 1.0 - m[0, 0] + m[1, 1] - m[2, 2], 1.0 - m[0, 0] - m[1, 1] + m[2, 2]])
  cands = jnp.array([
    [t[0], m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]],
    [m[2, 1] - m[1, 2], t[1], m[1, 0] + m[0, 1], m[0, 2] + m[2, 0]],
    [m[0, 2] - m[2, 0], m[1, 0] + m[0, 1], t[2], m[2, 1] + m[1, 2]],
    [m[1, 0] - m[0, 1], m[0, 2] + m[2, 0], m[2, 1] + m[1, 2], t[3]],
  ])
  i = jnp.argmax(t)
  q = cands[i] / (2.0 * jnp.sqrt(jnp.maximum(t[i], 1e-12)))
  return q * jnp.where(q[0] < 0, -1.0, 1.0)


def set_goal(eef_pos_3, eef_mat_3x3, action_6):
  """robosuite's set_goal (no interpolator, no limits): a delta from the current end-effector pose."""
  dpos_3, drot_3 = scale_action(action_6)
  return eef_pos_3 + dpos_3, axisangle_to_mat(drot_3) @ eef_mat_3x3


def mat_to_rot6d(r_3x3):
  """Rotation matrix -> its first two rows, flattened (6,) (pytorch3d's matrix_to_rotation_6d)."""
  return r_3x3[:2].reshape(6)


def rot6d_to_mat(r_6):
  """(6,) -> rotation matrix by Gram-Schmidt on the two rows (pytorch3d's rotation_6d_to_matrix): exact
  inverse of mat_to_rot6d on a rotation, a nearby rotation for any other 6 numbers (not parallel)."""
  a1, a2 = r_6[:3], r_6[3:6]
  b1 = a1 / jnp.maximum(_safe_norm(a1), 1e-9)
  a2 = a2 - jnp.sum(b1 * a2) * b1
  b2 = a2 / jnp.maximum(_safe_norm(a2), 1e-9)
  return jnp.stack([b1, b2, jnp.cross(b1, b2)])


def set_goal_abs(action_9):
  """robosuite's set_goal with control_delta=False: the goal pose is the action, [pos 3, rot6d 6]."""
  return action_9[:3], rot6d_to_mat(action_9[3:9])


def delta_to_abs(eef_pos_3, eef_mat_3x3, action_7):
  """The absolute action [goal pos 3, goal rot6d 6, gripper 1] that sets the goal a delta action sets from
  this end-effector pose (``set_goal``): how a delta dataset becomes an absolute one without a replay."""
  pos_3, mat_3x3 = set_goal(eef_pos_3, eef_mat_3x3, action_7[:6])
  return jnp.concatenate([pos_3, mat_to_rot6d(mat_3x3), action_7[6:7]])


def orientation_error(desired_3x3, current_3x3):
  """robosuite's orientation_error: 0.5 * sum_i current[:, i] x desired[:, i] (world frame, radians)."""
  return 0.5 * jnp.sum(jnp.cross(current_3x3.T, desired_3x3.T), axis=0)


def task_inertia(lambda_inv_NxN):
  """The task-space inertia from its inverse J M^-1 J^T, by pseudo-inverse as robosuite's
  opspace_matrices (np.linalg.pinv): eigenvalues below 10 n eps of the largest are dropped.

  Not a plain inverse: a learned policy can drive the arm into a singular pose (stretched forward, the
  6x7 Jacobian's smallest singular value 3e-6 to 5e-4 against >= 0.034 in every state of the experts'
  demonstrations), where float32's inv of the 6x6 matrix (condition number 1e7 to 1e11) is garbage or
  inf, the torques NaN and the episode lost as non-finite physics. In the demonstrations the condition
  number stays below 2.6e3, far from the cut (1.4e5 for 6x6), so there this is the inverse."""
  return jnp.linalg.pinv(lambda_inv_NxN, hermitian=True)


def torques(goal_pos_3, goal_mat_3x3, eef_pos_3, eef_mat_3x3, jac_6x7, qpos_7, qvel_7, mass_7x7, bias_7,
            null_qpos_7, kp: float = KP, damping_ratio: float = DAMPING_RATIO):
  """Joint torques of robosuite's OSC.run_controller (uncoupled position / orientation)."""
  kd = 2.0 * jnp.sqrt(kp) * damping_ratio
  vel_6 = jac_6x7 @ qvel_7
  force_3 = kp * (goal_pos_3 - eef_pos_3) - kd * vel_6[:3]
  torque_3 = kp * orientation_error(goal_mat_3x3, eef_mat_3x3) - kd * vel_6[3:]
  mass_inv = jnp.linalg.inv(mass_7x7)
  jp, jr = jac_6x7[:3], jac_6x7[3:]
  lambda_pos = task_inertia(jp @ mass_inv @ jp.T)
  lambda_ori = task_inertia(jr @ mass_inv @ jr.T)
  lambda_full = task_inertia(jac_6x7 @ mass_inv @ jac_6x7.T)
  wrench_6 = jnp.concatenate([lambda_pos @ force_3, lambda_ori @ torque_3])
  tau_7 = jac_6x7.T @ wrench_6 + bias_7
  # Null space: posture torques that do not disturb the end effector (robosuite's nullspace_torques).
  jbar_7x6 = mass_inv @ jac_6x7.T @ lambda_full
  null_7x7 = jnp.eye(7) - jbar_7x6 @ jac_6x7
  null_kv = 2.0 * jnp.sqrt(NULL_KP)
  posture_7 = mass_7x7 @ (NULL_KP * (null_qpos_7 - qpos_7) - null_kv * qvel_7)
  return tau_7 + null_7x7.T @ posture_7


def site_jacobian(xanchor_Jx3, xaxis_Jx3, site_pos_3):
  """(6, J) [linear; angular] Jacobian of a point on the last link of a chain of J hinges (all of which
  move it): column j is (axis_j x (p - anchor_j); axis_j)."""
  lin_Jx3 = jnp.cross(xaxis_Jx3, site_pos_3[None] - xanchor_Jx3)
  return jnp.concatenate([lin_Jx3.T, xaxis_Jx3.T], axis=0)

