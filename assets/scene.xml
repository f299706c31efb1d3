<!-- kgrl's drawing scene: table, paper, lights, cameras. The Panda (MuJoCo Menagerie) and
     its spring-loaded pen are attached by robot/scene.py through MjSpec. Units: m, kg, s. -->
<mujoco model="kgrl drawing scene">
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72"
             width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="6 6" reflectance="0.05"/>
    <material name="wood" rgba="0.62 0.47 0.32 1"/>
    <!-- the paper's texture: one pixel per canvas unit (600 x 500); robot/render.py paints ink into it -->
    <texture name="paper" type="2d" builtin="flat" rgb1="1 1 1" width="600" height="500"/>
    <material name="paper" texture="paper" texrepeat="1 1" texuniform="false"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.6 1.6" dir="-0.3 0.4 -1" diffuse="0.6 0.6 0.6" castshadow="true"/>
    <light name="fill" pos="-0.4 0.6 1.4" dir="0.4 -0.4 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.75" material="floor" contype="0" conaffinity="0"/>
    <!-- table top surface at z = 0; the robot stands on it at the origin -->
    <body name="table" pos="0.35 0 -0.02">
      <geom name="table_top" type="box" size="0.6 0.5 0.02" material="wood" contype="0" conaffinity="0"/>
      <geom name="table_leg" type="box" size="0.05 0.05 0.355" pos="0 0 -0.375" material="wood" contype="0" conaffinity="0"/>
    </body>
    <!-- the paper: robot/scene.py sets its pose and size from the canvas mapping -->
    <body name="paper" pos="0.5 0 0">
      <geom name="paper_collision" type="box" size="0.15 0.125 0.0005" pos="0 0 0.0005"
            rgba="1 1 1 0" group="3" contype="2" conaffinity="2" priority="1"
            solref="0.004 1" solimp="0.95 0.99 0.0005" friction="0.3 0.005 0.0001"/>
      <geom name="paper_visual" type="plane" size="0.15 0.125 0.01" pos="0 0 0.00101"
            material="paper" contype="0" conaffinity="0"/>
    </body>
    <camera name="top" pos="0.5 0 0.75" xyaxes="1 0 0 0 1 0" fovy="30"/>
    <camera name="three_quarter" pos="0.98 -0.62 0.5" mode="targetbody" target="paper" fovy="45"/>
  </worldbody>
</mujoco>
