<!-- hands: the cube-grasping suite (Hsu, Kim et al. 2022, Section 3 and Appendix A; facts in
     ../shared/docs/CUBE.md). Written by this project from primitives, in the authors' PyBullet world
     frame: a Franka-Panda-like 7-joint arm with its base at (0, 0.3, 0), a 1.5 x 1.0 m table whose top
     is at z = 0.025 (+ the env's table-height shift), a 5 cm 1 kg cube and three distractor cubes.

     Control is a mocap weld on the grasp point (envs/tasks/cube_grasp.cpp): the "hand" body's
     origin IS the grasp point between the fingertips, so the mocap target is the end-effector
     position of the authors' IK. Names follow arm.xml (hand, mocap, right_j0..6, r_close, l_close,
     rightpad_geom, ...) so that envs::Robot binds this arm too.

     At qpos0 the arm stands up along +z with its elbow and wrist offsets along +x (the Panda's
     zero pose: joints 1/2 at 0.333, 3 at 0.649, 4 at +0.0825, 5/6 at 1.033, 7 at +0.088, flange
     0.107 below joint 7, grasp point 0.105 below the flange); every body frame is world-aligned and
     the fingers slide along +-y. The task's mocap yaw of -pi/2 turns the hand so the fingers open
     along world x and the arm reaches towards -y, as the authors' joint-1 rest angle of -pi/2 does.
     The joint springs' references are the authors' IK solution for the fixed EE init (0, -0.1, 0.2)
     (CUBE.md section 1), which keeps the redundant arm in the Panda's elbow-up posture. -->
