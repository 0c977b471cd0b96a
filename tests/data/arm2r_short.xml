<!--
  Test model (not the thesis's arm): the 2R arm of models/arm2r.xml with a half-length second
  link, a2 = 0.3048 m, so that its workspace is an annulus 0.3048 m <= r <= 0.9144 m with a hole
  around the base that a straight line can cross. Same conventions as models/arm2r.xml.
-->
<mujoco model="arm2r_short">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.806">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1" type="capsule" size="0.03"/>
  </default>
  <worldbody>
    <body name="link1">
      <joint name="joint1"/>
      <inertial pos="0.3048 0 0" mass="4.536" diaginertia="0.002 0.1404694 0.1404694"/>
      <geom fromto="0 0 0 0.6096 0 0"/>
      <body name="link2" pos="0.6096 0 0">
        <joint name="joint2"/>
        <inertial pos="0.1524 0 0" mass="3.175" diaginertia="0.002 0.0245815 0.0245815"/>
        <geom fromto="0 0 0 0.3048 0 0"/>
        <site name="end_effector" pos="0.3048 0 0" size="0.015"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
  </actuator>
</mujoco>
