<!--
  Unimation PUMA 560, six revolute joints, written from published parameters (every number is
  sourced in models/README.md, section "puma560.xml"). Menagerie style: this file is the arm,
  scene_puma560.xml adds a floor and a light.

  Kinematics and dynamics: the standard-DH model `mdl_puma560` of P. Corke's Robotics Toolbox,
  which transcribes P. Corke and B. Armstrong-Helouvry, "A search for consensus among model
  parameters reported for the PUMA 560 robot", ICRA 1994 (the "8/95" parameter set); the pedestal
  height (26.45 in, mounting surface to shoulder axis) from the toolbox's Python Puma560; joint
  ranges from Wang and Chen 1991 as given in `mdl_puma560`.

  Frames. The world frame is the mounting surface, z up, gravity -9.81 m/s^2 along z. Body
  `linkI` is DH frame I-1 turned by joint I (so its hinge is its z axis through its origin); the
  fixed part of each DH step, Tz(d) Tx(a) Rx(alpha), places the next body. Each link's centre of
  mass and inertia are given in DH frame I (toolbox convention, about the centre of mass) and
  appear here transformed into the body frame: pos = (a, 0, d) + Rx(alpha) r, and the inertial
  frame turned by Rx(alpha) so that `diaginertia` carries the source's (Ixx, Iyy, Izz) unchanged.
  The zero configuration is the toolbox's `qz` (upper arm horizontal along +x, forearm up).

  Drives. Armature = motor rotor inertia Jm times gear ratio G squared, damping = motor viscous
  friction B times G squared (both reflected to the joint). Coulomb friction (asymmetric, from the
  same source) is not in the physics (a friction loss is not smooth); it is recorded with the other
  drive data in <custom> below. Position servos with forcerange = the joint torque limits.
  Servo gains are not published: kp and kv are a stated modelling choice (models/README.md).

  Visual geoms are massless (inertiafromgeom="false", an explicit <inertial> per body) and never
  collide; contacts are disabled.
