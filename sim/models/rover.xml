<!--
  Pendulum-driven spherical rover (thesis "Advances in the Development of a Spherical Rover for
  Planetary Exploration - Part 2", Politecnico di Torino). Masses, COM offsets and inertias from
  table 4.1 (SI units, inertia about each body's COM). Frame: x forward, y left (main shaft), z up.

  Kinematic chain (section 4.5.2):
    shell (free) -> differential (hinge about the main shaft, y) -> pendulum (hinge about x)
    the electronics box is welded to the differential, l_e = 0.0656 m above the centre.
  Joint signs follow docs/twin.md (conventions): pendulum_forward > 0 swings the pendulum
  towards +x, pendulum_lateral > 0 tilts it towards +y.

  Differential (eq. 2.1-2.2, section 4.2): each motor drives one lateral shaft through a belt
  (shaft 2 reversed by its belt) and an 81:1 GP 42 C gearhead. In motor angles:
    motor1 = N (forward + lateral),  motor2 = N (forward - lateral),  N = 81
  so same-sign motor motion swings the pendulum, opposite-sign motion tilts it. Each chain is a
  fixed tendon whose length is the motor shaft angle (rad); the actuator force is the motor
  shaft torque after the chain efficiencies (N m), computed by sim/drive.py.

  Joint armature = reflected rotor inertia: both motors see every joint with N^2, so
  armature = 2 * J_rotor * N^2 = 2 * 1.51e-5 kg m^2 * 81^2 = 0.198 kg m^2
  (RE 40 rotor 142 g cm^2 + GP 42 C gearhead 9.1 g cm^2, maxon catalogue).
-->
<mujoco model="sphere_rover">
  <compiler angle="radian" autolimits="true"/>
  <!-- noslip iterations make the (soft) sliding, torsional and rolling friction hold without
       creep: without them a rover at rest on a slope creeps under torques far below mu_roll N.
       The elliptic cone is the twin's contact law: sliding, torsion and rolling share one
       friction budget (docs/twin.md "The contact law"). Gravity: table 4.1's 9.80665 m/s^2. -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" noslip_iterations="1"
          gravity="0 0 -9.80665"/>

  <default>
    <default class="rover">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
      <site group="3" size="0.01"/>
      <!-- The one place that sets shell-ground contact: priority 1 makes these parameters win
           over any terrain geom. friction = [sliding, torsional (m), rolling (m)]; the rolling
           length 0.002 m is a rolling-resistance coefficient of 0.008 on R = 0.25 m. The
           torsional 0.005 m is the default of the scenario key [physics] torsional_friction,
           which the scene builder (sim/scene.py) writes over it. -->
      <default class="shell_contact">
        <geom contype="1" conaffinity="0" group="0" condim="6" priority="1"
              friction="1.0 0.005 0.002" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      </default>
      <!-- Gearhead/bearing viscous loss at the joints (N m s/rad). -->
      <default class="drive_joint">
        <joint type="hinge" armature="0.198" damping="0.05"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="shell" pos="0 0 0.25" childclass="rover">
      <freejoint name="shell_free"/>
      <inertial pos="0 0 0" mass="3.65323" diaginertia="0.13944067 0.11423049 0.13945906"/>
      <geom name="shell" class="shell_contact" type="sphere" size="0.25" rgba="0.7 0.85 1 0.25"/>
      <site name="shell_center" pos="0 0 0"/>
      <geom name="main_shaft" type="capsule" fromto="0 -0.24 0 0 0.24 0" size="0.0075"
            rgba="0.6 0.6 0.6 1"/>

      <body name="differential" pos="0 0 0">
        <joint name="pendulum_forward" class="drive_joint" axis="0 -1 0"/>
        <inertial pos="0 0 0" mass="1.78945" diaginertia="0.0018684208 0.0094530743 0.010584618"/>
        <geom name="differential_box" type="box" size="0.05 0.06 0.04" rgba="0.8 0.5 0.2 1"/>
        <site name="imu_differential" pos="0.03 0 0.02"/>

        <body name="electronics" pos="0 0 0.0656">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0025510392 0.0064659447 0.0075883762"/>
          <geom name="electronics_box" type="box" size="0.06 0.05 0.02" rgba="0.2 0.6 0.2 1"/>
        </body>

        <body name="pendulum" pos="0 0 0">
          <joint name="pendulum_lateral" class="drive_joint" axis="1 0 0" range="-0.5236 0.5236"/>
          <inertial pos="0 0 -0.133643612" mass="15.44337"
                    diaginertia="0.11835826 0.088903298 0.14946337"/>
          <geom name="pendulum_mass" type="box" pos="0 0 -0.1336" size="0.09 0.07 0.05"
                rgba="0.3 0.3 0.35 1"/>
          <site name="imu_pendulum" pos="0 0.02 -0.12"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="motor1_chain">
      <joint joint="pendulum_forward" coef="81"/>
      <joint joint="pendulum_lateral" coef="81"/>
    </fixed>
    <fixed name="motor2_chain">
      <joint joint="pendulum_forward" coef="81"/>
      <joint joint="pendulum_lateral" coef="-81"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="motor1" tendon="motor1_chain" gear="1"/>
    <motor name="motor2" tendon="motor2_chain" gear="1"/>
  </actuator>

  <sensor>
    <gyro name="imu_pendulum_gyro" site="imu_pendulum"/>
    <accelerometer name="imu_pendulum_accel" site="imu_pendulum"/>
    <gyro name="imu_differential_gyro" site="imu_differential"/>
    <accelerometer name="imu_differential_accel" site="imu_differential"/>
    <jointpos name="pendulum_forward_pos" joint="pendulum_forward"/>
    <jointvel name="pendulum_forward_vel" joint="pendulum_forward"/>
    <jointpos name="pendulum_lateral_pos" joint="pendulum_lateral"/>
    <jointvel name="pendulum_lateral_vel" joint="pendulum_lateral"/>
    <tendonpos name="motor1_angle" tendon="motor1_chain"/>
    <tendonpos name="motor2_angle" tendon="motor2_chain"/>
    <tendonvel name="motor1_speed" tendon="motor1_chain"/>
    <tendonvel name="motor2_speed" tendon="motor2_chain"/>
    <framepos name="shell_pos" objtype="site" objname="shell_center"/>
    <framelinvel name="shell_linvel" objtype="site" objname="shell_center"/>
    <frameangvel name="shell_angvel" objtype="site" objname="shell_center"/>
  </sensor>
</mujoco>
