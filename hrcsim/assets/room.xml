<!--
  The study room of the kitting scenario (paper §IV-A; docs/mjx.md), default layout.

  Frame: metres, z up. The tape runs along y = 0: the human works at y > 0,
  the robot at y < 0, the shared-area table (SA) straddles the tape at the
  origin. Every path is a straight line from an agent's SA stand point to a
  table stand point, so a round trip is twice that distance:
    human  SA-HT1 3.5 m (7 m round trip)   SA-HT2 8.5 m (17 m)
    robot  SA-RT1 2.0 m (4 m)              SA-RT2 6.0 m (12 m)
           SA-conveyor 2.0 m (a returned block costs the near-table trip)
  The far stand points lie along the 3-4-5 direction (0.6, +-0.8) so the
  far path clears the near table. Table centres sit 0.85 m beyond their
  stand points (table half-depth 0.4 m + agent radius + clearance).
  Nothing collides: contacts are disabled and every geom has contype 0.
  qpos of the agents is their world (x, y): human [0:2], robot [2:4].
-->
<mujoco model="hrcsim_room">
  <compiler angle="radian" autolimits="true"/>
  <!-- 0.05 s step, one control per step: see docs/mjx.md for the measured
       travel-time error. implicitfast integrates the actuator kv implicitly. -->
  <option timestep="0.05" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0"/>
    <site type="sphere" size="0.05" rgba="1 1 1 0.4"/>
    <default class="table">
      <geom type="box" rgba="0.55 0.42 0.3 1"/>
    </default>
    <default class="bin">
      <geom type="box" size="0.15 0.15 0.06"/>
    </default>
    <default class="stand">
      <site type="cylinder" size="0.08 0.002" rgba="1 1 1 0.6"/>
    </default>
    <default class="spot">
      <site type="box" size="0.04 0.04 0.002" rgba="0.9 0.9 0.9 1"/>
    </default>
    <default class="block">
      <!-- hidden until a renderer sets its rgba from a block material -->
      <geom type="box" size="0.03 0.03 0.03" rgba="0.5 0.5 0.5 0"/>
    </default>
    <default class="tape">
      <geom type="box" rgba="1 0.85 0 1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.82 0.82 0.82" rgb2="0.74 0.74 0.74"/>
    <material name="floor" texture="grid" texrepeat="12 18"/>
    <!-- block colors; room.py reads these to color blocks and bins -->
    <material name="green" rgba="0.2 0.7 0.25 1"/>
    <material name="orange" rgba="1 0.55 0.1 1"/>
    <material name="pink" rgba="1 0.45 0.75 1"/>
    <material name="blue" rgba="0.2 0.4 0.9 1"/>
  </asset>

  <worldbody>
    <light pos="1.5 1 8" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="1.5 1.0 17" xyaxes="1 0 0 0 1 0"/>
    <geom name="floor" type="plane" pos="1.5 1 0" size="6 9 0.1" material="floor"/>

    <!-- tape between the work areas, interrupted by SA and crossed by the conveyor -->
    <geom name="tape_left" class="tape" pos="-2.75 0 0.001" size="1.75 0.025 0.001"/>
    <geom name="tape_right" class="tape" pos="4.25 0 0.001" size="3.25 0.025 0.001"/>

    <!-- shared area: 4 workspaces (columns along x) x 5 spots (along y) -->
    <geom name="SA" class="table" pos="0 0 0.375" size="1.0 0.4 0.375"/>
    <site name="spot_0" class="spot" pos="-0.75 -0.3 0.752"/>
    <site name="spot_1" class="spot" pos="-0.75 -0.15 0.752"/>
    <site name="spot_2" class="spot" pos="-0.75 0 0.752"/>
    <site name="spot_3" class="spot" pos="-0.75 0.15 0.752"/>
    <site name="spot_4" class="spot" pos="-0.75 0.3 0.752"/>
    <site name="spot_5" class="spot" pos="-0.25 -0.3 0.752"/>
    <site name="spot_6" class="spot" pos="-0.25 -0.15 0.752"/>
    <site name="spot_7" class="spot" pos="-0.25 0 0.752"/>
    <site name="spot_8" class="spot" pos="-0.25 0.15 0.752"/>
    <site name="spot_9" class="spot" pos="-0.25 0.3 0.752"/>
    <site name="spot_10" class="spot" pos="0.25 -0.3 0.752"/>
    <site name="spot_11" class="spot" pos="0.25 -0.15 0.752"/>
    <site name="spot_12" class="spot" pos="0.25 0 0.752"/>
    <site name="spot_13" class="spot" pos="0.25 0.15 0.752"/>
    <site name="spot_14" class="spot" pos="0.25 0.3 0.752"/>
    <site name="spot_15" class="spot" pos="0.75 -0.3 0.752"/>
    <site name="spot_16" class="spot" pos="0.75 -0.15 0.752"/>
    <site name="spot_17" class="spot" pos="0.75 0 0.752"/>
    <site name="spot_18" class="spot" pos="0.75 0.15 0.752"/>
    <site name="spot_19" class="spot" pos="0.75 0.3 0.752"/>

    <!-- red light near SA, on the robot's side; a renderer switches its rgba -->
    <geom name="light_pole" type="cylinder" pos="1.2 -0.5 0.75" size="0.03 0.75" rgba="0.3 0.3 0.3 1"/>
    <site name="red_light" type="sphere" pos="1.2 -0.5 1.58" size="0.08" rgba="0.35 0.05 0.05 1"/>

    <!-- human tables -->
    <geom name="HT1" class="table" pos="0 5.25 0.375" size="0.6 0.4 0.375"/>
    <geom name="HT1_bin_green" class="bin" pos="-0.25 5.25 0.81" material="green"/>
    <geom name="HT1_bin_orange" class="bin" pos="0.25 5.25 0.81" material="orange"/>
    <geom name="HT2" class="table" pos="5.1 8.55 0.375" size="0.6 0.4 0.375"/>
    <geom name="HT2_bin_pink" class="bin" pos="4.85 8.55 0.81" material="pink"/>
    <geom name="HT2_bin_blue" class="bin" pos="5.35 8.55 0.81" material="blue"/>

    <!-- robot tables -->
    <geom name="RT1" class="table" pos="0 -3.75 0.375" size="0.6 0.4 0.375"/>
    <geom name="RT1_bin_green" class="bin" pos="-0.25 -3.75 0.81" material="green"/>
    <geom name="RT1_bin_pink" class="bin" pos="0.25 -3.75 0.81" material="pink"/>
    <geom name="RT2" class="table" pos="3.6 -6.55 0.375" size="0.6 0.4 0.375"/>
    <geom name="RT2_bin_orange" class="bin" pos="3.35 -6.55 0.81" material="orange"/>
    <geom name="RT2_bin_blue" class="bin" pos="3.85 -6.55 0.81" material="blue"/>

    <!-- conveyor: from beside RT1 across the tape to the human side -->
    <geom name="conveyor" type="box" pos="-2.0 -0.95 0.35" size="0.25 2.95 0.35" rgba="0.25 0.25 0.28 1"/>
    <site name="conveyor_robot_end" pos="-2.0 -2.5 0.75"/>
    <site name="conveyor_human_end" pos="-2.0 1.8 0.75"/>

    <!-- stand points (z = 0, on the floor) -->
    <site name="h_stand_SA" class="stand" pos="0 0.9 0"/>
    <site name="h_stand_HT1" class="stand" pos="0 4.4 0"/>
    <site name="h_stand_HT2" class="stand" pos="5.1 7.7 0"/>
    <site name="r_stand_SA" class="stand" pos="0 -0.9 0"/>
    <site name="r_stand_RT1" class="stand" pos="0 -2.9 0"/>
    <site name="r_stand_RT2" class="stand" pos="3.6 -5.7 0"/>
    <site name="r_stand_conveyor" class="stand" pos="-1.2 -2.5 0"/>

    <!-- the human: 70 kg, radius 0.25 m; qpos = world (x, y) -->
    <body name="human" pos="0 0 0">
      <joint name="h_x" type="slide" axis="1 0 0"/>
      <joint name="h_y" type="slide" axis="0 1 0"/>
      <geom name="h_body" type="capsule" fromto="0 0 0.3 0 0 1.45" size="0.25" mass="70" rgba="0.3 0.5 0.8 1"/>
      <site name="h_centre" pos="0 0 0"/>
    </body>

    <!-- the robot base (Fetch-like): 113 kg, radius 0.3 m; qpos = world (x, y) -->
    <body name="robot" pos="0 0 0">
      <joint name="r_x" type="slide" axis="1 0 0"/>
      <joint name="r_y" type="slide" axis="0 1 0"/>
      <geom name="r_base" type="cylinder" pos="0 0 0.2" size="0.3 0.2" mass="90" rgba="0.85 0.85 0.85 1"/>
      <geom name="r_torso" type="box" pos="-0.08 0 0.8" size="0.12 0.15 0.4" mass="23" rgba="0.6 0.6 0.65 1"/>
      <site name="r_centre" pos="0 0 0"/>
    </body>

    <!-- blocks, one per spot plus one carried by each agent (pictures only) -->
    <body name="block_0" mocap="true" pos="-0.75 -0.3 0.785"><geom class="block"/></body>
    <body name="block_1" mocap="true" pos="-0.75 -0.15 0.785"><geom class="block"/></body>
    <body name="block_2" mocap="true" pos="-0.75 0 0.785"><geom class="block"/></body>
    <body name="block_3" mocap="true" pos="-0.75 0.15 0.785"><geom class="block"/></body>
    <body name="block_4" mocap="true" pos="-0.75 0.3 0.785"><geom class="block"/></body>
    <body name="block_5" mocap="true" pos="-0.25 -0.3 0.785"><geom class="block"/></body>
    <body name="block_6" mocap="true" pos="-0.25 -0.15 0.785"><geom class="block"/></body>
    <body name="block_7" mocap="true" pos="-0.25 0 0.785"><geom class="block"/></body>
    <body name="block_8" mocap="true" pos="-0.25 0.15 0.785"><geom class="block"/></body>
    <body name="block_9" mocap="true" pos="-0.25 0.3 0.785"><geom class="block"/></body>
    <body name="block_10" mocap="true" pos="0.25 -0.3 0.785"><geom class="block"/></body>
    <body name="block_11" mocap="true" pos="0.25 -0.15 0.785"><geom class="block"/></body>
    <body name="block_12" mocap="true" pos="0.25 0 0.785"><geom class="block"/></body>
    <body name="block_13" mocap="true" pos="0.25 0.15 0.785"><geom class="block"/></body>
    <body name="block_14" mocap="true" pos="0.25 0.3 0.785"><geom class="block"/></body>
    <body name="block_15" mocap="true" pos="0.75 -0.3 0.785"><geom class="block"/></body>
    <body name="block_16" mocap="true" pos="0.75 -0.15 0.785"><geom class="block"/></body>
    <body name="block_17" mocap="true" pos="0.75 0 0.785"><geom class="block"/></body>
    <body name="block_18" mocap="true" pos="0.75 0.15 0.785"><geom class="block"/></body>
    <body name="block_19" mocap="true" pos="0.75 0.3 0.785"><geom class="block"/></body>
    <body name="block_human" mocap="true" pos="0 0.9 1.0"><geom class="block"/></body>
    <body name="block_robot" mocap="true" pos="0 -0.9 1.0"><geom class="block"/></body>
  </worldbody>

  <actuator>
    <!-- velocity servos on the planar joints: force = kv (ctrl - qvel), so the
         speed relaxes to the command with time constant mass / kv:
         human 70 / 350 = 0.2 s (95 % of walking speed within 0.6 s, about a
         stride), robot 113 / 282.5 = 0.4 s (at most 1 m/s^2 at a 0.4 m/s cap).
         ctrlrange is a per-axis hard bound (human 2.5 m/s, above brisk walking;
         robot 1 m/s, about the Fetch base's top speed); the trip controller
         caps the norm of the command at the agent's own speed. -->
    <velocity name="h_vx" joint="h_x" kv="350" ctrlrange="-2.5 2.5"/>
    <velocity name="h_vy" joint="h_y" kv="350" ctrlrange="-2.5 2.5"/>
    <velocity name="r_vx" joint="r_x" kv="282.5" ctrlrange="-1.0 1.0"/>
    <velocity name="r_vy" joint="r_y" kv="282.5" ctrlrange="-1.0 1.0"/>
  </actuator>

  <keyframe>
    <!-- both agents at their shared-area stand points -->
    <key name="home" qpos="0 0.9 0 -0.9"/>
  </keyframe>
</mujoco>
