<!--
  Rethink Robotics Sawyer, seven revolute joints, written from the numbers of MuJoCo Menagerie's
  rethink_robotics_sawyer/sawyer.xml (every number is sourced, file and line, in models/README.md,
  section "sawyer.xml"). Menagerie style: joints with armature, damping and dry friction
  (frictionloss), joint ranges, affine position servos (<general> with gainprm / biasprm as
  Menagerie writes them) with control and force ranges; no meshes.

  Kinematics: Menagerie's body layout (body `right_lI` turned by joint right_jI about its z axis),
  with the head (1.58 kg) fixed on link 0 as in Menagerie, where its pan joint is commented out;
  the flange site `attachment_site` 0.0245 m along z of link 6. Inertials: Menagerie's per-link
  mass, centre of mass and principal inertia, unchanged.

  Drives: force = kp ctrl - kp q - kv qdot (gainprm kp, biasprm 0 -kp -kv), kp = 800 / 800 / 500
  N m/rad and kv = 80 / 80 / 50 N m s/rad for the large (j0, j1), medium (j2, j3) and small (j4-j6)
  joints, forcerange 80 / 40 / 9 N m, ctrlrange = each joint's range. Armature 1 kg m^2 and damping
  0.1 N m s/rad on every joint, frictionloss 0.3 N m (j0-j3) and 0.1 N m (j4-j6): Menagerie's.

  Visual geoms are massless (inertiafromgeom="false", an explicit <inertial> per body) and never
  collide; contacts are disabled.
