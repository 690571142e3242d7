<!--
  The paper's 2022 simulation world (visualhci.py:247-319, main.py:44-45 of the 2022 simulator) as a MuJoCo scene.

  Frame: metres, z up, from the 2022 canvas (1700 x 900 px, y pointing down)
  by x = 0.006 px_x, y = 0.006 (900 - px_y): 1 px = scenario.sim2022.m_per_px
  = 0.006 m, and the picture seen from above is the canvas itself.

  Home of each agent is its stand point T beside the one shared table
  (left); the places are the stand points W1..W4 at the four workspaces.
  Every path is a straight line T -> W, so a round trip is twice
  that distance (d in pixels, round trip 2 d 0.006 m):
    human  T (210,340)  W1 (717,110) d 556.7   W2 (1540,100) 1351.5
                        W3 (1540,600) 1355.2   W4 (850,740)   754.7
    robot  T (210,500)  W1 (849,110) 748.6     W2 (1540,233) 1356.5
                        W3 (1540,750) 1353.3   W4 (717,740)   560.9
  Spot i is on workspace i // 5 (W1 top, W2 and W3 right, W4 bottom).
  The two agents' paths cross and come close (the 2022 robot steers round
  the human with a potential field, which is not modelled): nothing collides,
  contacts are disabled and every geom has contype 0.
  qpos of the agents is their world (x, y): human [0:2], robot [2:4].
