<!-- hands: peg-insert-side-hard. The peg and box of peg-insert-side (peg_insert_side.xml), with
     the box far to the left and the peg far in front of or behind the hand. -->
<mujoco model="peg-insert-side-hard">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <include file="peg_box.xml"/>
  <include file="peg.xml"/>
</mujoco>