-->
<mujoco model="sawyer">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- 0.5 ms; Menagerie's file names the implicit integrator. The project's replay integrates with
       RK4 whatever the model says. -->
  <option timestep="0.0005" integrator="implicit" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1"/>
    <geom contype="0" conaffinity="0" group="2" type="capsule" rgba="0.55 0.1 0.1 1"/>
    <general dyntype="none" gaintype="fixed" biastype="affine"/>
    <default class="large">
      <joint armature="1" damping="0.1" frictionloss="0.3"/>
      <general gainprm="800" biasprm="0 -800 -80" forcerange="-80 80"/>
    </default>
    <default class="medium">
      <joint armature="1" damping="0.1" frictionloss="0.3"/>
      <general gainprm="800" biasprm="0 -800 -80" forcerange="-40 40"/>
    </default>
    <default class="small">
      <joint armature="1" damping="0.1" frictionloss="0.1"/>
      <general gainprm="500" biasprm="0 -500 -50" forcerange="-9 9"/>
    </default>
    <default class="dark"><geom rgba="0.2 0.2 0.2 1"/></default>
  </default>

  <worldbody>
    <!-- the base: fixed to the world (its mass carries no joint torque) -->
    <body name="base">
      <inertial pos="-0.0006241 -2.8025e-05 0.065404" mass="2.0687"
        fullinertia="0.0067599 0.0067877 0.0074031 -4.2024e-05 -6.1904e-07 1.5888e-05"/>
      <geom name="base" class="dark" type="cylinder" fromto="0 0 0 0 0 0.08" size="0.09"/>
      <body name="right_l0" pos="0 0 0.08">
        <joint name="right_j0" class="large" range="-3.0503 3.0503"/>
        <inertial pos="0.0243645 0.0109688 0.143631" quat="0.894821 0.0089945 -0.17028 0.412576" mass="5.3213"
          diaginertia="0.0651599 0.0510954 0.0186221"/>
        <geom name="l0" fromto="0 0 0 0 0 0.24" size="0.07"/>
        <geom name="l0_shoulder" class="dark" fromto="0 0 0.237 0.081 0 0.237" size="0.065"/>
        <!-- the head (display), fixed: Menagerie comments its pan joint out -->
        <body name="head" pos="0 0 0.2965">
          <inertial pos="0.00532226 -2.65473e-05 0.1021" quat="0.999993 7.08384e-05 -0.00359812 -0.000626267"
            mass="1.5795" diaginertia="0.0118334 0.00827097 0.00496582"/>
          <geom name="head" class="dark" type="box" pos="0.02 0 0.1" size="0.015 0.12 0.08"/>
        </body>
        <body name="right_l1" pos="0.081 0.05 0.237" quat="1 -1 1 1">
          <joint name="right_j1" class="large" range="-3.8095 2.2736"/>
          <inertial pos="-0.0030849 -0.026811 0.092521" quat="0.424888 0.891987 0.132364 -0.0794294" mass="4.505"
            diaginertia="0.0224339 0.0221624 0.00970971"/>
          <geom name="l1" fromto="0 0 -0.05 0 0 0.14" size="0.068"/>
          <body name="right_l2" pos="0 -0.14 0.1425" quat="1 1 0 0">
            <joint name="right_j2" class="medium" range="-3.0426 3.0426"/>
            <inertial pos="-0.00016044 -0.014967 0.13582" quat="0.707831 -0.0524761 0.0516006 0.702537" mass="1.745"
              diaginertia="0.0257928 0.025506 0.00292516"/>
            <geom name="l2" fromto="0 0 -0.14 0 0 0.26" size="0.055"/>
            <body name="right_l3" pos="0 -0.042 0.26" quat="1 -1 0 0">
              <joint name="right_j3" class="medium" range="-3.0439 3.0439"/>
              <inertial pos="-0.0048135 -0.0281 -0.084154" quat="0.902999 0.385391 -0.0880901 0.168247" mass="2.5097"
                diaginertia="0.0102404 0.0096997 0.00369622"/>
              <geom name="l3" fromto="0 0 -0.12 0 0 0.03" size="0.055"/>
              <body name="right_l4" pos="0 -0.125 -0.1265" quat="1 1 0 0">
                <joint name="right_j4" class="small" range="-2.9761 2.9761"/>
                <inertial pos="-0.00188917 0.00689948 0.134095" quat="0.803247 0.031244 -0.0298409 0.594077"
                  mass="1.1136" diaginertia="0.0136555 0.0135498 0.00127385"/>
                <geom name="l4" fromto="0 0 -0.12 0 0 0.27" size="0.045"/>
                <body name="right_l5" pos="0 0.031 0.275" quat="1 -1 0 0">
                  <joint name="right_j5" class="small" range="-2.9761 2.9761"/>
                  <inertial pos="0.0061133 -0.023697 0.076416" quat="0.404076 0.9135 0.0473125 0.00158335"
                    mass="1.5625" diaginertia="0.00474131 0.00422857 0.00190672"/>
                  <geom name="l5" fromto="0 0 -0.02 0 0 0.105" size="0.045"/>
                  <geom name="l5_wrist" fromto="0 0 0.105 0 -0.08 0.105" size="0.045"/>
                  <body name="right_l6" pos="0 -0.11 0.1053" quat="0.0616248 0.06163 -0.704416 0.704416">
                    <joint name="right_j6" class="small" range="-4.7124 4.7124"/>
                    <inertial pos="-8.0726e-06 0.0085838 -0.0049566" quat="0.479044 0.515636 -0.513069 0.491321"
                      mass="0.3292" diaginertia="0.000360268 0.000311078 0.000214984"/>
                    <geom name="flange" class="dark" type="cylinder" fromto="0 0 -0.02 0 0 0.0245" size="0.045"/>
                    <!-- the flange: 0.0245 m along z6, turned 180 degrees about it -->
                    <site name="attachment_site" pos="0 0 0.0245" quat="0 0 0 1" size="0.012" rgba="1 0 0 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- affine position servos: force = gainprm ctrl + biasprm[1] q + biasprm[2] qd -->
  <actuator>
    <general name="a0" joint="right_j0" class="large" ctrlrange="-3.0503 3.0503"/>
    <general name="a1" joint="right_j1" class="large" ctrlrange="-3.8095 2.2736"/>
    <general name="a2" joint="right_j2" class="medium" ctrlrange="-3.0426 3.0426"/>
    <general name="a3" joint="right_j3" class="medium" ctrlrange="-3.0439 3.0439"/>
    <general name="a4" joint="right_j4" class="small" ctrlrange="-2.9761 2.9761"/>
    <general name="a5" joint="right_j5" class="small" ctrlrange="-2.9761 2.9761"/>
    <general name="a6" joint="right_j6" class="small" ctrlrange="-4.7124 4.7124"/>
  </actuator>
</mujoco>
