<!-- Circle tracing: trace the circle drawn on the table (centre (0, 0), radius 80 mm) with
     the peg tip for five laps, keeping the tip in the 250 x 250 x 250 mm workspace
     (x, y in [-0.125, 0.125], z in [0, 0.25]). The drawn circle is visual only. -->
<mujoco model="fabco_circle_tracing">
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
    <geom solref="0.004 1" solimp="0.95 0.99 0.001" friction="0.2 0.005 0.0001"/>
  </default>
  <include file="robot.xml"/>
  <worldbody>
    <light pos="0 -0.4 1.0" dir="0 0.4 -1" diffuse="0.6 0.6 0.6"/>
    <camera name="front" pos="0 -0.5 0.4" xyaxes="1 0 0 0 0.6 0.8"/>
    <geom name="table" type="plane" size="0.4 0.4 0.01" rgba="0.55 0.45 0.35 1"/>
    <geom name="workspace" type="box" pos="0 0 0.125" size="0.125 0.125 0.125" contype="0"
          conaffinity="0" rgba="0.1 0.9 0.1 0.07"/>
    <site name="goal" pos="0 0 0" size="0.004" rgba="0 0.8 0 1"/>
    <geom type="capsule" fromto="0.08000 0.00000 0.0005 0.07932 0.01044 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07932 0.01044 0.0005 0.07727 0.02071 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07727 0.02071 0.0005 0.07391 0.03061 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07391 0.03061 0.0005 0.06928 0.04000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.06928 0.04000 0.0005 0.06347 0.04870 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.06347 0.04870 0.0005 0.05657 0.05657 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.05657 0.05657 0.0005 0.04870 0.06347 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.04870 0.06347 0.0005 0.04000 0.06928 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.04000 0.06928 0.0005 0.03061 0.07391 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.03061 0.07391 0.0005 0.02071 0.07727 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.02071 0.07727 0.0005 0.01044 0.07932 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.01044 0.07932 0.0005 0.00000 0.08000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.00000 0.08000 0.0005 -0.01044 0.07932 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.01044 0.07932 0.0005 -0.02071 0.07727 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.02071 0.07727 0.0005 -0.03061 0.07391 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.03061 0.07391 0.0005 -0.04000 0.06928 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.04000 0.06928 0.0005 -0.04870 0.06347 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.04870 0.06347 0.0005 -0.05657 0.05657 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.05657 0.05657 0.0005 -0.06347 0.04870 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.06347 0.04870 0.0005 -0.06928 0.04000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.06928 0.04000 0.0005 -0.07391 0.03061 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07391 0.03061 0.0005 -0.07727 0.02071 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07727 0.02071 0.0005 -0.07932 0.01044 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07932 0.01044 0.0005 -0.08000 0.00000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.08000 0.00000 0.0005 -0.07932 -0.01044 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07932 -0.01044 0.0005 -0.07727 -0.02071 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07727 -0.02071 0.0005 -0.07391 -0.03061 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.07391 -0.03061 0.0005 -0.06928 -0.04000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.06928 -0.04000 0.0005 -0.06347 -0.04870 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.06347 -0.04870 0.0005 -0.05657 -0.05657 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.05657 -0.05657 0.0005 -0.04870 -0.06347 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.04870 -0.06347 0.0005 -0.04000 -0.06928 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.04000 -0.06928 0.0005 -0.03061 -0.07391 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.03061 -0.07391 0.0005 -0.02071 -0.07727 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.02071 -0.07727 0.0005 -0.01044 -0.07932 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.01044 -0.07932 0.0005 -0.00000 -0.08000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="-0.00000 -0.08000 0.0005 0.01044 -0.07932 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.01044 -0.07932 0.0005 0.02071 -0.07727 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.02071 -0.07727 0.0005 0.03061 -0.07391 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.03061 -0.07391 0.0005 0.04000 -0.06928 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.04000 -0.06928 0.0005 0.04870 -0.06347 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.04870 -0.06347 0.0005 0.05657 -0.05657 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.05657 -0.05657 0.0005 0.06347 -0.04870 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.06347 -0.04870 0.0005 0.06928 -0.04000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.06928 -0.04000 0.0005 0.07391 -0.03061 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07391 -0.03061 0.0005 0.07727 -0.02071 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07727 -0.02071 0.0005 0.07932 -0.01044 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
    <geom type="capsule" fromto="0.07932 -0.01044 0.0005 0.08000 -0.00000 0.0005" size="0.002" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
  </worldbody>
</mujoco>
