<!-- hands: peg-insert-side. A green peg (peg.xml) lies on the table along x; a red box
     (peg_box.xml) stands to the left (-x) with a square hole in its +x face; insert the peg's head
     into the hole. Also the scene of peg-insert-side-rot-gripper (rot-peg has its own file, whose
     peg can be turned). -->
<mujoco model="peg-insert-side">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <include file="peg_box.xml"/>
  <include file="peg.xml"/>
</mujoco>
