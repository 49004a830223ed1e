<!-- hands: reach-hard. A green goal sphere (radius 0.03, visual only) hovers 5 cm above the table,
     either far left or far right of the hand; the hand moves in the plane z = 0.05 only. The goal
     is a mocap body placed per env from the layout. -->
<mujoco model="reach-hard">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <worldbody>
    <body name="goal" mocap="true" pos="-0.2 0.85 0.05">
      <geom name="goal_sphere" type="sphere" size="0.03" rgba="0.1 0.85 0.1 1" contype="0"
            conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
