<!-- hands: a Sawyer-like 7-joint arm from primitives, its hand welded to the "mocap" body exactly
     as in Meta-World, and a two-finger gripper on position actuators (+1 closes, -1 opens).
     At qpos0 the arm stretches along +x and every body frame is aligned with the world, so the hand
     frame is world-aligned and the fingers point down (-z). Arm links are visual only (no contacts);
     the hand, fingers and pads collide. The tool centre point (midpoint of the fingertip sites)
     sits 2 cm below the hand body's origin. -->
<mujoco>
  <default>
    <default class="arm">
      <joint type="hinge" damping="2" armature="0.02" limited="true" stiffness="4"/>
      <geom type="capsule" contype="0" conaffinity="0" density="120" rgba="0.52 0.07 0.06 1"/>
    </default>
    <default class="finger">
      <joint type="slide" damping="6" armature="0.05" limited="true" range="0 0.058"/>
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
                    <body name="hand" pos="0 0 -0.2">
                      <!-- The wrist camera: track mode keeps this world orientation (the hand's at
                           qpos0, which is the world's) and follows the hand's position. Pose from
                           FACTS.md section 2, rolled upright like the third-person cameras. -->
                      <camera name="h" mode="track" pos="-0.05 -0.02 0.055" fovy="100"
                              xyaxes="0.9961 0.0406 -0.1344 0 0.96 0.29"/>
                      <geom name="wrist" type="cylinder" fromto="0 0 0.1 0 0 0.09" size="0.04"
                            rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0"/>
                      <geom name="palm" type="box" pos="0 0 0.075" size="0.025 0.07 0.015"
                            rgba="0.12 0.12 0.13 1" density="300"/>
                      <body name="rightclaw" pos="-0.02 -0.06 0.06" childclass="finger">
                        <joint name="r_close" axis="0 1 0"/>
                        <geom name="rightclaw_geom" pos="0 0 -0.045" size="0.009 0.005 0.045"
                              rgba="0.85 0.85 0.87 1"/>
                        <geom name="rightpad_geom" pos="0 0.008 -0.068" size="0.011 0.003 0.013"
                              rgba="0.0 0.85 0.85 1"/>
                        <geom name="righttip_geom" type="sphere" pos="0 0.004 -0.087" size="0.006"
                              rgba="0.85 0.05 0.05 1" contype="0" conaffinity="0"/>
                        <site name="right_fingertip" pos="0 0.011 -0.08" size="0.002"/>
                      </body>
                      <body name="leftclaw" pos="-0.02 0.06 0.06" childclass="finger">
                        <joint name="l_close" axis="0 -1 0"/>
                        <geom name="leftclaw_geom" pos="0 0 -0.045" size="0.009 0.005 0.045"
                              rgba="0.85 0.85 0.87 1"/>
                        <geom name="leftpad_geom" pos="0 -0.008 -0.068" size="0.011 0.003 0.013"
                              rgba="0.0 0.85 0.85 1"/>
                        <geom name="lefttip_geom" type="sphere" pos="0 -0.004 -0.087" size="0.006"
                              rgba="0.85 0.05 0.05 1" contype="0" conaffinity="0"/>
                        <site name="left_fingertip" pos="0 -0.011 -0.08" size="0.002"/>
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
    <body name="mocap" mocap="true" pos="1.17 0.12 0.117"/>
  </worldbody>
  <equality>
    <weld name="hand_weld" body1="mocap" body2="hand" solref="0.02 1"/>
  </equality>
  <actuator>
    <!-- Finger position servos: target q = 0.029 (1 + ctrl), so ctrl = -1 rests exactly on the open
         limit and +1 closes; kp = 700 N/m squeezes ~8 N when the pads meet. -->
    <general name="r_close" joint="r_close" ctrlrange="-1 1" gainprm="20.3" biastype="affine"
             biasprm="20.3 -700 0"/>
    <general name="l_close" joint="l_close" ctrlrange="-1 1" gainprm="20.3" biastype="affine"
             biasprm="20.3 -700 0"/>
  </actuator>
</mujoco>
