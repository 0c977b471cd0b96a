<!--
  Franka Research 3 (FR3), seven revolute joints, written from the numbers of MuJoCo Menagerie's
  franka_fr3/fr3.xml (every number is sourced, file and line, in models/README.md, section
  "fr3.xml"). Menagerie style: joints with armature, damping and dry friction (frictionloss),
  joint ranges and force ranges, position servos; no meshes.

  Kinematics: Franka's modified DH layout (the same as the Panda's, models/panda.xml), body
  `fr3_linkI` being frame I, its hinge the z axis through its origin; the flange 0.107 m beyond
  frame 7, the site `attachment_site`. Inertials: Menagerie's per-link mass, centre of mass and
  principal inertia (with its orientation `quat`), unchanged.

  Drives: position servos, force = kp (ctrl - q) - kv qdot, ctrlrange = the joint's range
  (Menagerie's inheritrange), the force limited by each joint's actuatorfrcrange (87 / 12 N m).
  Armature, damping and frictionloss are Menagerie's: 0.195 kg m^2, 0.21 N m s/rad and 1.137 N m
  on joints 1-4, 0.074 kg m^2, 0.21 and 0.763 / 0.44 / 0.248 N m on joints 5-7. The project
  models the friction loss as a smooth Coulomb torque (pipeline/model/friction.py).

  Visual geoms are massless (inertiafromgeom="false", an explicit <inertial> per body) and never
  collide; contacts are disabled.
-->
<mujoco model="fr3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- 0.5 ms, implicitfast as Menagerie ships it; the project's replay integrates with RK4
       whatever the model says. -->
  <option timestep="0.0005" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1"/>
    <geom contype="0" conaffinity="0" group="2" type="capsule" size="0.06" rgba="0.95 0.95 0.95 1"/>
    <position inheritrange="1"/>
    <default class="shoulder"><joint armature="0.195" damping="0.21" frictionloss="1.137" actuatorfrcrange="-87 87"/></default>
    <default class="wrist"><joint armature="0.074" damping="0.21" actuatorfrcrange="-12 12"/></default>
    <default class="dark"><geom rgba="0.2 0.2 0.2 1" size="0.05"/></default>
  </default>

  <worldbody>
    <geom name="base" type="cylinder" fromto="0 0 0 0 0 0.2" size="0.075" rgba="0.2 0.2 0.2 1"/>
    <body name="fr3_link1" pos="0 0 0.333">
      <joint name="fr3_joint1" class="shoulder" range="-2.7437 2.7437"/>
      <inertial pos="4.128e-07 -0.0181251 -0.0386036" quat="0.998098 -0.0605364 0.00380499 0.0110109"
        mass="2.92747" diaginertia="0.0239286 0.0227246 0.00610634"/>
      <geom name="link1" fromto="0 0 -0.133 0 0 0"/>
      <body name="fr3_link2" quat="1 -1 0 0">
        <joint name="fr3_joint2" class="shoulder" range="-1.7837 1.7837"/>
        <inertial pos="0.00318289 -0.0743222 0.00881461" quat="0.502599 0.584437 -0.465998 0.434366"
          mass="2.93554" diaginertia="0.0629567 0.0411924 0.0246371"/>
        <geom name="link2" fromto="0 0 0 0 -0.2 0"/>
        <body name="fr3_link3" pos="0 -0.316 0" quat="1 1 0 0">
          <joint name="fr3_joint3" class="shoulder" range="-2.9007 2.9007"/>
          <inertial pos="0.0407016 -0.00482006 -0.0289731" quat="0.921025 -0.244161 0.155272 0.260745"
            mass="2.2449" diaginertia="0.0267409 0.0189869 0.0171587"/>
          <geom name="link3" fromto="0 0 -0.116 0 0 0" size="0.055"/>
          <geom name="link3_elbow" class="dark" fromto="0 0 0 0.0825 0 0"/>
          <body name="fr3_link4" pos="0.0825 0 0" quat="1 1 0 0">
            <joint name="fr3_joint4" class="shoulder" range="-3.0421 -0.1518"/>
            <inertial pos="-0.0459101 0.0630493 -0.00851879" quat="0.438018 0.803311 0.00937812 0.403414"
              mass="2.6156" diaginertia="0.05139 0.0372717 0.0160047"/>
            <geom name="link4_elbow" class="dark" fromto="0 0 0 -0.0825 0 0"/>
            <geom name="link4" fromto="-0.0825 0 0 -0.0825 0.25 0" size="0.055"/>
            <body name="fr3_link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
              <joint name="fr3_joint5" class="wrist" range="-2.8065 2.8065" frictionloss="0.763"/>
              <inertial pos="-0.00160396 0.0292536 -0.0972966" quat="0.919031 0.125604 0.0751531 -0.366003"
                mass="2.32712" diaginertia="0.0579335 0.0449144 0.0130634"/>
              <geom name="link5" fromto="0 0 -0.134 0 0 0" size="0.05"/>
              <body name="fr3_link6" quat="1 1 0 0">
                <joint name="fr3_joint6" class="wrist" range="0.5445 4.5169" frictionloss="0.44"/>
                <inertial pos="0.0597131 -0.0410295 -0.0101693" quat="0.621301 0.552665 0.510011 0.220081"
                  mass="1.81704" diaginertia="0.0175039 0.0161123 0.00193529"/>
                <geom name="link6" class="dark" fromto="0 0 0 0.088 0 0" size="0.045"/>
                <body name="fr3_link7" pos="0.088 0 0" quat="1 1 0 0">
                  <joint name="fr3_joint7" class="wrist" range="-3.0159 3.0159" frictionloss="0.248"/>
                  <inertial pos="0.00452258 0.00862619 -0.0161633" quat="0.727579 0.0978688 -0.24906 0.63168"
                    mass="0.627143" diaginertia="0.000223836 0.000223642 5.64132e-07"/>
                  <geom name="link7" class="dark" fromto="0 0 -0.03 0 0 0.09" size="0.04"/>
                  <geom name="flange" type="cylinder" fromto="0 0 0.09 0 0 0.107" size="0.032" rgba="0.6 0.6 0.6 1"/>
                  <!-- the flange, 0.107 m along z7 -->
                  <site name="attachment_site" pos="0 0 0.107" size="0.012" rgba="1 0 0 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- position servos: force = kp (ctrl - q) - kv qd, ctrlrange = the joint range, the force within
       the joint's actuatorfrcrange -->
  <actuator>
    <position name="fr3_joint1" joint="fr3_joint1" kp="4500" kv="450"/>
    <position name="fr3_joint2" joint="fr3_joint2" kp="4500" kv="450"/>
    <position name="fr3_joint3" joint="fr3_joint3" kp="3500" kv="350"/>
    <position name="fr3_joint4" joint="fr3_joint4" kp="3500" kv="350"/>
    <position name="fr3_joint5" joint="fr3_joint5" kp="2000" kv="200"/>
    <position name="fr3_joint6" joint="fr3_joint6" kp="2000" kv="200"/>
    <position name="fr3_joint7" joint="fr3_joint7" kp="2000" kv="200"/>
  </actuator>
</mujoco>
