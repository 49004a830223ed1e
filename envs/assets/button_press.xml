<!-- hands: button-press. A housing with a red button facing the robot (-y); the button slides in
     along +y against a spring. The housing is a mocap body placed per env from the layout (the
     layout position is the housing's centre at button height); the button's rest position (its
     front face centre) is 11 cm in front of it and the hole target 4 cm further in. -->
<mujoco model="button-press">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <worldbody>
    <body name="buttonbox" mocap="true" pos="-0.1 0.875 0.115">
      <geom name="housing" type="box" pos="0 0 0" size="0.1 0.06 0.115" rgba="0.1 0.1 0.1 1"/>
      <geom name="faceplate" type="box" pos="0 -0.0605 -0.005" size="0.085 0.001 0.1"
            rgba="0.95 0.7 0.05 1" contype="0" conaffinity="0"/>
      <site name="hole" pos="0 -0.07 0" size="0.005"/>
      <body name="button" pos="0 -0.11 0">
        <joint name="button_slide" type="slide" axis="0 1 0" range="0 0.04" stiffness="60" damping="2"
               springref="0"/>
        <geom name="button_head" type="cylinder" fromto="0 0 0 0 0.012 0" size="0.024"
              rgba="0.8 0.05 0.05 1" friction="1 0.005 0.0001"/>
        <geom name="button_stem" type="cylinder" fromto="0 0.012 0 0 0.05 0" size="0.012"
              rgba="0.6 0.6 0.6 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
