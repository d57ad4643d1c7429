"""Franka Emika Panda arm + parallel gripper as MJCF text, with primitive collision geometry for MJX.

Kinematics (body offsets, joint axes), joint limits and link inertias are mujoco_menagerie's
franka_emika_panda/panda.xml (Apache-2.0; README.md beside this file); torque limits are Franka's
published ones (87 N m joints 1-4, 12 N m joints 5-7). The arm is torque-driven (motor actuators), as
robosuite's Panda under its operational-space controller; the fingers are robosuite's PandaGripper drive
(position servos, kp 1000, +-20 N, damping 100, armature 1).

Collision: only the gripper collides (hand box, two finger boxes, two fingertip pads), through explicit
contact pairs a task lists (`pairs_xml`), so MJX checks a handful of primitive pairs per substep instead of
every mesh pair. The arm links carry capsules for inertia-free visuals only.

qpos layout of every scene: [arm joints 7, finger joints 2, task objects...]; dofs likewise.
"""

from __future__ import annotations

import numpy as np

# robosuite's Panda init_qpos; robosuite adds N(0, 0.02^2) joint noise at reset (initialization_noise).
HOME_QPOS_7 = np.array([0.0, np.pi / 16.0, 0.0, -np.pi / 2.0 - np.pi / 3.0, 0.0, np.pi - 0.2, np.pi / 4.0])
INIT_NOISE = 0.02
# robosuite's placement of the Panda beside a table of length 0.8 (base_xpos_offset -0.16 - 0.4), on its
# mount 0.912 m high; beside the bins arena (PickPlace) its offset is (-0.5, -0.1).
BASE_POS_3 = np.array([-0.56, 0.0, 0.912])
BINS_BASE_POS_3 = np.array([-0.5, -0.1, 0.912])
TORQUE_LIMIT_7 = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
FINGER_RANGE = 0.04  # each finger travels 0..0.04 m (finger_joint2 0..-0.04)
TCP_OFFSET = 0.1034  # Franka's hand TCP: 0.1034 m from the flange along the hand's z axis
NQ_ROBOT, NV_ROBOT, NU_ROBOT = 9, 9, 9
ARM, FINGERS = slice(0, 7), slice(7, 9)

_ARM = """
<body name="link0" pos="{base}">
  <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
      fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
  <geom class="viz" type="cylinder" size="0.06 0.05" pos="0 0 0.05"/>
  <body name="link1" pos="0 0 0.333">
    <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
        fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
    <joint name="joint1" range="-2.8973 2.8973"/>
    <geom class="viz" type="capsule" size="0.06" fromto="0 0 -0.2 0 0 0"/>
    <body name="link2" quat="1 -1 0 0">
      <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
          fullinertia="0.0079620 2.8110e-2 2.5995e-2 -3.925e-3 1.0254e-2 7.04e-4"/>
      <joint name="joint2" range="-1.7628 1.7628"/>
      <geom class="viz" type="capsule" size="0.06" fromto="0 0 0 0 -0.2 0"/>
      <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
        <joint name="joint3" range="-2.8973 2.8973"/>
        <inertial mass="3.228604" pos="2.7518e-2 3.9252e-2 -6.6502e-2"
            fullinertia="3.7242e-2 3.6155e-2 1.083e-2 -4.761e-3 -1.1396e-2 -1.2805e-2"/>
        <geom class="viz" type="capsule" size="0.055" fromto="0 0 -0.15 0.0825 0 0"/>
        <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
          <inertial mass="3.587895" pos="-5.317e-2 1.04419e-1 2.7454e-2"
              fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.796e-3 -1.332e-3 8.641e-3"/>
          <joint name="joint4" range="-3.0718 -0.0698"/>
          <geom class="viz" type="capsule" size="0.055" fromto="0 0 0 -0.0825 0.1 0"/>
          <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
            <inertial mass="1.225946" pos="-1.1953e-2 4.1065e-2 -3.8437e-2"
                fullinertia="3.5549e-2 2.9474e-2 8.627e-3 -2.117e-3 -4.037e-3 2.29e-4"/>
            <joint name="joint5" range="-2.8973 2.8973"/>
            <geom class="viz" type="capsule" size="0.05" fromto="0 0 -0.25 0 0.05 0"/>
            <body name="link6" quat="1 1 0 0">
              <inertial mass="1.666555" pos="6.0149e-2 -1.4117e-2 -1.0517e-2"
                  fullinertia="1.964e-3 4.354e-3 5.433e-3 1.09e-4 -1.158e-3 3.41e-4"/>
              <joint name="joint6" range="-0.0175 3.7525"/>
              <geom class="viz" type="capsule" size="0.05" fromto="0 0 -0.03 0.088 0 0"/>
              <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                <inertial mass="7.35522e-01" pos="1.0517e-2 -4.252e-3 6.1597e-2"
                    fullinertia="1.2516e-2 1.0027e-2 4.815e-3 -4.28e-4 -1.196e-3 -7.41e-4"/>
                <joint name="joint7" range="-2.8973 2.8973"/>
                <geom class="viz" type="cylinder" size="0.045 0.04" pos="0 0 0.06"/>
                <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                  <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
                  <geom name="hand" class="col" type="box" size="0.022 0.1 0.022" pos="0 0 0.03"/>
                  <site name="eef" pos="0 0 {tcp}" size="0.005"/>
                  <body name="left_finger" pos="0 0 0.0584">
                    <inertial mass="0.015" pos="0 0 0" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                    <joint name="finger_joint1" class="finger" range="0 {finger}"/>
                    <geom name="left_finger" class="col" type="box" size="0.0085 0.006 0.018"
                        pos="0 0.0135 0.018"/>
                    <geom name="left_pad" class="col" type="box" size="0.0085 0.004 0.0085"
                        pos="0 0.0055 0.0445"/>{left_tip}
                  </body>
                  <body name="right_finger" pos="0 0 0.0584">
                    <inertial mass="0.015" pos="0 0 0" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                    <joint name="finger_joint2" class="finger" range="-{finger} 0"/>
                    <geom name="right_finger" class="col" type="box" size="0.0085 0.006 0.018"
                        pos="0 -0.0135 0.018"/>
                    <geom name="right_pad" class="col" type="box" size="0.0085 0.004 0.0085"
                        pos="0 -0.0055 0.0445"/>{right_tip}
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
"""

