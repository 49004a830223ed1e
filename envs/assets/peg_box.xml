<!-- hands: the box with a hole shared by the peg-insert-side tasks, as a mocap body (bottom
     centre at the body origin). The geometry is the authors' collision geometry (peg_block.xml,
     there turned 90 degrees about z; written out here in the world's axes): a 0.2 tall block,
     0.192 deep in x, 0.2 wide in y, with a 6 x 6 cm square hole running right through it along x,
     centred at y 0 and height 0.13 (z 0.10 .. 0.16); the opening the peg enters faces +x at
     x = +0.096. The 3 x 3 cm peg has 1.5 cm of clearance on every side. The success target
     ("hole", box + (0.03, 0, 0.13)) lies 6.6 cm inside the opening; with the peg's head site 2 cm
     inside its tip, an aligned peg succeeds once its tip is 1.6 cm into the hole.
     The four collision_box sites are the corners of the fork's two reward prisms in front of the
     face, below and above the opening (PegTask::reward). -->
<mujoco>
  <default>
    <default class="pegbox">
      <geom type="box" rgba="0.55 0.05 0.05 1" condim="3" friction="1 0.005 0.0001"
            solimp="0.99 0.99 0.01" solref="0.01 1"/>
    </default>
  </default>
  <worldbody>
    <body name="box" mocap="true" pos="-0.3 0.6 0" childclass="pegbox">
      <geom name="box_bottom" pos="0 0 0.05" size="0.096 0.09 0.05"/>
      <geom name="box_right" pos="0 -0.06 0.13" size="0.096 0.03 0.03"/>
      <geom name="box_left" pos="0 0.06 0.13" size="0.096 0.03 0.03"/>
      <geom name="box_upper" pos="0 0 0.175" size="0.096 0.09 0.015"/>
      <geom name="box_top" pos="0 0 0.195" size="0.1 0.09 0.005"/>
      <geom name="box_side_right" pos="0 -0.095 0.1" size="0.1 0.005 0.1" rgba="0.45 0.04 0.04 1"/>
      <geom name="box_side_left" pos="0 0.095 0.1" size="0.1 0.005 0.1" rgba="0.45 0.04 0.04 1"/>
      <site name="hole" pos="0.03 0 0.13" size="0.008" rgba="0.2 0.9 0.2 1"/>
      <site name="hole_mouth" pos="0.096 0 0.13" size="0.002" rgba="0 0 0 0"/>
      <!-- Prism 1 (below the opening): value 0 at "zero", 1 at "one"; prism 2 above it. -->
      <site name="collision_box_1_zero" pos="0.11 0.1 0.01" size="0.001" rgba="0 0 0 0"/>
      <site name="collision_box_1_one" pos="0.15 -0.1 0.096" size="0.001" rgba="0 0 0 0"/>
      <site name="collision_box_2_zero" pos="0.11 0.1 0.16" size="0.001" rgba="0 0 0 0"/>
      <site name="collision_box_2_one" pos="0.17 -0.1 0.19" size="0.001" rgba="0 0 0 0"/>
    </body>
  </worldbody>
</mujoco>
