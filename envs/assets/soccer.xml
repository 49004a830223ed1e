<!-- hands: soccer. A black-and-white ball (loose, free joint) lies on the table in front of a goal
     with a net; push the ball into the goal. The goal is a mocap body placed per env; its origin
     (the "goal" site, on the table in the middle of the goal) is the target. The goal's mouth faces
     the robot (-y); only the net's back and side walls collide, so the hand can follow the ball
     into the mouth. -->
<mujoco model="soccer">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <asset>
    <texture name="ball_tex" type="cube" builtin="checker" rgb1="0.95 0.95 0.95" rgb2="0.05 0.05 0.05"
             width="64" height="64"/>
    <material name="ball" texture="ball_tex"/>
  </asset>
  <worldbody>
    <body name="ball" pos="-0.1 0.65 0.03">
      <freejoint name="ball_free"/>
      <geom name="ball_geom" type="sphere" size="0.03" material="ball" density="200" condim="6"
            friction="0.8 0.005 0.002"/>
    </body>
    <body name="goalbox" mocap="true" pos="-0.1 0.85 0">
      <site name="goal" pos="0 0 0" size="0.006" rgba="0 0 0 0"/>
      <geom name="net_back" type="box" pos="0 0.06 0.05" size="0.11 0.004 0.05"
            rgba="0.25 0.45 0.85 0.6"/>
      <geom name="net_left" type="box" pos="-0.11 0.01 0.05" size="0.004 0.05 0.05"
            rgba="0.25 0.45 0.85 0.6"/>
      <geom name="net_right" type="box" pos="0.11 0.01 0.05" size="0.004 0.05 0.05"
            rgba="0.25 0.45 0.85 0.6"/>
      <geom name="post_left" type="cylinder" fromto="-0.11 -0.04 0 -0.11 -0.04 0.1" size="0.006"
            rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="post_right" type="cylinder" fromto="0.11 -0.04 0 0.11 -0.04 0.1" size="0.006"
            rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="crossbar" type="cylinder" fromto="-0.11 -0.04 0.1 0.11 -0.04 0.1" size="0.006"
            rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="net_top" type="box" pos="0 0.01 0.1" size="0.11 0.05 0.002"
            rgba="0.25 0.45 0.85 0.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
