<!-- hands: the shared world of every task, in Meta-World's world frame.
     Robot base at the origin; table body at (0, 0.6, 0) with its top at z = 0 and a low wall around
     it; floor at z = -0.913. Cameras "3" and "3p" (the paper's 3 and 3') are fixed in the world; the
     wrist camera "h" lives on the hand (arm.xml). Written by this project from primitives. -->
<mujoco>
  <option timestep="0.0025" solver="Newton" iterations="50" cone="elliptic" tolerance="1e-10"/>
  <size njmax="600" nconmax="150"/>
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <statistic extent="2" center="0 0.5 0"/>
  <visual>
    <global offwidth="672" offheight="672"/>
    <!-- Coarser tessellation of round geoms: llvmpipe time is mostly vertex work (render/README.md). -->
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.55 0.55 0.55" specular="0.05 0.05 0.05"/>
    <!-- Near and far planes are fractions of the extent: 1 cm (the wrist camera sees fingertips
         5 cm away) to 12 m. -->
    <map znear="0.005" zfar="6"/>
  </visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.86 0.86 0.86" rgb2="0.74 0.74 0.76"
             width="128" height="128"/>
    <material name="floor" texture="floor_tex" texrepeat="6 6"/>
    <material name="wood" rgba="0.45 0.30 0.19 1" specular="0.2" shininess="0.3"/>
    <material name="wall" rgba="0.45 0.45 0.47 1"/>
    <material name="metal" rgba="0.3 0.3 0.32 1"/>
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0 0.6 2.5" dir="0 0 -1" diffuse="0.5 0.5 0.5"
           specular="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0.6 -0.913" size="3 3 0.1" material="floor"
          contype="0" conaffinity="0"/>

    <!-- The room's walls, so no view looks into the void. -->
    <geom name="room_back" type="box" pos="0 3 0.6" size="4 0.02 1.6" rgba="0.6 0.62 0.66 1"
          contype="0" conaffinity="0"/>
    <geom name="room_left" type="box" pos="-3 0 0.6" size="0.02 4 1.6" rgba="0.66 0.66 0.7 1"
          contype="0" conaffinity="0"/>
    <geom name="room_right" type="box" pos="3 0 0.6" size="0.02 4 1.6" rgba="0.66 0.66 0.7 1"
          contype="0" conaffinity="0"/>

    <!-- The table: top surface at z = 0, spanning x in [-0.7, 0.7], y in [0.15, 1.05]. -->
    <body name="table" pos="0 0.6 0">
      <geom name="table_top" type="box" pos="0 0 -0.02" size="0.7 0.45 0.02" material="wood"
            friction="1 0.005 0.0001"/>
      <geom name="wall_back" type="box" pos="0 0.46 0.025" size="0.72 0.01 0.025" material="wall"/>
      <geom name="wall_front" type="box" pos="0 -0.46 0.025" size="0.72 0.01 0.025" material="wall"/>
      <geom name="wall_left" type="box" pos="-0.71 0 0.025" size="0.01 0.45 0.025" material="wall"/>
      <geom name="wall_right" type="box" pos="0.71 0 0.025" size="0.01 0.45 0.025" material="wall"/>
      <geom type="box" pos="0 0 -0.46" size="0.66 0.41 0.42" material="wall" contype="0" conaffinity="0"
            rgba="0.62 0.62 0.64 1"/>
    </body>

    <!-- Third-person cameras. Poses from FACTS.md section 2, rolled upright (up = -up_authors), so
         our top-row-first pictures look like the reference views mirrored left to right. -->
    <camera name="3" mode="fixed" pos="1.3 -0.2 1.1" fovy="25"
            xyaxes="0.5490 0.8349 -0.0577 -0.38 0.31 0.87"/>
    <camera name="3p" mode="fixed" pos="-1.5 -0.4 1.1" fovy="25"
            xyaxes="0.6120 -0.7980 0.0170 0.42 0.34 0.84"/>
  </worldbody>
</mujoco>
