<!-- An open-topped box with a lid on a hinge along its front (robot-side, -x) top edge.
     Outer size 0.16 x 0.16 x 0.07 m; lid 0.16 x 0.16 x 0.01 m, ~0.1 kg. Hinge angle 0 = closed,
     positive = open (lid's free edge rises); frictionloss 0.01 N m: the lid's gravity torque is
     0.082 cos(angle) N m, so it stays open past upright (its starting ~96 deg) and falls shut by
     itself once pushed below ~83 deg. Collision geoms only: robosuite duplicates them as visual geoms. -->
<mujoco model="hinged_box">
  <worldbody>
    <body>
      <body name="object">
        <geom group="0" name="bottom" type="box" size="0.08 0.08 0.005" pos="0 0 0.005" rgba="0.80 0.45 0.15 1" density="3000" friction="1 0.005 0.0001"/>
        <geom group="0" name="wall_front" type="box" size="0.005 0.08 0.03" pos="-0.075 0 0.04" rgba="0.80 0.45 0.15 1" density="3000"/>
        <geom group="0" name="wall_back" type="box" size="0.005 0.08 0.03" pos="0.075 0 0.04" rgba="0.80 0.45 0.15 1" density="3000"/>
        <geom group="0" name="wall_left" type="box" size="0.07 0.005 0.03" pos="0 0.075 0.04" rgba="0.80 0.45 0.15 1" density="3000"/>
        <geom group="0" name="wall_right" type="box" size="0.07 0.005 0.03" pos="0 -0.075 0.04" rgba="0.80 0.45 0.15 1" density="3000"/>
        <body name="lid" pos="-0.08 0 0.07">
          <joint name="hinge" type="hinge" axis="0 -1 0" pos="0 0 0" range="0 1.75" limited="true" damping="0.01" frictionloss="0.01" solreffriction="0.001 1" armature="0.001"/>
          <geom group="0" name="lid_panel" type="box" size="0.08 0.08 0.005" pos="0.08 0 0.005" rgba="0.95 0.75 0.35 1" mass="0.1" friction="1 0.005 0.0001"/>
          <geom group="0" name="lid_knob" type="box" size="0.012 0.03 0.008" pos="0.145 0 0.018" rgba="0.45 0.25 0.10 1" mass="0.005"/>
        </body>
      </body>
      <site name="bottom_site" pos="0 0 0" rgba="0 0 0 0" size="0.005"/>
      <site name="top_site" pos="0 0 0.08" rgba="0 0 0 0" size="0.005"/>
      <site name="horizontal_radius_site" pos="0.08 0.08 0" rgba="0 0 0 0" size="0.005"/>
    </body>
  </worldbody>
</mujoco>
