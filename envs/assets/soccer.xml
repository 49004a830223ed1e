<!-- hands: soccer. A black-and-white ball (loose, free joint) lies on the table in front of a goal;
     push the ball into the goal. The goal is a mocap body placed per env; its origin (the "goal"
     site, on the table) is the target point. Ball and goal collision geometry follow the authors'
     Meta-World fork (soccer_ball.xml, soccer_goal.xml's collision meshes; AUDIT-TASKS.md section 12):
     - ball: sphere r 0.026, 0.04 kg, condim 3, so it has sliding friction only and keeps rolling;
       the fork's soft contact (solimp 0.99 0.99 0.01, solref 0.01 1);
     - goal: interior 0.18 wide (x +-0.09), mouth 6.4 cm in front of the target point (-y, facing
       the robot), a solid back block from the target point backwards (the ball's centre stops one
       radius short of the target), walls 16.5 cm tall. The frame and net are visual only. -->
<mujoco model="soccer">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <default>
    <default class="soccer_col">
      <geom condim="3" solimp="0.99 0.99 0.01" solref="0.01 1" friction="1 0.005 0.0001"/>
    </default>
  </default>
  <asset>
    <texture name="ball_tex" type="cube" builtin="checker" rgb1="0.95 0.95 0.95" rgb2="0.05 0.05 0.05"
             width="64" height="64"/>
    <material name="ball" texture="ball_tex"/>
    <material name="goal_block" rgba="0.25 0.45 0.85 1"/>
    <material name="goal_wall" rgba="0.25 0.45 0.85 0.6"/>
  </asset>
  <worldbody>
    <body name="ball" pos="-0.1 0.65 0.03">
      <freejoint name="ball_free"/>
      <geom name="ball_geom" class="soccer_col" type="sphere" size="0.026" mass="0.04"
            material="ball"/>
    </body>
    <body name="goalbox" mocap="true" pos="-0.1 0.85 0">
      <site name="goal" pos="0 0 0" size="0.006" rgba="0 0 0 0"/>
      <!-- Back block: front face on the target point, 6 cm deep, as wide as the goal. -->
      <geom name="goal_back" class="soccer_col" type="box" pos="0 0.03 0.0825"
            size="0.1 0.03 0.0825" material="goal_block"/>
      <!-- Side walls from the mouth (y -0.064) to the back of the block. -->
      <geom name="goal_left" class="soccer_col" type="box" pos="-0.095 -0.002 0.0825"
            size="0.005 0.062 0.0825" material="goal_wall"/>
      <geom name="goal_right" class="soccer_col" type="box" pos="0.095 -0.002 0.0825"
            size="0.005 0.062 0.0825" material="goal_wall"/>
      <geom name="post_left" type="cylinder" fromto="-0.095 -0.064 0 -0.095 -0.064 0.165"
            size="0.006" rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="post_right" type="cylinder" fromto="0.095 -0.064 0 0.095 -0.064 0.165"
            size="0.006" rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="crossbar" type="cylinder" fromto="-0.095 -0.064 0.165 0.095 -0.064 0.165"
            size="0.006" rgba="1 1 1 1" contype="0" conaffinity="0"/>
      <geom name="net_top" type="box" pos="0 -0.002 0.165" size="0.1 0.062 0.002"
            rgba="0.25 0.45 0.85 0.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
