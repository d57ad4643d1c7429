"""robosuite's Lift: pick the red cube up off the table.

Table top at z = 0.8 (robosuite's table_offset), cube of half-size 0.02 (robosuite draws it in
[0.020, 0.022] once per env; here fixed at the low end), density 1000. Placement as robosuite's
UniformRandomSampler: x, y ~ U(-0.03, 0.03), yaw ~ U(0, 2 pi), dropped from 0.01 above the table.
Success (robosuite `_check_success`): cube centre higher than table top + 0.04.
object obs (10): cube_pos (3), cube_quat (4, xyzw), gripper_to_cube_pos (3) = eef_pos - cube_pos.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs.robomimic import panda, task

TABLE_TOP = 0.8
CUBE_HALF = 0.02
PLACEMENT_RANGE = 0.03
Z_OFFSET = 0.01
LIFT_MARGIN = 0.04
CUBE_QPOS = slice(panda.NQ_ROBOT, panda.NQ_ROBOT + 7)


class Lift(task.ArmTask):
  NAME = "lift"
  OBJECT_DIM = 10
  INIT_DIM = 3  # cube x, y, yaw

  def objects_xml(self) -> str:
    return f"""
    <geom name="table" type="plane" size="0.4 0.4 0.01" pos="0 0 {TABLE_TOP}" rgba="0.8 0.7 0.6 1"/>
    <body name="cube" pos="0 0 {TABLE_TOP + CUBE_HALF}">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="{CUBE_HALF} {CUBE_HALF} {CUBE_HALF}" density="1000" rgba="1 0 0 1"/>
    </body>"""

  def pairs_xml(self) -> str:
    return "\n".join([panda.pair("cube", "table"), panda.gripper_pairs("cube"),
                      panda.pair("left_pad", "table"), panda.pair("right_pad", "table")])

  def sample_object_init(self, key) -> jax.Array:
    key_xy, key_yaw = jax.random.split(key)
    xy_2 = jax.random.uniform(key_xy, (2,), minval=-PLACEMENT_RANGE, maxval=PLACEMENT_RANGE)
    yaw_1 = jax.random.uniform(key_yaw, (1,), maxval=2 * jnp.pi)
    return jnp.concatenate([xy_2, yaw_1])

  def place_objects(self, qpos, obj_init):
    pos_3 = jnp.array([obj_init[0], obj_init[1], TABLE_TOP + CUBE_HALF + Z_OFFSET])
    return qpos.at[CUBE_QPOS].set(jnp.concatenate([pos_3, task.yaw_quat_wxyz(obj_init[2])]))

  def cube_pose(self, data: mjx.Data):
    return data.qpos[CUBE_QPOS][:3], data.qpos[CUBE_QPOS][3:]

  def success(self, data: mjx.Data) -> jax.Array:
    return self.cube_pose(data)[0][2] > TABLE_TOP + LIFT_MARGIN

  def object_obs(self, data: mjx.Data, eef_pos_3, eef_mat_3x3) -> jax.Array:
    del eef_mat_3x3
    pos_3, quat_wxyz = self.cube_pose(data)
    return jnp.concatenate([pos_3, task.quat_wxyz_to_xyzw(quat_wxyz), eef_pos_3 - pos_3])
