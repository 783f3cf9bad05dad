<!-- Peg insertion: move the peg from the right vial (x = +0.15 m) to the left vial
     (x = -0.15 m) over the obstacle wall at x = 0, keeping the tip in the
     500 x 300 x 230 mm workspace (x in [-0.25, 0.25], y in [-0.15, 0.15], z in [0, 0.23]). -->
<mujoco model="fabco_peg_insertion">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 0" integrator="implicitfast">
    <!-- The peg body is a child of the world: keep its contacts with world geoms. -->
    <flag filterparent="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001" friction="0.3 0.005 0.0001"/>
    <default class="vial">
      <geom type="box" rgba="0.7 0.85 1 0.6"/>
    </default>
  </default>
  <include file="robot.xml"/>
  <worldbody>
    <light pos="0 -0.5 1.2" dir="0 0.4 -1" diffuse="0.6 0.6 0.6"/>
    <camera name="front" pos="0 -0.75 0.35" xyaxes="1 0 0 0 0.35 0.94"/>
    <geom name="table" type="plane" size="0.6 0.45 0.01" rgba="0.55 0.45 0.35 1"/>
    <geom name="workspace" type="box" pos="0 0 0.115" size="0.25 0.15 0.115" contype="0"
          conaffinity="0" rgba="0.1 0.9 0.1 0.07"/>
    <geom name="obstacle" type="box" pos="0 0 0.075" size="0.01 0.2 0.075" rgba="0.8 0.2 0.2 1"/>
    <body name="right_vial" pos="0.15 0 0">
      <geom class="vial" pos="0.007 0 0.03" size="0.001 0.008 0.03"/>
      <geom class="vial" pos="-0.007 0 0.03" size="0.001 0.008 0.03"/>
      <geom class="vial" pos="0 0.007 0.03" size="0.006 0.001 0.03"/>
      <geom class="vial" pos="0 -0.007 0.03" size="0.006 0.001 0.03"/>
    </body>
    <body name="left_vial" pos="-0.15 0 0">
      <geom class="vial" pos="0.007 0 0.03" size="0.001 0.008 0.03"/>
      <geom class="vial" pos="-0.007 0 0.03" size="0.001 0.008 0.03"/>
      <geom class="vial" pos="0 0.007 0.03" size="0.006 0.001 0.03"/>
      <geom class="vial" pos="0 -0.007 0.03" size="0.006 0.001 0.03"/>
      <site name="goal" pos="0 0 0.06" size="0.004" rgba="0 0.8 0 1"/>
    </body>
  </worldbody>
</mujoco>