_ACTUATORS = "\n".join(
  [f'<motor name="torque{i + 1}" joint="joint{i + 1}" ctrlrange="{-t:g} {t:g}"/>'
   for i, t in enumerate(TORQUE_LIMIT_7)]
  + [f'<position name="finger{i + 1}" joint="finger_joint{i + 1}" kp="1000" forcerange="-20 20" '
     f'ctrlrange="{lo} {hi}"/>' for i, (lo, hi) in enumerate(((0.0, FINGER_RANGE), (-FINGER_RANGE, 0.0)))])

_TEMPLATE = """<mujoco model="{name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" solver="Newton" cone="pyramidal"
      iterations="{iterations}" ls_iterations="{ls_iterations}"/>
  <default>
    <joint axis="0 0 1" armature="0.1" damping="1"/>
    <geom contype="0" conaffinity="0" friction="1 0.005 0.0001"/>
    <default class="viz"><geom rgba="0.9 0.9 0.9 1" mass="0"/></default>
    <default class="col"><geom rgba="0.3 0.3 0.3 1" mass="0"/></default>
    <default class="finger"><joint type="slide" axis="0 1 0" damping="100" armature="1"/></default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    {arm}
    {objects}
  </worldbody>
  <contact>
    {pairs}
  </contact>
  <actuator>
    {actuators}
  </actuator>
</mujoco>
"""

GRIPPER_GEOMS = ("hand", "left_finger", "right_finger", "left_pad", "right_pad")
PAD_GEOMS = ("left_pad", "right_pad")
TIP_GEOMS = ("left_tip", "right_tip")
# One capsule per finger enclosing its finger box and pad (outer face y = 0.0195, bottom z = 0.053 in the
# finger's frame, as the boxes'), for contacts with large static boxes such as bin walls: MJX's capsule-box
# test costs about half its box-box test, and a wall needs no more than the finger's outline.
_TIP = ('\n                    <geom name="{side}_tip" class="col" type="capsule" size="0.0085" '
        'fromto="0 {y} 0.0085 0 {y} 0.0445"/>')


def scene_xml(name: str, objects_xml: str, pairs_xml: str, timestep: float, iterations: int,
              ls_iterations: int, base_pos_3=BASE_POS_3, finger_tips: bool = False) -> str:
  """A whole scene: the arm at robosuite's base pose, then the task's bodies (after the robot, so the
  robot's qpos/dofs come first) and contact pairs. finger_tips: add the TIP_GEOMS (they collide only in
  the pairs a task lists)."""
  tips = {f"{side}_tip": _TIP.format(side=side, y=y) if finger_tips else ""
          for side, y in (("left", 0.011), ("right", -0.011))}
  arm = _ARM.format(base=" ".join(f"{v:g}" for v in base_pos_3), tcp=TCP_OFFSET, finger=FINGER_RANGE, **tips)
  return _TEMPLATE.format(name=name, timestep=timestep, iterations=iterations, ls_iterations=ls_iterations,
                          arm=arm, objects=objects_xml, pairs=pairs_xml, actuators=_ACTUATORS)


def pair(geom1: str, geom2: str, condim: int = 3, friction: str = "1 1 0.005 0.0001 0.0001",
         solref: str | None = None, solimp: str | None = None) -> str:
  extra = (f' solref="{solref}"' if solref else "") + (f' solimp="{solimp}"' if solimp else "")
  return f'<pair geom1="{geom1}" geom2="{geom2}" condim="{condim}" friction="{friction}"{extra}/>'


def gripper_pairs(obj_geom: str, condim: int = 4, pad_friction: str = "1 1 0.005 0.0001 0.0001",
                  solref: str | None = None, solimp: str | None = None) -> str:
  """Every gripper geom against one object geom (pads with torsional friction, so a pinch holds).
  solref / solimp (MuJoCo's contact softness) apply to every pair when given; defaults: MuJoCo's."""
  return "\n".join(pair(g, obj_geom, condim, pad_friction, solref, solimp) if g in PAD_GEOMS
                   else pair(g, obj_geom, 3, solref=solref, solimp=solimp) for g in GRIPPER_GEOMS)
