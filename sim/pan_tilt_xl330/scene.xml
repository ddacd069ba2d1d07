<!--
  The pan-tilt head in a small world: checker floor (1 m render grid: cheap), one directional light (no shadows,
  no reflections: cheap offscreen rendering), coloured posts and a checkerboard panel
  around the gimbal for the payload camera to look at, and an outside camera.
  The head's joint intersection point is 1.0 m above the floor at the world origin.
-->
<mujoco model="pan_tilt_xl330 scene">
  <include file="pan_tilt_xl330.xml"/>

  <statistic center="0 0 0.95" extent="0.8"/>

  <visual>
    <headlight diffuse="0.55 0.55 0.55" ambient="0.35 0.35 0.35" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="140" elevation="-20" offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.45 0.6 0.8" rgb2="0.05 0.08 0.12" width="64" height="384"/>
    <texture type="2d" name="ground" builtin="checker" mark="edge" rgb1="0.22 0.32 0.42" rgb2="0.12 0.2 0.28"
             markrgb="0.75 0.75 0.75" width="256" height="256"/>
    <material name="ground" texture="ground" texuniform="true" texrepeat="4 4" reflectance="0"/>
    <texture type="2d" name="board" builtin="checker" rgb1="0.95 0.95 0.95" rgb2="0.05 0.05 0.05" width="64" height="64"/>
    <material name="board" texture="board" texrepeat="4 3" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0.3 0.2 -1" directional="true" castshadow="false" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="6 6 1" material="ground" contype="0" conaffinity="0"/>

    <!-- a checkerboard straight ahead (+x), centred at the camera height -->
    <geom name="board" type="box" pos="2.0 0 1.0" size="0.01 0.6 0.45" material="board" contype="0" conaffinity="0"/>
    <geom name="board_post" type="cylinder" pos="2.02 0 0.28" size="0.02 0.28" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>

    <!-- coloured posts all around, with a ball on top at varied heights -->
    <geom name="post_red" type="cylinder" pos="1.73 1.0 0.6" size="0.05 0.6" rgba="0.85 0.15 0.15 1" contype="0" conaffinity="0"/>
    <geom name="ball_red" type="sphere" pos="1.73 1.0 1.28" size="0.09" rgba="0.85 0.15 0.15 1" contype="0" conaffinity="0"/>
    <geom name="post_green" type="cylinder" pos="1.73 -1.0 0.45" size="0.05 0.45" rgba="0.15 0.7 0.2 1" contype="0" conaffinity="0"/>
    <geom name="ball_green" type="sphere" pos="1.73 -1.0 0.98" size="0.09" rgba="0.15 0.7 0.2 1" contype="0" conaffinity="0"/>
    <geom name="post_blue" type="cylinder" pos="0 2.0 0.7" size="0.05 0.7" rgba="0.15 0.3 0.9 1" contype="0" conaffinity="0"/>
    <geom name="ball_blue" type="sphere" pos="0 2.0 1.48" size="0.09" rgba="0.15 0.3 0.9 1" contype="0" conaffinity="0"/>
    <geom name="post_yellow" type="cylinder" pos="0 -2.0 0.5" size="0.05 0.5" rgba="0.95 0.8 0.1 1" contype="0" conaffinity="0"/>
    <geom name="ball_yellow" type="sphere" pos="0 -2.0 1.08" size="0.09" rgba="0.95 0.8 0.1 1" contype="0" conaffinity="0"/>
    <geom name="post_magenta" type="cylinder" pos="-1.0 1.73 0.55" size="0.05 0.55" rgba="0.8 0.2 0.8 1" contype="0" conaffinity="0"/>
    <geom name="ball_magenta" type="sphere" pos="-1.0 1.73 1.18" size="0.09" rgba="0.8 0.2 0.8 1" contype="0" conaffinity="0"/>
    <geom name="post_cyan" type="cylinder" pos="-1.73 -1.0 0.65" size="0.05 0.65" rgba="0.1 0.8 0.85 1" contype="0" conaffinity="0"/>
    <geom name="ball_cyan" type="sphere" pos="-1.73 -1.0 1.38" size="0.09" rgba="0.1 0.8 0.85 1" contype="0" conaffinity="0"/>
    <geom name="post_white" type="cylinder" pos="-2.0 0 0.5" size="0.05 0.5" rgba="0.9 0.9 0.9 1" contype="0" conaffinity="0"/>
    <geom name="box_white" type="box" pos="-2.0 0 1.1" size="0.12 0.12 0.12" rgba="0.9 0.9 0.9 1" contype="0" conaffinity="0"/>
    <geom name="box_orange" type="box" pos="1.2 0.35 0.1" size="0.1 0.1 0.1" rgba="0.95 0.5 0.1 1" contype="0" conaffinity="0"/>

    <!-- outside view: front-right, a little above, always looking at the gimbal base -->
    <camera name="outside" pos="0.36 -0.26 1.1" mode="targetbody" target="base" fovy="50"/>
  </worldbody>
</mujoco>
