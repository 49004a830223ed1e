<!-- hands: handle-press-side. A grey housing stands on the table with a red lever sticking out of
     its +x side towards the robot; the lever pivots about y on a spring and is pressed down until
     it rests on its stop. The housing is a mocap body placed per env (origin = its bottom centre);
     "grip" marks the lever's knob, "press_target" where the knob sits when pressed fully down. -->
<mujoco model="handle-press-side">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <worldbody>
    <body name="handlebase" mocap="true" pos="-0.25 0.6 0">
      <geom name="housing" type="box" pos="0 0 0.09" size="0.045 0.06 0.09" rgba="0.35 0.35 0.37 1"/>
      <geom name="foot" type="box" pos="0 0 0.005" size="0.07 0.08 0.005" rgba="0.25 0.25 0.27 1"/>
      <geom name="hub" type="cylinder" fromto="0.045 -0.03 0.14 0.06 -0.03 0.14" size="0.025"
            rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0"/>
      <!-- The knob sits 0.15 from the pivot; at the 0.6 rad stop it is 0.085 lower. -->
      <site name="press_target" pos="0.174 0 0.055" size="0.005" rgba="0 0 0 0"/>
      <body name="lever" pos="0.05 0 0.14">
        <joint name="lever_hinge" type="hinge" axis="0 1 0" range="0 0.6" stiffness="0.6"
               springref="-0.2" damping="0.3" armature="0.002"/>
        <geom name="lever_arm" type="capsule" fromto="0 0 0 0.15 0 0" size="0.013"
              rgba="0.8 0.05 0.05 1" density="400"/>
        <geom name="knob" type="capsule" fromto="0.15 -0.03 0 0.15 0.03 0" size="0.02"
              rgba="0.8 0.05 0.05 1" density="400" friction="1 0.005 0.0001"/>
        <site name="grip" pos="0.15 0 0" size="0.005"/>
      </body>
    </body>
  </worldbody>
</mujoco>
