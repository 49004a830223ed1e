<!-- hands: handle-press-side. A grey housing stands on the table with a red handle sticking out of
     its +x side towards the robot; the handle slides vertically and is pressed down. The housing is
     a mocap body placed per env (origin = its bottom centre). Mechanism as the authors' Meta-World
     fork (handle_press.xml with the sideways housing rotated to face +x; AUDIT-TASKS.md section 12):
     a vertical slider with 0.1 of travel, damping 30, no spring (the handle stays where it is
     pushed), two 1 g collision geoms (lever bar, grip bar across y). "grip" is the fork's
     handleStart, the top of the grip bar, at housing + (0.216, 0, 0.172) with the slider at 0
     (0.171 at reset, where the fork sets it to -0.001); "press_target" (the fork's goalPress) sits
     at z 0.075, 0.003 above where the grip's top is at the slider's lower limit. -->
<mujoco model="handle-press-side">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <default>
    <default class="handle_col">
      <geom condim="3" solimp="0.99 0.99 0.01" solref="0.01 1"/>
    </default>
  </default>
  <worldbody>
    <body name="handlebase" mocap="true" pos="-0.25 0.6 0">
      <geom name="housing" class="handle_col" type="box" pos="-0.01 0 0.13" size="0.055 0.08 0.13"
            rgba="0.35 0.35 0.37 1"/>
      <geom name="foot" class="handle_col" type="box" pos="0.082 0 0.014" size="0.028 0.035 0.014"
            rgba="0.25 0.25 0.27 1"/>
      <geom name="slot" type="box" pos="0.0455 0 0.1" size="0.001 0.034 0.065" rgba="0.1 0.1 0.1 1"
            contype="0" conaffinity="0"/>
      <site name="press_target" pos="0.216 0 0.075" size="0.005" rgba="0 0 0 0"/>
      <body name="handle" pos="0.05 0 0.15">
        <joint name="handle_slide" type="slide" axis="0 0 1" range="-0.1 0" damping="30"
               armature="0.001"/>
        <geom name="lever" class="handle_col" type="box" pos="0.081 0 0" size="0.075 0.032 0.011"
              mass="0.001" rgba="0.15 0.15 0.15 1"/>
        <geom name="knob" class="handle_col" type="cylinder" fromto="0.166 -0.07 0 0.166 0.07 0"
              size="0.022" mass="0.001" rgba="0.8 0.05 0.05 1"/>
        <site name="grip" pos="0.166 0 0.022" size="0.005"/>
      </body>
    </body>
  </worldbody>
</mujoco>
