"""robosuite's NutAssemblySquare: put the square nut (a ring with a handle) onto the square peg.

Table top at z = 0.82 (robosuite's NutAssembly table_offset), the Panda at the Lift base pose. Nut:
robosuite's square-nut.xml, five boxes of density 100 (a 0.0875 m square ring of 0.021 m walls, 0.02 m
thick, inner half-width 0.02275, and a 0.0505 x 0.03175 handle along the nut's +x from x = 0.02875), the
body origin at the ring's centre. Peg: robosuite's pegs_arena.xml peg1, a box of half-size
(0.016, 0.016, 0.1) centred at (0.23, 0.1, 0.85) (its top 0.13 above the table); the round peg2 at
(0.23, -0.1) is drawn but takes no part (NutAssemblySquare uses the square nut only).
Placement as robosuite's SquareNutSampler: x ~ U(-0.115, -0.11), y ~ U(0.11, 0.225) about the table
centre, yaw ~ U(0, 2 pi); here dropped from 5 mm above the table (robosuite's z_offset puts it higher).
Success (robosuite's `on_peg` for peg1): |nut x - peg x| < 0.03, |nut y - peg y| < 0.03 and
nut z < table top + 0.05.
object obs (14): SquareNut_pos (3), SquareNut_quat (4, xyzw), SquareNut_to_robot0_eef_pos (3),
SquareNut_to_robot0_eef_quat (4) (the nut's pose in the end-effector frame), as robomimic's square data.

Collision (explicit pairs, MJX): the nut's five boxes on the table plane, its ring walls and handle
against the peg, the gripper against the handle (the only part the expert holds), the pads on the table.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs.robomimic import osc, panda, task

TABLE_TOP = 0.82
PEG_POS_3 = (0.23, 0.1, 0.85)
PEG_HALF_3 = (0.016, 0.016, 0.1)
PEG_TOP = PEG_POS_3[2] + PEG_HALF_3[2]
NUT_HALF_THICK = 0.01
# (name, centre x, y, half-sizes x, y) of robosuite's square-nut.xml boxes
NUT_BOXES = (
  ("nut_wall0", -0.03325, 0.0, 0.0105, 0.04375), ("nut_wall1", 0.0, 0.03325, 0.03125, 0.0105),
  ("nut_wall2", 0.0, -0.03325, 0.03125, 0.0105), ("nut_wall3", 0.03325, 0.0, 0.0105, 0.04375),
  ("nut_handle", 0.054, 0.0, 0.02525, 0.015875),
)
HANDLE_X, HANDLE_HALF_Y = 0.054, 0.015875
RANGE_X_2 = (-0.115, -0.11)
RANGE_Y_2 = (0.11, 0.225)
Z_OFFSET = 0.005
ON_PEG_XY, ON_PEG_Z = 0.03, 0.05
# pads on the handle: robosuite's nut geom friction (0.95, torsional 0.3; MuJoCo takes the larger of two
# geoms' values, so robosuite's pads grip the nut with these). With MuJoCo's default torsional 0.005 the
# nut, held 5 cm from its centre of mass, slowly pivoted down about the pinch axis while carried.
PAD_FRICTION = "0.95 0.95 0.3 0.1 0.1"
NUT_QPOS = slice(panda.NQ_ROBOT, panda.NQ_ROBOT + 7)


class Square(task.ArmTask):
  NAME = "square"
  OBJECT_DIM = 14
  INIT_DIM = 3  # nut x, y, yaw

  def objects_xml(self) -> str:
    boxes = "\n".join(
      f'<geom name="{n}" type="box" size="{hx} {hy} {NUT_HALF_THICK}" pos="{x} {y} 0" density="100" '
      f'rgba="0.2 0.3 0.9 1"/>' for n, x, y, hx, hy in NUT_BOXES)
    px, py, pz = PEG_POS_3
    return f"""
    <geom name="table" type="plane" size="0.4 0.4 0.01" pos="0 0 {TABLE_TOP}" rgba="0.8 0.7 0.6 1"/>
    <geom name="peg1" type="box" size="{' '.join(map(str, PEG_HALF_3))}" pos="{px} {py} {pz}"
        rgba="0.8 0.6 0.2 1"/>
    <geom name="peg2" type="cylinder" size="0.02 0.1" pos="{px} {-py} {pz}" rgba="0.7 0.7 0.7 1"/>
    <body name="nut" pos="{RANGE_X_2[0]} {RANGE_Y_2[0]} {TABLE_TOP + NUT_HALF_THICK}">
      <freejoint name="nut"/>
      {boxes}
    </body>"""

  def pairs_xml(self) -> str:
    names = [b[0] for b in NUT_BOXES]
    return "\n".join(
      [panda.pair(n, "table") for n in names]
      + [panda.pair(n, "peg1") for n in names]
      + [panda.gripper_pairs("nut_handle", pad_friction=PAD_FRICTION, solref="0.01 1"),
         panda.pair("left_pad", "table"), panda.pair("right_pad", "table")])

  def sample_object_init(self, key) -> jax.Array:
    key_x, key_y, key_yaw = jax.random.split(key, 3)
    return jnp.stack([jax.random.uniform(key_x, (), minval=RANGE_X_2[0], maxval=RANGE_X_2[1]),
                      jax.random.uniform(key_y, (), minval=RANGE_Y_2[0], maxval=RANGE_Y_2[1]),
                      jax.random.uniform(key_yaw, (), maxval=2 * jnp.pi)])

  def place_objects(self, qpos, obj_init):
    pos_3 = jnp.array([obj_init[0], obj_init[1], TABLE_TOP + NUT_HALF_THICK + Z_OFFSET])
    return qpos.at[NUT_QPOS].set(jnp.concatenate([pos_3, task.yaw_quat_wxyz(obj_init[2])]))

  def nut_pose(self, data: mjx.Data):
    return data.qpos[NUT_QPOS][:3], data.qpos[NUT_QPOS][3:]

  def success(self, data: mjx.Data) -> jax.Array:
    return on_peg(self.nut_pose(data)[0])

  def object_obs(self, data: mjx.Data, eef_pos_3, eef_mat_3x3) -> jax.Array:
    pos_3, quat_wxyz = self.nut_pose(data)
    rel_pos_3, rel_quat = task.relative_pose(eef_pos_3, eef_mat_3x3, pos_3, osc.quat_wxyz_to_mat(quat_wxyz))
    return jnp.concatenate([pos_3, task.quat_wxyz_to_xyzw(quat_wxyz), rel_pos_3, rel_quat])

  @classmethod
  def trace_features(cls, initial_NxS, qpos_TxNxQ, length_N) -> dict:
    """The arm tasks' columns (``task.ArmTask.trace_features``) and where the nut ends against the peg: its
    centre's horizontal distance from the peg's axis (m; the success test wants |dx|, |dy| < 0.03), its yaw
    off the peg's faces modulo the square's 90 degrees (0: aligned; the ring's 6.75 mm of clearance per side
    at 0 shrinks to 0.12 mm at 45) and its tilt from level (deg)."""
    features = super().trace_features(initial_NxS, qpos_TxNxQ, length_N)
    nut_Nx7 = task.at_end(np.asarray(qpos_TxNxQ, np.float64), length_N)[:, NUT_QPOS]
    w, x, y, z = nut_Nx7[:, 3:].T
    yaw_deg = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return {**features, "nut_peg_xy_end_m": np.hypot(*(nut_Nx7[:, :2] - np.array(PEG_POS_3[:2])).T),
            "nut_yaw_off_end_deg": np.abs((yaw_deg + 45) % 90 - 45),
            "nut_tilt_end_deg": task.tilt_deg(nut_Nx7[:, 3:])}


def on_peg(nut_pos_3) -> jax.Array:
  """robosuite's NutAssembly.on_peg for the square peg."""
  off_2 = jnp.abs(nut_pos_3[:2] - jnp.array(PEG_POS_3[:2]))
  return jnp.all(off_2 < ON_PEG_XY) & (nut_pos_3[2] < TABLE_TOP + ON_PEG_Z)