<mujoco model="cube-grasp">
  <option timestep="0.005" solver="Newton" iterations="50" cone="elliptic" tolerance="1e-10"
          gravity="0 0 -9.8"/>
  <size njmax="500" nconmax="100" nuserdata="5"/>
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <statistic extent="1.5" center="0 -0.2 0.2"/>
  <visual>
    <global offwidth="672" offheight="672"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <!-- The TinyRenderer the authors' images came from (CUBE.md section 3): ambient 0.6, one
         directional light of diffuse 0.35 and specular 0.05 from normalize(-50, 30, 100). -->
    <headlight ambient="0.6 0.6 0.6" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.005" zfar="8"/>
  </visual>
  <default>
    <default class="link">
      <joint type="hinge" damping="3" armature="0.05" limited="true" stiffness="6"/>
      <geom type="capsule" contype="0" conaffinity="0" density="120" rgba="0.93 0.93 0.93 1"/>
    </default>
    <default class="finger">
      <joint type="slide" damping="40" armature="0.2" limited="true" range="0 0.04"/>
      <geom type="box" density="1000" condim="4" friction="1 0.1 0.0001" rgba="0.25 0.25 0.27 1"
            solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </default>
    <default class="cube">
      <geom type="box" size="0.025 0.025 0.025" mass="1" friction="1 0.005 0.0001" condim="4"
            solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </default>
  </default>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.55 0.56 0.58" rgb2="0.50 0.51 0.53"
             width="64" height="64"/>
    <material name="floor" texture="floor_tex" texrepeat="8 8"/>
    <!-- The cube's tint (170, 100, 30)/255 on the authors' grey grunge texture (mean 90/255). -->
    <texture name="cube_tex" type="2d" builtin="flat" mark="random" random="0.35" rgb1="0.26 0.15 0.05"
             rgb2="0.12 0.07 0.02" markrgb="0.14 0.08 0.025" width="32" height="32"/>
    <material name="cube" texture="cube_tex"/>
    <!-- Table textures: one slot for the default wood and 25 for the texture shift (5 train, 20
         held-out). Their pixels are made by the task (envs/tasks/cube_textures.cpp) when the model
         is loaded; these builtins only reserve the space. -->
    <texture name="table_tex0" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex1" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex2" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex3" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex4" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex5" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex6" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex7" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex8" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex9" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex10" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex11" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex12" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex13" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex14" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex15" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex16" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex17" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex18" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex19" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex20" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex21" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex22" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex23" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex24" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <texture name="table_tex25" type="2d" builtin="flat" rgb1="0.83 0.73 0.60" width="128" height="128"/>
    <material name="table" texture="table_tex0"/>
    <material name="leg" rgba="0.60 0.50 0.40 1"/>
  </asset>
  <!-- The renderer's level of detail must not draw this floor as one cell (render/lod.cpp): that
       changed the hand camera's images (PSNR 46.8 dB against full detail). -->
  <custom>
    <numeric name="hands_flat_planes" data="0"/>
  </custom>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 3" dir="0.4256 -0.2554 -0.8513" diffuse="0.35 0.35 0.35"
           specular="0.05 0.05 0.05" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 -0.3 -0.72" size="3 3 0.1" material="floor"/>
    <!-- A back wall behind the robot, so the third-person view does not look into the void. -->
    <geom name="back_wall" type="box" pos="0 1.3 0.5" size="3 0.02 1.3" rgba="0.42 0.43 0.46 1"
          contype="0" conaffinity="0"/>

    <!-- The table: a mocap body placed per env at (0, -0.3, -0.6 + z_shift), pybullet_data's
         table.urdf: top box 1.5 x 1.0 x 0.05 centred 0.6 up (surface at 0.625), four visual legs. -->
    <body name="table" mocap="true" pos="0 -0.3 -0.6">
      <geom name="table_top" type="box" pos="0 0 0.6" size="0.75 0.5 0.025" material="table"
            friction="1 0.005 0.0001"/>
      <geom name="leg0" type="box" pos="0.65 0.4 0.29" size="0.05 0.05 0.29" material="leg" contype="0" conaffinity="0"/>
      <geom name="leg1" type="box" pos="-0.65 0.4 0.29" size="0.05 0.05 0.29" material="leg" contype="0" conaffinity="0"/>
      <geom name="leg2" type="box" pos="0.65 -0.4 0.29" size="0.05 0.05 0.29" material="leg" contype="0" conaffinity="0"/>
      <geom name="leg3" type="box" pos="-0.65 -0.4 0.29" size="0.05 0.05 0.29" material="leg" contype="0" conaffinity="0"/>
    </body>

    <body name="cube" pos="0 -0.3 0.05">
      <freejoint name="cube"/>
      <geom name="cube" class="cube" material="cube"/>
    </body>
    <!-- Distractors: copies of the cube with plain colours set per env (the task draws the
         colours; unused ones are parked on the floor out of view and not drawn). -->
    <body name="distractor0" pos="1.0 -3 -0.695">
      <freejoint name="distractor0"/>
      <geom name="distractor0" class="cube" rgba="1 0 0 1"/>
    </body>
    <body name="distractor1" pos="1.2 -3 -0.695">
      <freejoint name="distractor1"/>
      <geom name="distractor1" class="cube" rgba="0 1 0 1"/>
    </body>
    <body name="distractor2" pos="1.4 -3 -0.695">
      <freejoint name="distractor2"/>
      <geom name="distractor2" class="cube" rgba="0 0 1 1"/>
    </body>

    <!-- The Panda-like arm. Link capsules are visual only; the hand and fingers collide. -->
    <body name="base" pos="0 0.3 0">
      <geom type="cylinder" fromto="0 0 -0.72 0 0 -0.02" size="0.08" rgba="0.2 0.2 0.22 1"
            contype="0" conaffinity="0"/>
      <geom type="cylinder" fromto="0 0 -0.02 0 0 0.14" size="0.075" rgba="0.93 0.93 0.93 1"
            contype="0" conaffinity="0"/>
      <body name="link1" pos="0 0 0.333" childclass="link">
        <joint name="right_j0" axis="0 0 1" range="-2.8973 2.8973" springref="-1.5708"/>
        <geom fromto="0 0 -0.19 0 0 0" size="0.06"/>
        <body name="link2" pos="0 0 0">
          <joint name="right_j1" axis="0 1 0" range="-1.7628 1.7628" springref="-0.2333"/>
          <geom type="cylinder" fromto="0 -0.065 0 0 0.065 0" size="0.06" rgba="0.2 0.2 0.22 1"/>
          <geom fromto="0 0 0 0 0 0.2" size="0.06"/>
          <body name="link3" pos="0 0 0.316">
            <joint name="right_j2" axis="0 0 1" range="-2.8973 2.8973" springref="0"/>
            <geom fromto="0 0 -0.12 0 0 0" size="0.055"/>
            <geom fromto="0 0 0 0.0825 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0">
              <joint name="right_j3" axis="0 -1 0" range="-3.0718 -0.0698" springref="-2.6927"/>
              <geom type="cylinder" fromto="0 -0.06 0 0 0.06 0" size="0.055" rgba="0.2 0.2 0.22 1"/>
              <geom fromto="0 0 0 -0.0825 0 0.1" size="0.05"/>
              <body name="link5" pos="-0.0825 0 0.384">
                <joint name="right_j4" axis="0 0 1" range="-2.8973 2.8973" springref="0"/>
                <geom fromto="0 0 -0.28 0 0 0" size="0.05"/>
                <body name="link6" pos="0 0 0">
                  <joint name="right_j5" axis="0 -1 0" range="-0.0175 3.7525" springref="2.4587"/>
                  <geom type="cylinder" fromto="0 -0.055 0 0 0.055 0" size="0.05" rgba="0.2 0.2 0.22 1"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0">
                    <joint name="right_j6" axis="0 0 -1" range="-2.8973 2.8973" springref="0"/>
                    <geom type="cylinder" fromto="0 0 0.03 0 0 -0.107" size="0.045"/>
                    <!-- The hand; its origin is the grasp point (the authors' panda_grasptarget),
                         0.105 below the flange. -->
                    <body name="hand" pos="0 0 -0.212">
                      <!-- The hand camera (CUBE.md section 3): 15 cm behind (world +y after the
                           -pi/2 yaw, i.e. hand -x) and 8 cm above the grasp point, looking at
                           10 cm below it, up = world -y; fovy 60. -->
                      <camera name="h" mode="fixed" pos="-0.15 0 0.08" fovy="60"
                              xyaxes="0 -1 0 0.7682 0 0.6402"/>
                      <geom name="wrist" type="cylinder" fromto="0 0 0.105 0 0 0.075" size="0.04"
                            rgba="0.93 0.93 0.93 1" contype="0" conaffinity="0"/>
                      <geom name="palm" type="box" pos="0 0 0.0585" size="0.025 0.1 0.0165"
                            rgba="0.93 0.93 0.93 1" density="500"/>
                      <!-- Fingers: q in [0, 0.04] each, width = q_r + q_l in [0, 0.08]. A finger's
                           inner face is at y = -+q, its pad spans 1.2 cm below to 3 cm above the
                           grasp point. -->
                      <body name="rightclaw" pos="0 0 0" childclass="finger">
                        <joint name="r_close" axis="0 -1 0"/>
                        <geom name="rightpad_geom" pos="0 -0.008 0.0155" size="0.011 0.008 0.0275"/>
                        <site name="right_fingertip" pos="0 0 0" size="0.002"/>
                      </body>
                      <body name="leftclaw" pos="0 0 0" childclass="finger">
                        <joint name="l_close" axis="0 1 0"/>
                        <geom name="leftpad_geom" pos="0 0.008 0.0155" size="0.011 0.008 0.0275"/>
                        <site name="left_fingertip" pos="0 0 0" size="0.002"/>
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
    <!-- The end-effector target, at the grasp point's qpos0 pose (so the weld holds there). -->
    <body name="mocap" mocap="true" pos="0.088 0.3 0.821"/>

    <!-- The third-person camera, fixed in the world (CUBE.md section 3; ignores the table shift). -->
    <camera name="3" mode="fixed" pos="0.2994 -0.5848 0.4473" fovy="60"
            xyaxes="0.8192 0.5736 0 -0.3039 0.4341 0.8480"/>
  </worldbody>
  <equality>
    <weld name="hand_weld" body1="mocap" body2="hand" solref="0.01 1"/>
  </equality>
  <actuator>
    <!-- Finger position servos to ctrl in metres; the task sets ctrl = (width + 0.05 a) / 2. -->
    <position name="r_close" joint="r_close" kp="5000" ctrlrange="0 0.04" forcerange="-150 150"/>
    <position name="l_close" joint="l_close" kp="5000" ctrlrange="0 0.04" forcerange="-150 150"/>
  </actuator>
</mujoco>
