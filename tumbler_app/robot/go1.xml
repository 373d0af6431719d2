<!--
  Unitree Go1, written for this project from the published Go1 figures (masses, inertias,
  link offsets, joint ranges, torque limits; see README "Robot model").  x forward, z up.
  Leg order everywhere in the project: FL, FR, RL, RR; joints per leg: hip, thigh, calf.

  Collision: robot geoms collide with the ground only (contype 2 / conaffinity 1 against the
  ground's 1 / 2), so falls and knee contacts are real but self-collision costs nothing.
  Visual-only geoms live in group 1 (contype 0) and never enter the physics.
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <!-- 5 ms physics, the authors' rate; implicitfast integrates the servo damping implicitly,
       which keeps Kd 0.8 stable at this step. -->
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" iterations="4" ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="2M"/>

  <default>
    <joint armature="0.01" damping="0.0"/>
    <geom contype="2" conaffinity="1" condim="3" friction="0.8 0.02 0.01" rgba="0.15 0.15 0.17 1"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0" mass="0"/>
    </default>
    <!-- Servo targets may pass the joint range by the offset at which the servo reaches its torque
         limit (23.7/30 = 0.79 rad hip/thigh, 35.55/30 = 1.185 rad calf), as on the real motors
         and in the authors' code: clamped at the joint range, a leg near full extension could
         push only Kp * (limit - q), ~9 N m at the knee of a robot standing on two legs. -->
    <default class="hip_servo">
      <position kp="30" kv="0.8" forcerange="-23.7 23.7" ctrlrange="-1.653 1.653"/>
    </default>
    <default class="thigh_servo">
      <position kp="30" kv="0.8" forcerange="-23.7 23.7" ctrlrange="-1.476 5.291"/>
    </default>
    <default class="calf_servo">
      <position kp="30" kv="0.8" forcerange="-35.55 35.55" ctrlrange="-4.003 0.297"/>
    </default>
  </default>

  <asset>
    <material name="body_dark" rgba="0.12 0.12 0.14 1"/>
    <material name="body_silver" rgba="0.72 0.74 0.78 1"/>
    <material name="foot_rubber" rgba="0.05 0.05 0.05 1"/>
  </asset>

  <worldbody>
    <body name="trunk" pos="0 0 0.34">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" mass="5.204" diaginertia="0.0168 0.0630 0.0717"/>
      <geom name="trunk_box" type="box" size="0.125 0.04 0.057" material="body_silver"/>
      <geom name="trunk_shell" class="visual" type="cylinder" size="0.058 0.12" quat="0.7071068 0 0.7071068 0" material="body_silver"/>
      <!-- head and sensor face, visual only -->
      <geom class="visual" type="box" size="0.03 0.045 0.045" pos="0.15 0 0.005" material="body_dark"/>
      <geom class="visual" type="sphere" size="0.012" pos="0.181 0.02 0.015" rgba="0.1 0.4 0.9 1"/>
      <geom class="visual" type="sphere" size="0.012" pos="0.181 -0.02 0.015" rgba="0.1 0.4 0.9 1"/>
      <geom class="visual" type="box" size="0.09 0.035 0.004" pos="-0.01 0 0.059" material="body_dark"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <site name="trunk_zone" type="box" size="0.14 0.07 0.07" rgba="0 0 0 0" group="4"/>

      <!-- FL -->
      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049 -0.0076 -0.0001" mass="0.68" diaginertia="7.34e-4 4.68e-4 3.99e-4"/>
        <joint name="FL_hip_joint" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="FL_hip" type="cylinder" size="0.046 0.02" pos="0 0.045 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.0193 -0.0305" mass="1.009" diaginertia="4.79e-3 4.61e-3 7.09e-4"/>
          <joint name="FL_thigh_joint" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="FL_thigh" type="capsule" size="0.021" fromto="0 0 -0.03 0 0 -0.19" material="body_silver"/>
          <geom class="visual" type="cylinder" size="0.045 0.022" pos="0 0 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0.001 -0.1462" mass="0.196" diaginertia="1.50e-3 1.48e-3 3.58e-5"/>
            <joint name="FL_calf_joint" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="FL_calf" type="capsule" size="0.013" fromto="0 0 -0.02 0 0 -0.185" material="body_dark"/>
            <geom name="FL_foot" type="sphere" size="0.023" pos="0 0 -0.213" friction="1.0 0.02 0.01" material="foot_rubber"/>
            <site name="FL_foot" pos="0 0 -0.213" size="0.03"/>
          </body>
        </body>
      </body>

      <!-- FR -->
      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049 0.0076 -0.0001" mass="0.68" diaginertia="7.34e-4 4.68e-4 3.99e-4"/>
        <joint name="FR_hip_joint" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="FR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.0193 -0.0305" mass="1.009" diaginertia="4.79e-3 4.61e-3 7.09e-4"/>
          <joint name="FR_thigh_joint" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="FR_thigh" type="capsule" size="0.021" fromto="0 0 -0.03 0 0 -0.19" material="body_silver"/>
          <geom class="visual" type="cylinder" size="0.045 0.022" pos="0 0 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 -0.001 -0.1462" mass="0.196" diaginertia="1.50e-3 1.48e-3 3.58e-5"/>
            <joint name="FR_calf_joint" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="FR_calf" type="capsule" size="0.013" fromto="0 0 -0.02 0 0 -0.185" material="body_dark"/>
            <geom name="FR_foot" type="sphere" size="0.023" pos="0 0 -0.213" friction="1.0 0.02 0.01" material="foot_rubber"/>
            <site name="FR_foot" pos="0 0 -0.213" size="0.03"/>
          </body>
        </body>
      </body>

      <!-- RL: rear hips mirror the hip CoM in x -->
      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049 -0.0076 -0.0001" mass="0.68" diaginertia="7.34e-4 4.68e-4 3.99e-4"/>
        <joint name="RL_hip_joint" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="RL_hip" type="cylinder" size="0.046 0.02" pos="0 0.045 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.0193 -0.0305" mass="1.009" diaginertia="4.79e-3 4.61e-3 7.09e-4"/>
          <joint name="RL_thigh_joint" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="RL_thigh" type="capsule" size="0.021" fromto="0 0 -0.03 0 0 -0.19" material="body_silver"/>
          <geom class="visual" type="cylinder" size="0.045 0.022" pos="0 0 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0.001 -0.1462" mass="0.196" diaginertia="1.50e-3 1.48e-3 3.58e-5"/>
            <joint name="RL_calf_joint" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="RL_calf" type="capsule" size="0.013" fromto="0 0 -0.02 0 0 -0.185" material="body_dark"/>
            <geom name="RL_foot" type="sphere" size="0.023" pos="0 0 -0.213" friction="1.0 0.02 0.01" material="foot_rubber"/>
            <site name="RL_foot" pos="0 0 -0.213" size="0.03"/>
          </body>
        </body>
      </body>

      <!-- RR -->
      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049 0.0076 -0.0001" mass="0.68" diaginertia="7.34e-4 4.68e-4 3.99e-4"/>
        <joint name="RR_hip_joint" axis="1 0 0" range="-0.863 0.863"/>
        <geom name="RR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.0193 -0.0305" mass="1.009" diaginertia="4.79e-3 4.61e-3 7.09e-4"/>
          <joint name="RR_thigh_joint" axis="0 1 0" range="-0.686 4.501"/>
          <geom name="RR_thigh" type="capsule" size="0.021" fromto="0 0 -0.03 0 0 -0.19" material="body_silver"/>
          <geom class="visual" type="cylinder" size="0.045 0.022" pos="0 0 0" quat="0.7071068 0.7071068 0 0" material="body_dark"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 -0.001 -0.1462" mass="0.196" diaginertia="1.50e-3 1.48e-3 3.58e-5"/>
            <joint name="RR_calf_joint" axis="0 1 0" range="-2.818 -0.888"/>
            <geom name="RR_calf" type="capsule" size="0.013" fromto="0 0 -0.02 0 0 -0.185" material="body_dark"/>
            <geom name="RR_foot" type="sphere" size="0.023" pos="0 0 -0.213" friction="1.0 0.02 0.01" material="foot_rubber"/>
            <site name="RR_foot" pos="0 0 -0.213" size="0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FL_hip" joint="FL_hip_joint" class="hip_servo"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="thigh_servo"/>
    <position name="FL_calf" joint="FL_calf_joint" class="calf_servo"/>
    <position name="FR_hip" joint="FR_hip_joint" class="hip_servo"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="thigh_servo"/>
    <position name="FR_calf" joint="FR_calf_joint" class="calf_servo"/>
    <position name="RL_hip" joint="RL_hip_joint" class="hip_servo"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="thigh_servo"/>
    <position name="RL_calf" joint="RL_calf_joint" class="calf_servo"/>
    <position name="RR_hip" joint="RR_hip_joint" class="hip_servo"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="thigh_servo"/>
    <position name="RR_calf" joint="RR_calf_joint" class="calf_servo"/>
  </actuator>
</mujoco>
