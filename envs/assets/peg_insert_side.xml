<!-- hands: peg-insert-side. A green peg (peg.xml) lies on the table along x; a red box
     (peg_box.xml) stands to the left (-x) with a square hole in its +x face; insert the peg's head
     into the hole. Also the scene of the two rotation variants. -->
<mujoco model="peg-insert-side">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <include file="peg_box.xml"/>
  <include file="peg.xml"/>
</mujoco>
