"""robosuite's PickPlaceCan: take the can from the left bin and put it in its quadrant of the right bin.

Bins as robosuite's BinsArena: bin1 centred at (0.1, -0.25), bin2 at (0.1, 0.28), each 0.39 x 0.49 m,
floor at z = 0.8; the Panda at (-0.5, -0.1, 0.912). Can placement as robosuite's single-object sampler
(x_range +-(0.39 / 2 - 0.05), y_range +-(0.49 / 2 - 0.05) about bin1's centre with
ensure_object_boundary_in_range, which takes off the can's horizontal radius, 0.0354 from its
horizontal_radius_site): x ~ U(-0.110, 0.110), y ~ U(-0.160, 0.160), yaw ~ U(0, 2 pi), on the floor.
Success (robosuite's PickPlace._check_success for the can, object 3): the can's centre in its quadrant of
bin2 (`not_in_bin` false: 0.1 < x < 0.295, 0.28 < y < 0.525 and 0.8 < z < 0.9) and the gripper away from
it: r_reach = 1 - tanh(10 d) < 0.6 for d the distance from the end-effector site (the point the OSC
controls, robosuite's eef site) to the can's body position, i.e. d > atanh(0.4) / 10 = 0.0424 m. A can
still held in the pinch (d ~ 1-2 cm) is not a success; the gripper must let go and move off.
object obs (14): Can_pos (3), Can_quat (4, xyzw), Can_to_robot0_eef_pos (3), Can_to_robot0_eef_quat (4)
(the can's pose in the end-effector frame).

Collision (explicit pairs, all of them tests MJX has for these types; it has none for box-cylinder):
* the can: a capsule (radius 0.033) for its side, against the gripper, the eight bin walls and the floor,
  and a thin box base for standing on the floor. The capsule stops 2 mm short of the can's bottom, so a
  standing can rests on the base alone (its corners on the can's rim: a 46.7 mm square, the support of a
  can's rim on four contact points) and the capsule takes the floor only once the can tips past ~70 deg,
  so a can on its side lies on it (before, only the base touched the floor and a fallen can sank through
  it). Not a cylinder: MJX's plane-cylinder test puts three points on the rim, a triangle whose inner
  radius is half the can's.
* the fingers against the walls: one capsule per finger around its finger box and pad (panda.TIP_GEOMS);
  capsule-box is the cheaper test (the finger and pad boxes against the walls made the step 2.4x slower
  than these). The pads (the gripper's lowest part) against the floor, as on Lift's table.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs.robomimic import osc, panda, task

FLOOR = 0.8
BIN1_2 = (0.1, -0.25)
BIN2_2 = (0.1, 0.28)
BIN_SIZE_2 = (0.39, 0.49)
CAN_RADIUS, CAN_HALF_HEIGHT = 0.033, 0.06
CAN_HORIZONTAL_RADIUS = float(np.hypot(0.025, 0.025))  # robosuite's can.xml horizontal_radius_site
RANGE_X = BIN_SIZE_2[0] / 2 - 0.05 - CAN_HORIZONTAL_RADIUS
RANGE_Y = BIN_SIZE_2[1] / 2 - 0.05 - CAN_HORIZONTAL_RADIUS
BASE_HALF = CAN_RADIUS / np.sqrt(2)  # the base box's corners on the can's rim
BASE_HALF_THICK = 0.004
SIDE_GAP = 0.002  # the side capsule ends this far above the can's bottom
WALL_HALF_THICK, WALL_HALF_HEIGHT = 0.01, 0.05
WALLS = tuple(f"{b}_wall{i}" for b in ("bin1", "bin2") for i in range(4))
TARGET_LO_3 = (BIN2_2[0], BIN2_2[1], FLOOR)
TARGET_HI_3 = (BIN2_2[0] + BIN_SIZE_2[0] / 2, BIN2_2[1] + BIN_SIZE_2[1] / 2, FLOOR + 0.1)
TARGET_CENTRE_2 = (BIN2_2[0] + BIN_SIZE_2[0] / 4, BIN2_2[1] + BIN_SIZE_2[1] / 4)
CAN_QPOS = slice(panda.NQ_ROBOT, panda.NQ_ROBOT + 7)
R_REACH_MAX = 0.6  # robosuite: success needs r_reach = 1 - tanh(10 * |eef - can|) below this
RELEASE_DIST = float(np.arctanh(1.0 - R_REACH_MAX) / 10.0)  # = 0.0424 m, the eef-can distance it takes


def _bin_walls(name, cx, cy):
  hx, hy, h, t = BIN_SIZE_2[0] / 2, BIN_SIZE_2[1] / 2, WALL_HALF_HEIGHT, WALL_HALF_THICK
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
  FINGER_TIPS = True

  def objects_xml(self) -> str:
    # side capsule from the can's top (+0.06) down to SIDE_GAP above its bottom
    side_half = (2 * CAN_HALF_HEIGHT - SIDE_GAP) / 2
    side_z = SIDE_GAP / 2
    return f"""
    <geom name="floor" type="plane" size="1 1 0.01" pos="0 0 {FLOOR}" rgba="0.8 0.7 0.6 1"/>
    {_bin_walls("bin1", *BIN1_2)}
    {_bin_walls("bin2", *BIN2_2)}
    <body name="can" pos="{BIN1_2[0]} {BIN1_2[1]} {FLOOR + CAN_HALF_HEIGHT}">
      <freejoint name="can"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1.2e-4 1.2e-4 5.4e-5"/>
      <geom name="can" type="capsule" size="{CAN_RADIUS} {side_half - CAN_RADIUS}" pos="0 0 {side_z}"
          rgba="0.8 0.1 0.1 1"/>
      <geom name="can_base" type="box" size="{BASE_HALF} {BASE_HALF} {BASE_HALF_THICK}"
          pos="0 0 {-CAN_HALF_HEIGHT + BASE_HALF_THICK}"/>
    </body>"""

  def pairs_xml(self) -> str:
    return "\n".join([panda.pair(g, "floor") for g in ("can_base", "can", *panda.PAD_GEOMS)]
                     + [panda.pair(g, w) for g in ("can", *panda.TIP_GEOMS) for w in WALLS]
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

  def in_target_bin(self, data: mjx.Data) -> jax.Array:
    """robosuite's `not not_in_bin(can_pos, 3)`: the can's centre inside its quadrant of bin2."""
    pos_3 = self.can_pose(data)[0]
    return jnp.all(pos_3 > jnp.array(TARGET_LO_3)) & jnp.all(pos_3 < jnp.array(TARGET_HI_3))

  def success(self, data: mjx.Data) -> jax.Array:
    """robosuite's _check_success: in the target bin and r_reach = 1 - tanh(10 d) < 0.6, d = |eef - can|
    (the can's body position is its freejoint's position)."""
    dist = jnp.linalg.norm(self.eef_pose(data)[0] - self.can_pose(data)[0])
    return self.in_target_bin(data) & (1.0 - jnp.tanh(10.0 * dist) < R_REACH_MAX)

  def object_obs(self, data: mjx.Data, eef_pos_3, eef_mat_3x3) -> jax.Array:
    pos_3, quat_wxyz = self.can_pose(data)
    rel_pos_3, rel_quat = task.relative_pose(eef_pos_3, eef_mat_3x3, pos_3, osc.quat_wxyz_to_mat(quat_wxyz))
    return jnp.concatenate([pos_3, task.quat_wxyz_to_xyzw(quat_wxyz), rel_pos_3, rel_quat])
