<!-- Small test scene for the renderer: a table plane, a few primitives, two fixed cameras.
     The red box sits high in front of camera "top_probe" so it lands in the top rows of its view. -->
<mujoco model="render_test">
  <compiler autolimits="true"/>
  <visual>
    <global offwidth="84" offheight="84"/>
    <quality offsamples="0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="64" height="64" rgb1=".55 .5 .45" rgb2=".45 .4 .35"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" diffuse=".8 .8 .8"/>
    <geom name="table" type="plane" size="1 1 .05" material="grid"/>
    <body name="arm" pos="0 0 .1">
      <joint name="slide_x" type="slide" axis="1 0 0" range="-.3 .3"/>
      <joint name="slide_y" type="slide" axis="0 1 0" range="-.3 .3"/>
      <joint name="hinge_z" type="hinge" axis="0 0 1"/>
      <geom name="base" type="box" size=".08 .08 .08" rgba=".2 .3 .8 1"/>
      <geom name="link" type="capsule" fromto="0 0 .08 .15 0 .3" size=".03" rgba=".7 .7 .7 1"/>
      <geom name="tip" type="sphere" pos=".15 0 .3" size=".05" rgba=".1 .8 .2 1"/>
    </body>
    <body name="puck" pos=".3 .2 .03">
      <freejoint/>
      <geom type="cylinder" size=".05 .03" rgba=".9 .6 .1 1"/>
    </body>
    <geom name="red" type="box" pos="0 -1.2 1.22" size=".1 .02 .1" rgba="1 0 0 1"/>
    <camera name="front" pos="0 -1.2 .6" xyaxes="1 0 0 0 .45 .9"/>
    <camera name="top_probe" pos="0 -2 1" xyaxes="1 0 0 0 0 1" fovy="45"/>
  </worldbody>
</mujoco>
