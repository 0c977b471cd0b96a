<!--
  Test arm with a prismatic joint (not from the thesis): the pipeline's check that slide joints
  (metres, newtons) are solved, simulated and validated like hinges. It is described by no
  equation of the thesis, so its tasks use dynamics = "mujoco".

  Conventions as the 2R arm: z up, gravity -9.806 m/s^2 along z, the arm moves in the x-z plane.
  joint1: hinge at the origin about (0,-1,0), angle theta from +x towards +z; it turns link 1,
          a sleeve along its local x.
  joint2: slide along link 1's x axis, extension r (m, 0 when link 2's body frame sits at
          x = a = 0.1 m of link 1); it moves link 2, a rod whose tip carries the end effector.
  No joint limits, damping, armature or friction; contacts disabled; one motor (gear 1, no
  control limits) per joint. Visual geoms have no mass (inertiafromgeom="false"): every body has
  an explicit inertial, each a uniform rod about its centre, m L^2 / 12 transverse.

  Parameters: link 1 m1 = 4 kg, centre l1 = 0.2 m from joint 1, I1 = 4 * 0.4^2 / 12 about it;
  link 2 m2 = 2 kg, centre c2 = 0.25 m from its body frame, I2 = 2 * 0.5^2 / 12 about it.
  With rho = a + r + c2 (joint 1 to link 2's centre), Lagrange's equations give
    tau_1 = (I1 + m1 l1^2 + I2 + m2 rho^2) theta'' + 2 m2 rho r' theta' + g (m1 l1 + m2 rho) cos theta
    f_2   = m2 r'' - m2 rho theta'^2 + m2 g sin theta
  (tests/test_simulate.py checks MuJoCo's inverse dynamics and the simulation against them).
-->
<mujoco model="arm_rp">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.806">
    <flag contact="disable"/>
  </option>

  <default>
    <joint damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1"/>
    <motor gear="1"/>
  </default>

  <worldbody>
    <geom name="base" type="cylinder" size="0.07 0.05" euler="90 0 0" rgba="0.3 0.3 0.3 1"/>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 -1 0"/>
      <inertial pos="0.2 0 0" mass="4" diaginertia="0.002 0.0533333 0.0533333"/>
      <geom name="sleeve" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" rgba="0.85 0.55 0.15 1"/>
      <body name="link2" pos="0.1 0 0">
        <joint name="joint2" type="slide" axis="1 0 0"/>
        <inertial pos="0.25 0 0" mass="2" diaginertia="0.001 0.0416667 0.0416667"/>
        <geom name="rod" type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" rgba="0.2 0.45 0.85 1"/>
        <site name="end_effector" pos="0.5 0 0" size="0.015" rgba="1 0 0 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
  </actuator>
</mujoco>