-->
<mujoco model="hrcsim_sim2022">
  <compiler angle="radian" autolimits="true"/>
  <!-- The control period (dynamics.control_period_s) replaces this step at load. -->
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
    <default class="stand">
      <site type="cylinder" size="0.08 0.002" rgba="1 1 1 0.6"/>
    </default>
    <default class="spot">
      <site type="box" size="0.04 0.04 0.002" rgba="0.9 0.9 0.9 1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.82 0.82 0.82" rgb2="0.74 0.74 0.74"/>
    <material name="floor" texture="grid" texrepeat="17 9"/>
    <!-- block colors (room.py reads them) -->
    <material name="green" rgba="0.2 0.7 0.25 1"/>
    <material name="orange" rgba="1 0.55 0.1 1"/>
    <material name="pink" rgba="1 0.45 0.75 1"/>
    <material name="blue" rgba="0.2 0.4 0.9 1"/>
  </asset>

  <worldbody>
    <light pos="5.1 2.7 8" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="5.1 2.7 13" xyaxes="1 0 0 0 1 0"/>
    <!-- the canvas: x 0..10.2 m, y 0..5.4 m -->
    <geom name="floor" type="plane" pos="5.1 2.7 0" size="5.1 2.7 0.1" material="floor"/>

    <!-- the one table both agents take blocks from (px x 1-201, y 275-625) -->
    <geom name="table" class="table" pos="0.606 2.7 0.375" size="0.6 1.05 0.375"/>

    <!-- workspaces (px: W1 x 700-900 y 0-90, W2 x 1609-1699 y 100-300,
         W3 x 1609-1699 y 600-800, W4 x 700-900 y 809-899), 5 spots each -->
    <geom name="W1" class="table" pos="4.8 5.13 0.375" size="0.6 0.27 0.375"/>
    <geom name="W2" class="table" pos="9.924 4.2 0.375" size="0.27 0.6 0.375"/>
    <geom name="W3" class="table" pos="9.924 1.2 0.375" size="0.27 0.6 0.375"/>
    <geom name="W4" class="table" pos="4.8 0.276 0.375" size="0.6 0.27 0.375"/>
    <site name="spot_0" class="spot" pos="4.32 5.13 0.752"/>
    <site name="spot_1" class="spot" pos="4.56 5.13 0.752"/>
    <site name="spot_2" class="spot" pos="4.8 5.13 0.752"/>
    <site name="spot_3" class="spot" pos="5.04 5.13 0.752"/>
    <site name="spot_4" class="spot" pos="5.28 5.13 0.752"/>
    <site name="spot_5" class="spot" pos="9.924 4.68 0.752"/>
    <site name="spot_6" class="spot" pos="9.924 4.44 0.752"/>
    <site name="spot_7" class="spot" pos="9.924 4.2 0.752"/>
    <site name="spot_8" class="spot" pos="9.924 3.96 0.752"/>
    <site name="spot_9" class="spot" pos="9.924 3.72 0.752"/>
    <site name="spot_10" class="spot" pos="9.924 1.68 0.752"/>
    <site name="spot_11" class="spot" pos="9.924 1.44 0.752"/>
    <site name="spot_12" class="spot" pos="9.924 1.2 0.752"/>
    <site name="spot_13" class="spot" pos="9.924 0.96 0.752"/>
    <site name="spot_14" class="spot" pos="9.924 0.72 0.752"/>
    <site name="spot_15" class="spot" pos="4.32 0.276 0.752"/>
    <site name="spot_16" class="spot" pos="4.56 0.276 0.752"/>
    <site name="spot_17" class="spot" pos="4.8 0.276 0.752"/>
    <site name="spot_18" class="spot" pos="5.04 0.276 0.752"/>
    <site name="spot_19" class="spot" pos="5.28 0.276 0.752"/>

    <!-- stand points (z = 0, on the floor): T = home, W1..W4 = places -->
    <site name="h_stand_T" class="stand" pos="1.26 3.36 0"/>
    <site name="h_stand_W1" class="stand" pos="4.302 4.74 0"/>
    <site name="h_stand_W2" class="stand" pos="9.24 4.8 0"/>
    <site name="h_stand_W3" class="stand" pos="9.24 1.8 0"/>
    <site name="h_stand_W4" class="stand" pos="5.1 0.96 0"/>
    <site name="r_stand_T" class="stand" pos="1.26 2.4 0"/>
    <site name="r_stand_W1" class="stand" pos="5.094 4.74 0"/>
    <site name="r_stand_W2" class="stand" pos="9.24 4.002 0"/>
    <site name="r_stand_W3" class="stand" pos="9.24 0.9 0"/>
    <site name="r_stand_W4" class="stand" pos="4.302 0.96 0"/>

    <!-- the human: 70 kg, radius 0.25 m; qpos = world (x, y) -->
    <body name="human" pos="0 0 0">
      <joint name="h_x" type="slide" axis="1 0 0"/>
      <joint name="h_y" type="slide" axis="0 1 0"/>
      <geom name="h_body" type="capsule" fromto="0 0 0.3 0 0 1.45" size="0.25" mass="70" rgba="0.3 0.5 0.8 1"/>
      <site name="h_centre" pos="0 0 0"/>
    </body>

    <!-- the robot base: 113 kg, radius 0.3 m; qpos = world (x, y) -->
    <body name="robot" pos="0 0 0">
      <joint name="r_x" type="slide" axis="1 0 0"/>
      <joint name="r_y" type="slide" axis="0 1 0"/>
      <geom name="r_base" type="cylinder" pos="0 0 0.2" size="0.3 0.2" mass="90" rgba="0.85 0.85 0.85 1"/>
      <geom name="r_torso" type="box" pos="-0.08 0 0.8" size="0.12 0.15 0.4" mass="23" rgba="0.6 0.6 0.65 1"/>
      <site name="r_centre" pos="0 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- velocity servos on the planar joints, force = kv (ctrl - qvel). The 2022
         agents move at full speed from their first step (fixed pixel steps, no
         acceleration), so these servos are stiff: time constant mass / kv =
         0.05 s for both (human 70 / 1400, robot 113 / 2260), one default control
         period. A round trip then takes distance / speed within about 0.05 s
         (the room's 0.2 / 0.4 s servos would add 0.6 / 0.5 s), as the world's
         nominal times assume. ctrlrange, a per-axis bound: human 2.5 m/s, robot
         1.5 m/s (the 2022 robot's 250 px/s per axis); the trip controller caps
         the norm of the command at the agent's speed (nominal: human 1.2 m/s,
         robot 0.9 m/s). -->
    <velocity name="h_vx" joint="h_x" kv="1400" ctrlrange="-2.5 2.5"/>
    <velocity name="h_vy" joint="h_y" kv="1400" ctrlrange="-2.5 2.5"/>
    <velocity name="r_vx" joint="r_x" kv="2260" ctrlrange="-1.5 1.5"/>
    <velocity name="r_vy" joint="r_y" kv="2260" ctrlrange="-1.5 1.5"/>
  </actuator>

  <keyframe>
    <!-- both agents at their tables' stand points T -->
    <key name="home" qpos="1.26 3.36 1.26 2.4"/>
  </keyframe>
</mujoco>
