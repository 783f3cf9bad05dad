<!-- The robot's end effector carrying the peg (included by both task scenes).
     The body origin is the tool-centre point: the peg tip. Joints: three world-axis slides,
     then hinges about z (yaw), y (pitch) and x (roll), so R = Rz(yaw) Ry(pitch) Rx(roll), the
     extrinsic xyz Euler convention. The 2 kg inertial stands for the robot's effective mass
     at the end effector. Joint ranges and servo limits are overwritten from RobotLimits. -->
<mujoco>
  <default>
    <default class="servo_linear">
      <general dyntype="filter" dynprm="0.05" gaintype="fixed" gainprm="200" biastype="affine"
               biasprm="0 0 -200" forcelimited="true" forcerange="-20 20"/>
    </default>
    <default class="servo_angular">
      <general dyntype="filter" dynprm="0.05" gaintype="fixed" gainprm="1" biastype="affine"
               biasprm="0 0 -1" forcelimited="true" forcerange="-2 2"/>
    </default>
  </default>
  <worldbody>
    <body name="peg" pos="0 0 0">
      <inertial pos="0 0 0.1" mass="2" diaginertia="0.01 0.01 0.01"/>
      <joint name="x" type="slide" axis="1 0 0" limited="true" range="-1 1"/>
      <joint name="y" type="slide" axis="0 1 0" limited="true" range="-1 1"/>
      <joint name="z" type="slide" axis="0 0 1" limited="true" range="-1 1"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0" limited="true" range="-1.2 1.2"/>
      <joint name="roll" type="hinge" axis="1 0 0"/>
      <geom name="peg" type="box" size="0.0015 0.0015 0.065" pos="0 0 0.065" rgba="0.85 0.85 0.9 1"/>
      <geom name="block" type="box" size="0.015 0.015 0.02" pos="0 0 0.15" rgba="0.2 0.4 0.8 1"/>
      <site name="tip" pos="0 0 0" size="0.003" rgba="1 0 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <general name="vx" joint="x" class="servo_linear"/>
    <general name="vy" joint="y" class="servo_linear"/>
    <general name="vz" joint="z" class="servo_linear"/>
    <general name="yaw_rate" joint="yaw" class="servo_angular"/>
    <general name="pitch_rate" joint="pitch" class="servo_angular"/>
    <general name="roll_rate" joint="roll" class="servo_angular"/>
  </actuator>
</mujoco>
