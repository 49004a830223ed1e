<!-- hands: the box with a hole shared by the peg-insert-side tasks, as a mocap body (bottom
     centre at the body origin). Outer size 0.2 x 0.2 x 0.25; the hole is 0.07 x 0.07, centred at
     height 0.13, open on the +x face and 0.15 deep. Included by the peg task files. -->
<mujoco>
  <default>
    <default class="pegbox">
      <geom type="box" rgba="0.55 0.05 0.05 1" friction="0.6 0.005 0.0001"/>
    </default>
  </default>
  <worldbody>
    <body name="box" mocap="true" pos="-0.3 0.55 0" childclass="pegbox">
      <geom name="box_bottom" pos="0 0 0.0475" size="0.1 0.1 0.0475"/>
      <geom name="box_top" pos="0 0 0.2075" size="0.1 0.1 0.0425"/>
      <geom name="box_right" pos="0 -0.0675 0.13" size="0.1 0.0325 0.035"/>
      <geom name="box_left" pos="0 0.0675 0.13" size="0.1 0.0325 0.035"/>
      <geom name="box_back" pos="-0.075 0 0.13" size="0.025 0.035 0.035" rgba="0.2 0.02 0.02 1"/>
      <site name="hole" pos="0.03 0 0.13" size="0.008" rgba="0.2 0.9 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
