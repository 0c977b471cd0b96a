<!--
  Three-axis arm of Schmitt (1983), chapter IV (Figure 45), load folded into link 3.
  Every number is sourced in models/README.md. Conventions (thesis README, finding 4): z up,
  gravity -9.806 m/s^2 along z; joint 1 turns about the vertical z axis; joints 2 and 3 turn
  about (0,-1,0) of the rotated frame, so theta_2 is measured from the horizontal upwards and
  theta_3 relative to link 2. Each of links 2 and 3 has its local x along the link; the thesis's
  (I11, I22, I33) of a link enter MJCF diaginertia as (I11, I33, I22).
  This file is the single source of the arm's lengths, masses, centres of mass and inertias.
-->
<mujoco model="arm3r">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.806">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1"/>
    <motor gear="1"/>
    <default class="link">
      <geom type="capsule" size="0.04" rgba="0.85 0.55 0.15 1"/>
    </default>
    <default class="payload">
      <geom type="sphere" size="0.07" rgba="0.2 0.45 0.85 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="base" type="cylinder" size="0.1 0.03" pos="0 0 0.03" rgba="0.3 0.3 0.3 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" axis="0 0 1"/>
      <!-- link 1: m1 = 12.02 kg, centre l1 = 0.3048 m up the vertical axis; (I33)_1 = 0.0126 about
           that axis. Its transverse inertias are not in the thesis and do not enter any torque
           (link 1 only spins about its own axis): 0.3785, as link 2 (same mass and length). -->
      <inertial pos="0 0 0.3048" mass="12.02" diaginertia="0.3785 0.3785 0.0126"/>
      <geom name="link1" class="link" fromto="0 0 0 0 0 0.6096"/>
      <body name="link2" pos="0 0 0.6096">
        <joint name="joint2"/>
        <!-- link 2: m2 = 12.02 kg at l2 = 0.3048 m; (I11, I22, I33)_2 = (0.0126, 0.3785, 0.3785) -->
        <inertial pos="0.3048 0 0" mass="12.02" diaginertia="0.0126 0.3785 0.3785"/>
        <geom name="link2" class="link" fromto="0 0 0 0.6096 0 0"/>
        <body name="link3" pos="0.6096 0 0">
          <joint name="joint3"/>
          <!-- link 3 with the load: m3 = 22.02 kg at l3 = 0.4432 m; (I11, I22, I33)_3 =
               (0.0231, 0.8857, 0.8857) -->
          <inertial pos="0.4432 0 0" mass="22.02" diaginertia="0.0231 0.8857 0.8857"/>
          <geom name="link3" class="link" fromto="0 0 0 0.6096 0 0"/>
          <geom name="payload" class="payload" pos="0.6096 0 0"/>
          <site name="end_effector" pos="0.6096 0 0" size="0.015" rgba="1 0 0 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
    <motor name="joint3" joint="joint3"/>
  </actuator>
</mujoco>
