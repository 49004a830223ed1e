<!-- hands: the loose peg of the peg-insert-side tasks (free joint), lying along x with its head at
     the -x end. Its body origin is 2 cm above the table (the layouts' z); the 5 cm tall cross-section
     rises above it so the pads find a grip from the hand box's lowest z. -->
<mujoco>
  <worldbody>
    <body name="peg" pos="0.1 0.6 0.02">
      <freejoint name="peg_free"/>
      <geom name="peg_geom" type="box" pos="0 0 0.005" size="0.1 0.02 0.025" rgba="0.3 0.9 0.3 1"
            density="300" condim="4" friction="1 0.02 0.0005"/>
      <site name="peg_head" pos="-0.1 0 0.005" size="0.004"/>
      <site name="peg_tail" pos="0.1 0 0.005" size="0.004"/>
    </body>
  </worldbody>
</mujoco>
