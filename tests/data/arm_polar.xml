<!--
  Test model (not from the thesis): a polar arm, a hinge at the origin about (0,-1,0) (angle from
  +x towards +z) carrying a slide along the link. The end-effector site lies 0.6 m + r from the
  hinge along the link (r: the slide's extension), so the inverse kinematics are polar
  coordinates: theta = atan2(z, x), r = |P| - 0.6.
-->
<mujoco model="arm_polar">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.806">
    <flag contact="disable"/>
  </option>
  <default>
    <joint damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1" type="capsule" size="0.03"/>
  </default>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 -1 0"/>
      <inertial pos="0.2 0 0" mass="4" diaginertia="0.002 0.0533333 0.0533333"/>
      <geom fromto="0 0 0 0.4 0 0"/>
      <body name="link2" pos="0.1 0 0">
        <joint name="joint2" type="slide" axis="1 0 0"/>
        <inertial pos="0.25 0 0" mass="2" diaginertia="0.001 0.0416667 0.0416667"/>
        <geom fromto="0 0 0 0.5 0 0"/>
        <site name="end_effector" pos="0.5 0 0" size="0.015"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
  </actuator>
</mujoco>
