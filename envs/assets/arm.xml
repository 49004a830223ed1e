<!-- hands: a Sawyer-like 7-joint arm from primitives, its hand welded to the "mocap" body exactly
     as in Meta-World, and a two-finger gripper (+1 closes, -1 opens).
     At qpos0 the arm stretches along +x and every body frame is aligned with the world, so the hand
     frame is world-aligned and the fingers point down (-z). Arm links are visual only (no contacts);
     the hand, fingers and pads collide. As in the authors' scene (xyz_base.xml), the tool centre
     point (midpoint of the fingertip sites) sits 4.5 cm straight below the hand body's origin, and
     the fingertip sites are 10 cm apart open and 3 cm apart at the closing stop (opening 1.0 and
     0.30); the pads' inner faces are 6 mm inside the sites (8.8 cm apart open, 1.8 cm closed), so
     anything 2 cm or wider is squeezed before the stop. -->
<mujoco>
  <default>
    <default class="arm">
      <joint type="hinge" damping="2" armature="0.02" limited="true" stiffness="4"/>
      <geom type="capsule" contype="0" conaffinity="0" density="120" rgba="0.52 0.07 0.06 1"/>
    </default>
    <!-- The reference fingers: armature 100 kg and damping 1000 N s/m on a 4 cm (3 cm) slide, driven
         by kp = 400 N/m towards ctrl in metres (far beyond the stroke), i.e. a ~400 N force that
         saturates for any ctrl above ~0.2 and latches at ctrl = 0 (the pull back, 400 q, is at most
         14 N). Closing from open takes ~15 env steps, whatever the ctrl above ~0.3. Our stroke is
         3.5 cm per finger, symmetric (the reference's is 4 + 3 cm, the same 7 cm in all). -->
    <default class="finger">
      <joint type="slide" damping="1000" armature="100" limited="true" range="0 0.035"
             solreflimit="0.005 1" solimplimit="0.95 0.99 0.001"/>
      <geom type="box" density="400" condim="4" friction="1.5 0.02 0.0005" solimp="0.95 0.99 0.001"
            solref="0.004 1"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom type="cylinder" fromto="0 0 -0.913 0 0 -0.02" size="0.1" rgba="0.15 0.15 0.16 1"
            contype="0" conaffinity="0"/>
      <geom type="cylinder" fromto="0 0 -0.02 0 0 0.1" size="0.09" rgba="0.52 0.07 0.06 1"
            contype="0" conaffinity="0"/>
      <body name="right_l0" pos="0 0 0.1" childclass="arm">
        <joint name="right_j0" axis="0 0 1" range="-3.05 3.05" springref="1.75"/>
        <geom fromto="0 0 0 0 0 0.2" size="0.075"/>
        <body name="right_l1" pos="0 0 0.217">
          <joint name="right_j1" axis="0 1 0" range="-3.0 1.2" springref="-0.8"/>
          <geom fromto="0 -0.02 0 0 0.13 0" size="0.075"/>
          <body name="right_l2" pos="0 0.12 0">
            <joint name="right_j2" axis="1 0 0" range="-3.05 3.05" springref="0"/>
            <geom fromto="0.03 0 0 0.55 0 0" size="0.062"/>
            <geom type="cylinder" fromto="0.25 0 0 0.27 0 0" size="0.064" rgba="0.1 0.1 0.1 1"/>
            <body name="right_l3" pos="0.55 0 0">
              <joint name="right_j3" axis="0 1 0" range="-2.9 2.9" springref="1.95"/>
              <geom type="sphere" size="0.066"/>
              <geom fromto="0 0 0 0.5 0 0" size="0.052"/>
              <body name="right_l4" pos="0.5 0 0">
                <joint name="right_j4" axis="1 0 0" range="-3.05 3.05" springref="0"/>
                <geom type="sphere" size="0.052"/>
                <body name="right_l5" pos="0 0 0">
                  <joint name="right_j5" axis="0 1 0" range="-2.9 2.9" springref="-1.15"/>
                  <geom fromto="0 0 0 0.12 0 0" size="0.045"/>
                  <body name="right_l6" pos="0.12 0 0">
                    <joint name="right_j6" axis="0 0 1" range="-3.05 3.05" springref="0"/>
                    <geom type="cylinder" fromto="0 0 0.02 0 0 -0.1" size="0.042" rgba="0.1 0.1 0.1 1"/>
                    <body name="hand" pos="0 0 -0.175">
                      <!-- The wrist camera: track mode keeps this world orientation (the hand's at
                           qpos0, which is the world's) and follows the hand's position. Pose from
                           FACTS.md section 2, rolled upright like the third-person cameras. -->
                      <camera name="h" mode="track" pos="-0.05 -0.02 0.055" fovy="100"
                              xyaxes="0.9961 0.0406 -0.1344 0 0.96 0.29"/>
                      <!-- The rotation variants' wrist camera (the authors' rotate_gripper branch:
                           mode fixed, pos (-0.05, 0, -0.05), euler (0, -1.4, 3.14159), fovy 115 in
                           their hand frame, whose x axis points down and z along world +x). Here
                           in our hand frame, rolled upright: 5 cm behind and 5 cm above the hand,
                           looking down (forward (-0.17, 0, -0.985)), turning with the hand's yaw.
                           load_model() makes it "h" for the 5-D (yaw) tasks. -->
                      <camera name="h_turning" mode="fixed" pos="-0.05 0 0.05" fovy="115"
                              xyaxes="0.9854 0 -0.1700 0 1 0"/>
                      <geom name="wrist" type="cylinder" fromto="0 0 0.075 0 0 0.065" size="0.04"
                            rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0"/>
                      <geom name="palm" type="box" pos="0 0 0.057" size="0.025 0.065 0.012"
                            rgba="0.12 0.12 0.13 1" density="300"/>
                      <!-- Each claw body's origin is on its fingertip site's vertical line; the claw
                           spans z 0.045 .. -0.047 and the pad its lowest 3.2 cm, inner face 6 mm
                           inside the site. -->
                      <body name="rightclaw" pos="0 -0.05 0" childclass="finger">
                        <joint name="r_close" axis="0 1 0"/>
                        <geom name="rightclaw_geom" pos="0 0 -0.001" size="0.01 0.003 0.046"
                              rgba="0.85 0.85 0.87 1"/>
                        <geom name="rightpad_geom" pos="0 0.003 -0.031" size="0.012 0.003 0.016"
                              rgba="0.0 0.85 0.85 1"/>
                        <geom name="righttip_geom" type="sphere" pos="0 0.003 -0.047" size="0.005"
                              rgba="0.85 0.05 0.05 1" contype="0" conaffinity="0"/>
                        <site name="right_fingertip" pos="0 0 -0.045" size="0.002"/>
                      </body>
                      <body name="leftclaw" pos="0 0.05 0" childclass="finger">
                        <joint name="l_close" axis="0 -1 0"/>
                        <geom name="leftclaw_geom" pos="0 0 -0.001" size="0.01 0.003 0.046"
                              rgba="0.85 0.85 0.87 1"/>
                        <geom name="leftpad_geom" pos="0 -0.003 -0.031" size="0.012 0.003 0.016"
                              rgba="0.0 0.85 0.85 1"/>
                        <geom name="lefttip_geom" type="sphere" pos="0 -0.003 -0.047" size="0.005"
                              rgba="0.85 0.05 0.05 1" contype="0" conaffinity="0"/>
                        <site name="left_fingertip" pos="0 0 -0.045" size="0.002"/>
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
    <!-- The end-effector target. It starts at the hand's qpos0 pose so the weld holds there. -->
    <body name="mocap" mocap="true" pos="1.17 0.12 0.142"/>
  </worldbody>
  <equality>
    <weld name="hand_weld" body1="mocap" body2="hand" solref="0.02 1"/>
  </equality>
  <actuator>
    <!-- Position servos to ctrl in metres (the reference's kp = 400 on ctrl in [-1, 1]): force
         400 (ctrl - q), so +1 squeezes ~390 N, -1 holds open with ~400 N, 0 latches. -->
    <general name="r_close" joint="r_close" ctrlrange="-1 1" gainprm="400" biastype="affine"
             biasprm="0 -400 0"/>
    <general name="l_close" joint="l_close" ctrlrange="-1 1" gainprm="400" biastype="affine"
             biasprm="0 -400 0"/>
  </actuator>
</mujoco>
