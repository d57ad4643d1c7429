"""robosuite's PickPlaceCan: take the can from the left bin and put it in its quadrant of the right bin.

Bins as robosuite's BinsArena: bin1 centred at (0.1, -0.25), bin2 at (0.1, 0.28), each 0.39 x 0.49 m,
floor at z = 0.8; the Panda at (-0.5, -0.1, 0.912). Can placement as robosuite's single-object sampler:
x ~ U(-0.145, 0.145), y ~ U(-0.195, 0.195) about bin1's centre, yaw ~ U(0, 2 pi), on the floor.
Success (robosuite's `not_in_bin` for the can's bin, quadrant 3): can centre with
0.1 < x < 0.295, 0.28 < y < 0.525 and 0.8 < z < 0.9.
object obs (14): Can_pos (3), Can_quat (4, xyzw), Can_to_robot0_eef_pos (3), Can_to_robot0_eef_quat (4)
(the can's pose in the end-effector frame).

Collision: the can is a vertical capsule (radius 0.033, 0.12 tall overall) for the gripper plus a thin
box base that stands on the floor plane (MJX has no box-cylinder test); bin walls are visual only
(nothing in the task pushes the can into one: the expert lifts it over them), so MJX checks 7 pairs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs.robomimic import osc, panda, task

FLOOR = 0.8
BIN1_2 = (0.1, -0.25)
BIN2_2 = (0.1, 0.28)
BIN_SIZE_2 = (0.39, 0.49)
CAN_RADIUS, CAN_HALF_HEIGHT = 0.033, 0.06
RANGE_X, RANGE_Y = BIN_SIZE_2[0] / 2 - 0.05, BIN_SIZE_2[1] / 2 - 0.05
TARGET_LO_3 = (BIN2_2[0], BIN2_2[1], FLOOR)
TARGET_HI_3 = (BIN2_2[0] + BIN_SIZE_2[0] / 2, BIN2_2[1] + BIN_SIZE_2[1] / 2, FLOOR + 0.1)
TARGET_CENTRE_2 = (BIN2_2[0] + BIN_SIZE_2[0] / 4, BIN2_2[1] + BIN_SIZE_2[1] / 4)
CAN_QPOS = slice(panda.NQ_ROBOT, panda.NQ_ROBOT + 7)


def _bin_walls(name, cx, cy):
  hx, hy, h, t = BIN_SIZE_2[0] / 2, BIN_SIZE_2[1] / 2, 0.05, 0.01
  walls = [(cx - hx, cy, t, hy), (cx + hx, cy, t, hy), (cx, cy - hy, hx, t), (cx, cy + hy, hx, t)]
  return "\n".join(f'<geom name="{name}_wall{i}" type="box" size="{sx} {sy} {h}" pos="{x} {y} {FLOOR + h}" '
                   f'rgba="0.5 0.4 0.3 1"/>' for i, (x, y, sx, sy) in enumerate(walls))


class Can(task.ArmTask):
  NAME = "can"
  BASE_POS_3 = panda.BINS_BASE_POS_3
  OBJECT_DIM = 14
  INIT_DIM = 3  # can x, y, yaw
  # gripper-can contact time constant 0.01 s (MuJoCo's default 0.02; robosuite's can has 0.001, which MuJoCo
  # clamps to two substeps, 0.01 here): the stiffer pinch penetrates less, and fewer cans slip out of it
  # while carried (118 -> 123 of the same 128 expert episodes).
  PAD_FRICTION = "1 1 0.005 0.0001 0.0001"
  SOLREF = "0.01 1"
  SOLIMP = None
  WALL_GRIPPER_GEOMS = ("left_finger", "right_finger", "left_pad", "right_pad")

  def objects_xml(self) -> str:
    cyl = CAN_HALF_HEIGHT - CAN_RADIUS
    return f"""
    <geom name="floor" type="plane" size="1 1 0.01" pos="0 0 {FLOOR}" rgba="0.8 0.7 0.6 1"/>
    {_bin_walls("bin1", *BIN1_2)}
    {_bin_walls("bin2", *BIN2_2)}
    <body name="can" pos="{BIN1_2[0]} {BIN1_2[1]} {FLOOR + CAN_HALF_HEIGHT}">
      <freejoint name="can"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1.2e-4 1.2e-4 5.4e-5"/>
      <geom name="can" type="capsule" size="{CAN_RADIUS} {cyl}" rgba="0.8 0.1 0.1 1"/>
      <geom name="can_floor" type="cylinder" size="{CAN_RADIUS} {CAN_HALF_HEIGHT}" rgba="0.8 0.1 0.1 0.3"/>
    </body>"""

  def pairs_xml(self) -> str:
    walls = [f"{b}_wall{i}" for b in ("bin1", "bin2") for i in range(4)]
    return "\n".join([panda.pair("can_floor", "floor")]
                     + [panda.pair("can", w) for w in walls]
                     + [panda.pair(g, w) for g in self.WALL_GRIPPER_GEOMS for w in walls]
                     + [panda.gripper_pairs("can", pad_friction=self.PAD_FRICTION, solref=self.SOLREF,
                                            solimp=self.SOLIMP)])

  def sample_object_init(self, key) -> jax.Array:
    key_x, key_y, key_yaw = jax.random.split(key, 3)
    return jnp.stack([jax.random.uniform(key_x, (), minval=-RANGE_X, maxval=RANGE_X),
                      jax.random.uniform(key_y, (), minval=-RANGE_Y, maxval=RANGE_Y),
                      jax.random.uniform(key_yaw, (), maxval=2 * jnp.pi)])

  def place_objects(self, qpos, obj_init):
    pos_3 = jnp.array([BIN1_2[0] + obj_init[0], BIN1_2[1] + obj_init[1], FLOOR + CAN_HALF_HEIGHT])
    return qpos.at[CAN_QPOS].set(jnp.concatenate([pos_3, task.yaw_quat_wxyz(obj_init[2])]))

  def can_pose(self, data: mjx.Data):
    return data.qpos[CAN_QPOS][:3], data.qpos[CAN_QPOS][3:]

  def success(self, data: mjx.Data) -> jax.Array:
    pos_3 = self.can_pose(data)[0]
    return jnp.all(pos_3 > jnp.array(TARGET_LO_3)) & jnp.all(pos_3 < jnp.array(TARGET_HI_3))

  def object_obs(self, data: mjx.Data, eef_pos_3, eef_mat_3x3) -> jax.Array:
    pos_3, quat_wxyz = self.can_pose(data)
    rel_pos_3, rel_quat = task.relative_pose(eef_pos_3, eef_mat_3x3, pos_3, osc.quat_wxyz_to_mat(quat_wxyz))
    return jnp.concatenate([pos_3, task.quat_wxyz_to_xyzw(quat_wxyz), rel_pos_3, rel_quat])