-->
<mujoco model="puma560">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <!-- implicitfast and 2 ms, as Menagerie arms ship: the joint damping and the servos' kv are
       integrated implicitly. The project's replay integrates with RK4 whatever the model says. -->
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="2" rgba="0.80 0.80 0.76 1"/>
    <default class="j1"><joint armature="0.784029968642" damping="5.80182176795" range="-160 160"/></default>
    <default class="j2"><joint armature="2.324814845" damping="9.49686864183" range="-45 225"/></default>
    <default class="j3"><joint armature="0.576873331938" damping="3.98042599037" range="-225 45"/></default>
    <default class="j4"><joint armature="0.190790626124" damping="0.411645229697" range="-110 170"/></default>
    <default class="j5"><joint armature="0.170706291657" damping="0.427283020935" range="-100 100"/></default>
    <default class="j6"><joint armature="0.194064505668" damping="0.215823253273" range="-266 266"/></default>
    <default class="link"><geom type="capsule" size="0.05"/></default>
    <default class="wrist"><geom type="capsule" size="0.035" rgba="0.25 0.25 0.28 1"/></default>
  </default>

  <worldbody>
    <!-- the pedestal: fixed to the world, no mass -->
    <geom name="pedestal" type="cylinder" fromto="0 0 0 0 0 0.55" size="0.09" rgba="0.30 0.30 0.32 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" class="j1"/>
      <!-- link 1: the source has m1 = 0 (no value found; its centre lies on the vertical axis 1,
           so no torque depends on it) and Iyy1 = 0.35 about axis 1 (y of DH frame 1). MuJoCo
           needs a positive mass and principal moments that satisfy the triangle inequality:
           placeholders m1 = 0.001 kg, Ixx1 = Izz1 = 0.35 (link 1 only turns about axis 1, so
           neither enters any torque). -->
      <inertial pos="0 0 0.67183" quat="1 1 0 0" mass="0.001" diaginertia="0.35 0.35 0.35"/>
      <geom name="trunk" class="link" fromto="0 0 0.55 0 0 0.67183" size="0.08"/>
      <body name="link2" pos="0 0 0.67183" quat="1 1 0 0">
        <joint name="joint2" class="j2"/>
        <!-- link 2: m = 17.4, r = (-0.3638, 0.006, 0.2275) in DH frame 2, I = (0.13, 0.524, 0.539) -->
        <inertial pos="0.068 0.006 0.2275" mass="17.4" diaginertia="0.13 0.524 0.539"/>
        <geom name="shoulder" class="link" fromto="0 0 0 0 0 0.15005" size="0.07"/>
        <geom name="upper_arm" class="link" fromto="0 0 0.15005 0.4318 0 0.15005" size="0.06"/>
        <body name="link3" pos="0.4318 0 0">
          <joint name="joint3" class="j3"/>
          <!-- link 3: m = 4.8, r = (-0.0203, -0.0141, 0.070) in DH frame 3, I = (0.066, 0.066,
               0.0125): Iyy3 is Armstrong, Khatib and Burdick's 0.066, not the toolbox's 0.086,
               which violates the triangle inequality (0.086 > 0.066 + 0.0125; README). -->
          <inertial pos="0 0.07 0.16415" quat="1 -1 0 0" mass="4.8" diaginertia="0.066 0.066 0.0125"/>
          <geom name="elbow" class="link" fromto="0 0 0.08 0.0203 0 0.15005" size="0.055"/>
          <geom name="forearm" class="link" fromto="0.0203 0 0.15005 0.0203 0.4318 0.15005" size="0.045"/>
          <body name="link4" pos="0.0203 0 0.15005" quat="1 -1 0 0">
            <joint name="joint4" class="j4"/>
            <!-- link 4: m = 0.82, r = (0, 0.019, 0) in DH frame 4, I = (1.8e-3, 1.3e-3, 1.8e-3) -->
            <inertial pos="0 0 0.4508" quat="1 1 0 0" mass="0.82" diaginertia="0.0018 0.0013 0.0018"/>
            <geom name="wrist_roll" class="wrist" fromto="0 0 0.36 0 0 0.4318"/>
            <body name="link5" pos="0 0 0.4318" quat="1 1 0 0">
              <joint name="joint5" class="j5"/>
              <!-- link 5: m = 0.34, r = 0, I = (0.3e-3, 0.4e-3, 0.3e-3) -->
              <inertial pos="0 0 0" quat="1 -1 0 0" mass="0.34" diaginertia="0.0003 0.0004 0.0003"/>
              <geom name="wrist_bend" class="wrist" fromto="0 0 -0.04 0 0 0.04"/>
              <body name="link6" pos="0 0 0" quat="1 -1 0 0">
                <joint name="joint6" class="j6"/>
                <!-- link 6: m = 0.09, r = (0, 0, 0.032), I = (0.15e-3, 0.15e-3, 0.04e-3) -->
                <inertial pos="0 0 0.032" mass="0.09" diaginertia="0.00015 0.00015 0.00004"/>
                <geom name="flange" type="cylinder" fromto="0 0 0.02 0 0 0.05" size="0.03" rgba="0.6 0.2 0.2 1"/>
                <!-- the tool frame: DH frame 6 (d6 = 0 in the source), at the wrist centre -->
                <site name="end_effector" pos="0 0 0" size="0.015" rgba="1 0 0 1"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- position servos: force = kp (ctrl - q) - kv qdot, clipped to the torque limits -->
  <actuator>
    <position name="joint1" joint="joint1" kp="1400" kv="140" forcerange="-97.6 97.6"/>
    <position name="joint2" joint="joint2" kp="1600" kv="160" forcerange="-186.4 186.4"/>
    <position name="joint3" joint="joint3" kp="330" kv="30" forcerange="-89.4 89.4"/>
    <position name="joint4" joint="joint4" kp="70" kv="7" forcerange="-24.2 24.2"/>
    <position name="joint5" joint="joint5" kp="60" kv="6" forcerange="-20.1 20.1"/>
    <position name="joint6" joint="joint6" kp="70" kv="7" forcerange="-21.3 21.3"/>
  </actuator>

  <!-- Drive data per joint, in joint order, for the actuator model of the limits issue
       (models/README.md gives the sources and what is missing). Motor-side values: multiply by
       G (torque) or G^2 (inertia, viscous friction) for the joint side. Torque constants and
       winding resistances (models/README.md, "Electrical drive data"): joint 2's Km = 0.228 N m/A
       is published (Corke, RVC 3rd ed., Fig. 9.7 code), joints 1 and 3 take it as an estimate
       (the same motor type); no PUMA winding resistance and no wrist torque constant is reachable,
       so those are real motors' datasheet values standing in, an ASSUMPTION: the wrist motors as an
       Ametek Pittman 14204S004 (Kt 0.0306 N m/A, R = (Kt / Km)^2 = 0.252 ohm from its motor
       constant Km 0.0609 N m/sqrt(W)), the large motors with the motor constant of a maxon RE 65
       (353297: 0.123 N m/A, 0.365 ohm), R = (0.228 / 0.2036)^2 = 1.25 ohm. Only R / Kt^2 enters
       the copper losses. -->
  <custom>
    <numeric name="drive_gear_ratio" data="-62.6111 107.815 -53.7063 76.0364 71.923 76.686"/>
    <numeric name="drive_rotor_inertia" data="200e-6 200e-6 200e-6 33e-6 33e-6 33e-6"/>
    <numeric name="drive_viscous_friction" data="1.48e-3 0.817e-3 1.38e-3 71.2e-6 82.6e-6 36.7e-6"/>
    <numeric name="drive_coulomb_friction_pos" data="0.395 0.126 0.132 11.2e-3 9.26e-3 3.96e-3"/>
    <numeric name="drive_coulomb_friction_neg" data="-0.435 -0.071 -0.105 -16.9e-3 -14.5e-3 -10.5e-3"/>
    <numeric name="drive_torque_constant" data="0.228 0.228 0.228 0.0306 0.0306 0.0306"/>
    <numeric name="drive_winding_resistance" data="1.25 1.25 1.25 0.252 0.252 0.252"/>
    <numeric name="joint_torque_limit" data="97.6 186.4 89.4 24.2 20.1 21.3"/>
  </custom>
</mujoco>
