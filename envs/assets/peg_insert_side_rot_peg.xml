<!-- hands: peg-insert-side-rot-peg (the paper's Appendix D, variant b). The scene of
     peg-insert-side, except that the peg can be turned: the gripper has to rotate the peg, which
     starts turned 90 degrees, before it can insert it. The authors' released peg (inertia 1e5 about
     every axis, peg.xml) cannot be re-oriented by any grip, and no public code shows the peg they
     used for this variant, so here the peg's inertia comes from its geometry (a 0.1 kg box of
     0.24 x 0.03 x 0.03 m: about 5e-4 kg m^2 in yaw). The compiler line after peg.xml restores
     inertiafromgeom="true", which ignores the peg's explicit inertial. -->
<mujoco model="peg-insert-side-rot-peg">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <include file="peg_box.xml"/>
  <include file="peg.xml"/>
  <compiler inertiafromgeom="true"/>
</mujoco>
