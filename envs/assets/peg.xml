<!-- hands: the loose peg of the peg-insert-side tasks (free joint), as the authors' fork
     (sawyer_peg_insertion_side.xml): a 0.24 x 0.03 x 0.03 m box lying along x with its head at the
     -x end, mass 0.1 kg and an inertia of 1e5 kg m^2 about every axis, so neither the fingers nor
     the box can turn or tilt it; it only translates. The layouts put its centre 2 cm above the table
     and it settles onto it (centre at 0.015). Sites: peg_head 2 cm inside the -x tip (the success
     test's point), peg_tail 2 cm inside the +x tip, peg_grasp (+0.03, 0, +0.01), the point the
     rewards and the expert reach for (the fork's pegGrasp).
     The explicit inertial needs inertiafromgeom="auto" (scene.xml says "true", which would ignore
     it); no other body of these scenes has an inertial element, so "auto" changes nothing else.
     peg_insert_side_rot_peg.xml sets "true" again after this file: there the gripper must turn the
     peg, so it gets the box's own inertia (mass 0.1 from the geom). -->
<mujoco>
  <compiler inertiafromgeom="auto"/>
  <worldbody>
    <body name="peg" pos="0.1 0.6 0.02">
      <joint name="peg_free" type="free" damping="0.005"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="100000 100000 100000"/>
      <geom name="peg_geom" type="box" size="0.12 0.015 0.015" mass="0.1" rgba="0.3 0.9 0.3 1"
            condim="3" friction="1 0.005 0.0001"/>
      <site name="peg_head" pos="-0.1 0 0" size="0.005" rgba="0.8 0 0 1"/>
      <site name="peg_tail" pos="0.1 0 0" size="0.005" rgba="0.8 0 0 1"/>
      <site name="peg_grasp" pos="0.03 0 0.01" size="0.005" rgba="0.8 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
