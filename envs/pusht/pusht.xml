<!-- PushT in pixel units (1 length unit = 1 px of the original 512 x 512 workspace), top-down, no gravity.
     Constants follow Diffusion Policy / gym-pusht (see shared/specs/pusht*.md); contact settings from the
     prototype in pusht_mjx_notes.md. The agent is kinematic in the reference: here it is a very heavy sphere
     whose qpos/qvel the env overwrites with the exact PD state before every substep, so its velocity enters
     the contact but contacts never move it. -->
<mujoco model="pusht">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler" solver="Newton" cone="pyramidal"
          iterations="100" ls_iterations="50" tolerance="1e-10">
    <!-- eulerdamp is a no-op without joint damping; the rest are unused features MJX would still run. -->
    <flag frictionloss="disable" limit="disable" equality="disable" actuation="disable" eulerdamp="disable"/>
  </option>
  <default>
    <!-- Frictionless (condim 1), nearly hard, critically-overdamped contacts. -->
    <geom condim="1" solref="0.02 2.2" solimp="0.9999 0.9999 0.001 0.5 2" friction="0 0 0" margin="0"/>
    <joint damping="0" armature="0"/>
    <!-- Block-wall contacts (the walls and the T's hull points, which touch nothing else) are softer:
         impedance 0.99, i.e. constraint regularisation (1 - d) / d = 0.01 instead of 1e-4. When the pusher
         drives the block into a wall the contact problem is infeasible or a near-singular wedge; nearly hard
         rows solve it with a huge tangential velocity (the block thrown up to ~150 px in one env step), where
         pymunk's 10 Gauss-Seidel iterations give way into the wall instead. 0.99 brings the squeeze back to
         pymunk's per-step displacement (envs/pusht/wall_squeeze.py, FIDELITY.md "Wall squeeze"). -->
    <default class="wall_contact">
      <geom solimp="0.99 0.99 0.001 0.5 2"/>
      <default class="hull">
        <geom type="sphere" size="0.001" contype="8" conaffinity="4"/>
      </default>
    </default>
  </default>
  <worldbody>
    <!-- Walls: the reference's segments at 5 and 506 with radius 2 -> inner faces at 7 and 504. The block
         cannot reach two opposite walls at once (it spans <= 153 px of the 497), so two mocap planes stand in
         for the four: before every substep the env puts wall_x at the wall nearer the block's x (x = 7, normal
         +x, or x = 504, normal -x) and wall_y likewise. Same contacts as four static walls, a third of the
         constraint rows (MJX's cost grows with them). contype 4 / conaffinity 8: they touch only the block's
         hull points (contype 8), never the agent (contype 2), as in pymunk where a kinematic body never
         collides with static ones. -->
    <body name="wall_x" mocap="true" pos="7 0 0" zaxis="1 0 0">
      <geom name="wall_x" class="wall_contact" type="plane" size="0 0 1" contype="4" conaffinity="8"/>
    </body>
    <body name="wall_y" mocap="true" pos="0 7 0" zaxis="0 1 0">
      <geom name="wall_y" class="wall_contact" type="plane" size="0 0 1" contype="4" conaffinity="8"/>
    </body>

    <body name="agent">
      <joint name="agent_x" type="slide" axis="1 0 0"/>
      <joint name="agent_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1e4" diaginertia="1e6 1e6 1e6"/>
      <geom name="agent" type="sphere" size="15" contype="2" conaffinity="0"/>
    </body>

    <!-- Block frame = centre of gravity: pymunk origin + (0, 45) in the body frame. Bar: y in [0, 30],
         stem: y in [30, 120] about the pymunk origin. Boxes are tall (z half-size 40) so the agent sphere
         only meets side faces. Inertia 3000 about z (the reference's doubled bar moment). -->
    <body name="block">
      <joint name="block_x" type="slide" axis="1 0 0"/>
      <joint name="block_y" type="slide" axis="0 1 0"/>
      <joint name="block_angle" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1500 1500 3000"/>
      <geom name="bar" type="box" size="60 15 40" pos="0 -30 0" contype="1" conaffinity="2"/>
      <geom name="stem" type="box" size="15 45 40" pos="0 30 0" contype="1" conaffinity="2"/>
      <!-- The T's convex hull corners: a plane only ever touches the hull, so these six points (one contact
           each against a wall, where a box would give four) carry all block-wall contacts (class hull:
           0.001-radius spheres, contype 8, the softer wall_contact impedance). -->
      <geom name="hull0" class="hull" pos="-60 -45 0"/>
      <geom name="hull1" class="hull" pos="60 -45 0"/>
      <geom name="hull2" class="hull" pos="60 -15 0"/>
      <geom name="hull3" class="hull" pos="15 75 0"/>
      <geom name="hull4" class="hull" pos="-15 75 0"/>
      <geom name="hull5" class="hull" pos="-60 -15 0"/>
    </body>
  </worldbody>
</mujoco>
