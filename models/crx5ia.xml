<!--
  FANUC CRX-5iA, six revolute joints, written from the numbers of MuJoCo Menagerie's
  fanuc_crx5ia/crx5ia.xml (every number is sourced, file and line, in models/README.md, section
  "crx5ia.xml"). Menagerie style: joints with armature, damping and dry friction (frictionloss),
  joint ranges, position servos with force ranges; no meshes.

  Kinematics: Menagerie's body layout, every body frame parallel to the world's at the zero
  configuration and each hinge along its own axis (J1 +z, J2 +y, J3 -y, J4 -x, J5 -y, J6 -x): the
  upper arm (0.41 m) vertical, the forearm (0.43 m) along +x, the wrist offset 0.13 m along -y and
  the flange 0.145 m beyond joint 6, the site `attachment_site` (its z along the tool axis, +x).
  Inertials: Menagerie's per-link mass, centre of mass and principal inertia, unchanged.

  Drives: position servos, force = kp (ctrl - q) - kv qdot, ctrlrange = the joint's range
  (Menagerie's inheritrange), forcerange 160 N m (joints 1-3) and 40 N m (wrist). Armature,
  damping and frictionloss are Menagerie's: 0.1 kg m^2, 2 N m s/rad, 0.1 N m (joints 1-3) and
  0.02, 2, 0.02 (wrist). Menagerie also sets gravcomp="1" on every moving body (the weight carried
  by a passive force, a simulation convenience); it is left out here, so the drives carry the
  arm's weight as the real motors do (models/README.md).

  Visual geoms are massless (inertiafromgeom="false", an explicit <inertial> per body) and never
  collide; contacts are disabled.
-->
<mujoco model="crx5ia">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- 0.5 ms, implicitfast as Menagerie ships it; the project's replay integrates with RK4
       whatever the model says. -->
  <option timestep="0.0005" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge"/>
    <geom contype="0" conaffinity="0" group="2" type="capsule" size="0.055" rgba="0.95 0.95 0.95 1"/>
    <default class="arm">
      <joint armature="0.1" damping="2.0" frictionloss="0.1"/>
      <position inheritrange="1" kp="400" kv="40" forcerange="-160 160"/>
    </default>
    <default class="wrist">
      <joint armature="0.02" damping="2.0" frictionloss="0.02"/>
      <position inheritrange="1" kp="200" kv="8" forcerange="-40 40"/>
    </default>
    <default class="green"><geom rgba="0.12 0.75 0.12 1"/></default>
  </default>

  <worldbody>
    <!-- the base: fixed to the world (its mass carries no joint torque) -->
    <body name="base_link">
      <inertial pos="-0.02329 -0.00113 0.04668" quat="0.0449243 0.766245 0.0103763 0.640893" mass="2.695"
        diaginertia="0.0100092 0.00872988 0.00387875"/>
      <geom name="base" type="cylinder" fromto="0 0 0 0 0 0.12" size="0.08" rgba="0.3 0.3 0.3 1"/>
      <body name="J1_link" pos="0 0 0.185">
        <joint name="J1" class="arm" axis="0 0 1" range="-3.4906585 3.4906585"/>
        <inertial pos="-0.00223 -0.04084 -0.03" quat="0.457393 0.889238 -0.00217275 -0.00652995" mass="5.173"
          diaginertia="0.027101 0.0236098 0.0117026"/>
        <geom name="j1" type="cylinder" fromto="0 0 -0.065 0 0 0.02" size="0.075"/>
        <geom name="shoulder" class="green" type="cylinder" fromto="0 0.05 0 0 -0.09 0" size="0.07"/>
        <body name="J2_link">
          <joint name="J2" class="arm" axis="0 1 0" range="-3.1398473 3.1398473"/>
          <inertial pos="0.00013 -0.14378 0.18566" quat="0.999163 0.0407935 -0.000442901 -0.00311892"
            mass="5.014" diaginertia="0.183168 0.179784 0.0122821"/>
          <geom name="upper_arm" fromto="0 -0.14 0 0 -0.14 0.41" size="0.06"/>
          <geom name="j2" type="cylinder" fromto="0 -0.09 0 0 -0.19 0" size="0.07"/>
          <body name="J3_link" pos="0 0 0.41">
            <joint name="J3" class="arm" axis="0 -1 0" range="-1.1868239 4.3284165"/>
            <inertial pos="0.0303 -0.01286 -0.0002" quat="0.540227 0.625239 0.332213 0.454824" mass="3.133"
              diaginertia="0.00911124 0.00908195 0.00522878"/>
            <geom name="elbow" class="green" type="cylinder" fromto="0 -0.19 0 0 0.04 0" size="0.06"/>
            <body name="J4_link">
              <joint name="J4" class="wrist" axis="-1 0 0" range="-3.3161256 3.3161256"/>
              <inertial pos="0.28287 0.00109 0.00019" quat="-0.122803 0.6999 -0.100028 0.696459" mass="3.508"
                diaginertia="0.0537928 0.0537804 0.00322269"/>
              <geom name="forearm" fromto="0.06 0 0 0.43 0 0" size="0.05"/>
              <body name="J5_link" pos="0.43 0 0">
                <joint name="J5" class="wrist" axis="0 -1 0" range="-3.1398473 3.1398473"/>
                <inertial pos="0.01442 -0.09491 0.00164" quat="0.602561 0.44724 -0.578307 0.32009" mass="2.434"
                  diaginertia="0.00732803 0.00673403 0.00332064"/>
                <geom name="wrist" class="green" fromto="0 0.04 0 0 -0.13 0" size="0.045"/>
                <body name="J6_link" pos="0 -0.13 0">
                  <joint name="J6" class="wrist" axis="-1 0 0" range="-3.9269908 3.9269908"/>
                  <inertial pos="0.10028 0.00052 2e-05" quat="0.703951 0.707615 0.04425 0.0421385" mass="1.272"
                    diaginertia="0.0014412 0.00139978 0.00135335"/>
                  <geom name="wrist_roll" type="cylinder" fromto="0.04 0 0 0.145 0 0" size="0.042"
                    rgba="0.3 0.3 0.3 1"/>
                  <!-- the flange: 0.145 m along x6, z turned onto the tool axis (+x) -->
                  <site name="attachment_site" pos="0.145 0 0" quat="0.70710678 0 0.70710678 0" size="0.012"
                    rgba="1 0 0 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- position servos: force = kp (ctrl - q) - kv qd, ctrlrange = the joint range -->
  <actuator>
    <position name="J1" joint="J1" class="arm"/>
    <position name="J2" joint="J2" class="arm"/>
    <position name="J3" joint="J3" class="arm"/>
    <position name="J4" joint="J4" class="wrist"/>
    <position name="J5" joint="J5" class="wrist"/>
    <position name="J6" joint="J6" class="wrist"/>
  </actuator>
</mujoco>
