<!--
  Pan-tilt head on two ROBOTIS XL330-M288 (5 V), for quatgimbal.

  Units: m, kg, s, rad. Frames: at zero joint angles every frame is aligned with the gimbal
  base (x forward, y left, z up); both joint axes pass through the origin of the "base"
  body, where the camera sits.

  The config is the one truth: quatgimbal.sim.model.load_model() overwrites, from the
  gimbal config and quatgimbal.servo, the joint axes and ranges, the actuator gains
  and force limits, joint damping / armature / frictionloss, the payload mass, inertia,
  centre-of-mass offset (imbalance) and rotation, and the payload camera's orientation.
  The numbers below are placeholders and geometry (see README.md, the model card).

  Joint and actuator names must match the config's joint names (pan, tilt).
  "base_yaw", "base_pitch", "base_roll" are stiff hinges that move the whole head like a
  vehicle (Z-Y-X yaw-pitch-roll); they hold zero unless SimGimbal.set_base_orientation()
  is called.
-->
<mujoco model="pan_tilt_xl330">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="gimbal">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
      <joint type="hinge" limited="true" damping="0.0372" armature="0.001814" frictionloss="0.01283"/>
      <position ctrllimited="false" forcelimited="true" forcerange="-0.481 0.481" kp="0.554"/>
      <default class="servo_case">
        <geom type="box" size="0.010 0.017 0.013" rgba="0.12 0.12 0.13 1"/>
      </default>
      <default class="horn">
        <geom type="cylinder" size="0.01 0.002" rgba="0.55 0.55 0.58 1"/>
      </default>
      <default class="bracket">
        <geom type="box" rgba="0.9 0.9 0.92 1"/>
      </default>
    </default>
    <default class="vehicle">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
      <joint type="hinge" limited="false" damping="0" armature="1.0"/>
      <position ctrllimited="false" kp="250000" kv="1000"/>
    </default>
  </default>

  <worldbody>
    <body name="vehicle_yaw" pos="0 0 1.0" childclass="vehicle">
      <joint name="base_yaw" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="vehicle_pitch">
        <joint name="base_pitch" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
        <body name="vehicle_roll">
          <joint name="base_roll" axis="1 0 0"/>
          <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>

          <body name="base" childclass="gimbal">
            <!-- vehicle plate and the pan servo standing on it (horn up, axis z through the origin) -->
            <inertial pos="0 0 -0.06" mass="0.12" diaginertia="2e-4 2e-4 3e-4"/>
            <geom name="vehicle_plate" type="box" pos="0 0 -0.1" size="0.1 0.08 0.006" rgba="0.25 0.35 0.55 1"/>
            <geom name="pan_servo" class="servo_case" pos="0 0 -0.0715" euler="0 0 1.5708"/>
            <site name="base_imu" pos="0 0 0" size="0.004" rgba="1 0.5 0 1" group="3"/>

            <body name="pan_link">
              <joint name="pan" axis="0 0 1" range="-3.054 3.054"/>
              <!-- balanced: centre of mass on the pan axis -->
              <inertial pos="0 0 -0.02" mass="0.03" diaginertia="4e-5 3e-5 4e-5"/>
              <geom class="horn" pos="0 0 -0.0575"/>
              <geom name="pan_floor" class="bracket" pos="0 0.018 -0.054" size="0.015 0.064 0.0015"/>
              <geom name="pan_arm_left" class="bracket" pos="0 0.0805 -0.027" size="0.015 0.0015 0.027"/>
              <geom name="pan_arm_right" class="bracket" pos="0 -0.0445 -0.027" size="0.015 0.0015 0.027"/>
              <geom name="tilt_servo" class="servo_case" pos="0 0.062 0" euler="1.5708 0 0"/>

              <body name="tilt_link">
                <joint name="tilt" axis="0 1 0" range="-1.5708 1.5708"/>
                <inertial pos="0 0 0" mass="0.006" diaginertia="2e-6 2e-6 2e-6"/>
                <geom class="horn" pos="0 0.043 0" euler="1.5708 0 0"/>
                <geom name="holder_side" class="bracket" pos="0 0.0395 0" size="0.018 0.0015 0.018"/>
                <geom name="holder_idle" class="bracket" pos="0 -0.0415 0" size="0.012 0.0015 0.012"/>
                <geom name="holder_floor" class="bracket" pos="0 0 -0.0215" size="0.026 0.04 0.0015"/>

                <!-- the payload: a camera; mass, centre of mass (imbalance) and rotation from the config -->
                <body name="payload">
                  <inertial pos="0 0 0" mass="0.04" diaginertia="6e-6 8.3e-6 8.3e-6"/>
                  <geom name="camera_body" type="box" size="0.02 0.015 0.015" rgba="0.08 0.08 0.09 1"/>
                  <geom name="camera_lens" type="cylinder" pos="0.025 0 0" euler="0 1.5708 0" size="0.008 0.005" rgba="0.15 0.15 0.2 1"/>
                  <geom name="camera_top" type="box" pos="-0.006 0 0.017" size="0.008 0.005 0.002" rgba="0.85 0.2 0.15 1"/>
                  <site name="payload" pos="0 0 0" size="0.004" rgba="0 1 0 1" group="3"/>
                  <camera name="payload_cam" pos="0.031 0 0" xyaxes="0 -1 0 0 0 1" fovy="60"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="pan" joint="pan" class="gimbal"/>
    <position name="tilt" joint="tilt" class="gimbal"/>
    <position name="base_yaw" joint="base_yaw" class="vehicle"/>
    <position name="base_pitch" joint="base_pitch" class="vehicle"/>
    <position name="base_roll" joint="base_roll" class="vehicle"/>
  </actuator>

  <sensor>
    <framequat name="payload_quat" objtype="site" objname="payload"/>
    <framequat name="payload_quat_in_base" objtype="site" objname="payload" reftype="site" refname="base_imu"/>
    <gyro name="payload_gyro" site="payload"/>
    <framequat name="base_quat" objtype="site" objname="base_imu"/>
    <gyro name="base_gyro" site="base_imu"/>
    <accelerometer name="base_accel" site="base_imu"/>
  </sensor>
</mujoco>
