<!-- hands: button-press. A housing with a red button facing the robot (-y); the button slides in
     along +y. The housing is a mocap body placed per env; the layout position is the housing's
     origin, as the fork's "box" body. Geometry and mechanics are the authors' Meta-World fork's
     (buttonbox.xml, sawyer_button_press.xml; AUDIT-TASKS.md section 9), in the housing's frame:
     - the housing's collision is a frame of four boxes around a 5.2 x 4.8 cm hole, front face at
       y -0.09; the button's head (r 0.043) faces the robot at y -0.194, rod through the hole;
     - "button_start" (-0.1935) is the face at rest, "hole" (-0.10) the press target; the reward's
       and success's button point is "button_face", 0.193 in front of the button body's origin
       (the fork's button com + (0, -0.193, 0)), so success (within 0.02 of the hole) needs 0.073
       of travel;
     - slide joint limited to 0.06 of travel (MuJoCo's default soft limit), spring 0.5 N/m with its
       reference 0.5 m outwards (a ~0.25 N preload against the rest stop), damping 1,
       armature 0.001, mass 0.01 (on the geoms: the scene computes inertia from geoms). Success needs the push to overdrive the soft limit; the head
       meets the housing at 0.082. -->
<mujoco model="button-press">
  <include file="scene.xml"/>
  <include file="arm.xml"/>
  <default>
    <default class="button_col">
      <geom condim="3" solimp="0.99 0.99 0.01" solref="0.01 1"/>
    </default>
  </default>
  <worldbody>
    <body name="buttonbox" mocap="true" pos="-0.1 0.875 0.115">
      <geom name="housing_top" class="button_col" type="box" pos="0 0.012 0.072"
            size="0.12 0.102 0.048" rgba="0.1 0.1 0.1 1"/>
      <geom name="housing_bottom" class="button_col" type="box" pos="0 0.012 -0.072"
            size="0.12 0.102 0.048" rgba="0.1 0.1 0.1 1"/>
      <geom name="housing_left" class="button_col" type="box" pos="-0.073 0.012 0"
            size="0.047 0.102 0.024" rgba="0.1 0.1 0.1 1"/>
      <geom name="housing_right" class="button_col" type="box" pos="0.073 0.012 0"
            size="0.047 0.102 0.024" rgba="0.1 0.1 0.1 1"/>
      <geom name="faceplate" type="box" pos="0 -0.0905 0" size="0.1 0.001 0.1"
            rgba="0.95 0.7 0.05 1" contype="0" conaffinity="0"/>
      <site name="button_start" pos="0 -0.1935 0" size="0.005" rgba="0 0 0 0"/>
      <site name="hole" pos="0 -0.1 0" size="0.005" rgba="0 0 0 0"/>
      <body name="button" pos="0 0 0">
        <joint name="button_slide" type="slide" axis="0 1 0" range="0 0.06" stiffness="0.5"
               springref="-0.5" damping="1" armature="0.001"/>
        <geom name="button_rod" class="button_col" type="cylinder" fromto="0 -0.167 0 0 -0.089 0"
              size="0.021" mass="0.002" rgba="0.15 0.15 0.15 1"/>
        <geom name="button_neck" class="button_col" type="cylinder" fromto="0 -0.174 0 0 -0.158 0"
              size="0.026" mass="0.002" rgba="0.6 0.6 0.6 1"/>
        <geom name="button_head" class="button_col" type="cylinder" fromto="0 -0.194 0 0 -0.172 0"
              size="0.043" mass="0.006" rgba="0.8 0.05 0.05 1"/>
        <site name="button_face" pos="0 -0.193 0" size="0.004" rgba="0 0 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
