<!--
  Two-link planar arm of Schmitt (1983), chapter III, with the parameters of the thesis's
  appendix program (the end-effector load folded into link 2). Every number is sourced in
  models/README.md. Conventions (thesis README, finding 4): z up, gravity -9.806 m/s^2 along z,
  the arm moves in the x-z plane, both hinge axes are (0,-1,0) so that angles are measured
  from +x towards +z exactly as theta_1, theta_2 of Eqs. 2-9. Joint 2 is relative to link 1.
  This file is the single source of the arm's lengths, masses, centres of mass and inertias:
  the analytic equations read them from the compiled model.
-->
<mujoco model="arm2r">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.806">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1"/>
    <motor gear="1"/>
    <default class="link">
      <geom type="capsule" size="0.03" rgba="0.85 0.55 0.15 1"/>
    </default>
    <default class="payload">
      <geom type="sphere" size="0.06" rgba="0.2 0.45 0.85 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="base" type="cylinder" size="0.07 0.05" euler="90 0 0" rgba="0.3 0.3 0.3 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1"/>
      <!-- link 1: M1 = 4.536 kg at L1 = A1/2; I1 = M1 A1^2 / 12 = 0.14047 (printed 0.1405) about its centre -->
      <inertial pos="0.3048 0 0" mass="4.536" diaginertia="0.002 0.1404694 0.1404694"/>
      <geom name="link1" class="link" fromto="0 0 0 0.6096 0 0"/>
      <body name="link2" pos="0.6096 0 0">
        <joint name="joint2"/>
        <!-- link 2 with the load: M2 + ME = 6.35 kg at LEQ2 = 0.4572 m; I2 = 0.24581 (printed 0.2458) about that centre, as the appendix computes it -->
        <inertial pos="0.4572 0 0" mass="6.35" diaginertia="0.003 0.2458060 0.2458060"/>
        <geom name="link2" class="link" fromto="0 0 0 0.6096 0 0"/>
        <geom name="payload" class="payload" pos="0.6096 0 0"/>
        <site name="end_effector" pos="0.6096 0 0" size="0.015" rgba="1 0 0 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
  </actuator>
</mujoco>
