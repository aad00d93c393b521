<?xml version="1.0"?>
<!--
  spherebench MAVLink v2 dialect: the pendulum-driven spherical rover and its ground station.
  Standard messages wherever one fits (common.xml): HEARTBEAT (MAV_TYPE_GROUND_ROVER),
  MANUAL_CONTROL (joypad), COMMAND_LONG/COMMAND_ACK (MAV_CMD_COMPONENT_ARM_DISARM), SYS_STATUS,
  BATTERY_STATUS, ATTITUDE (the shell), RADIO_STATUS (NRF24 link quality), PARAM_* (the
  firmware's rc_params table). The messages below carry what common.xml has no place for: the
  raw sensor samples and the firmware's own estimates, each sized so that one frame (payload +
  12 bytes of v2 framing) fits one 32-byte NRF24 packet.

  MANUAL_CONTROL mapping (the pitch and roll sticks of a QGC joystick):
    x: speed reference, +-1000 = +-2.5 m/s (+ = forward)
    y: lateral angle reference (pendulum to main shaft), +-1000 = +- the lateral limit
       (firmware parameter lateral_max_rad), + = towards +y (left)
    z, r: unused (0)
    buttons: SB_MANUAL_BUTTON bits
  Frames: x forward, y left along the main shaft, z up (docs/twin.md, conventions).
  Message ids: 52500-52599 (not used by any dialect pymavlink ships).
-->
<mavlink>
  <include>common.xml</include>
  <enums>
    <enum name="SB_MANUAL_BUTTON" bitmask="true">
      <description>MANUAL_CONTROL.buttons bits understood by the rover.</description>
      <entry value="1" name="SB_MANUAL_BUTTON_ENABLE">
        <description>Dead-man: while clear, the rover treats x and y as 0 (brakes to a stop, pendulum centred).</description>
      </entry>
    </enum>
    <enum name="SB_FIRMWARE_MODE">
      <description>Operating mode of the rover's firmware core (rc_mode in firmware/include/rover_core.h).</description>
      <entry value="0" name="SB_FIRMWARE_MODE_CALIBRATING">
        <description>Boot: averaging gyro offsets, motors off, arming refused.</description>
      </entry>
      <entry value="1" name="SB_FIRMWARE_MODE_DISARMED">
        <description>Motors off (zero current).</description>
      </entry>
      <entry value="2" name="SB_FIRMWARE_MODE_ARMED">
        <description>Speed and lateral control running.</description>
      </entry>
      <entry value="3" name="SB_FIRMWARE_MODE_FAILSAFE">
        <description>No valid command: braking to 0 m/s, disarms once still.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52500" name="SB_IMU_PENDULUM">
      <description>Raw MPU-6050 sample of the IMU on the pendulum, as read from its registers (sensor frame: x forward, y left, z up with the pendulum hanging). 16 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sample time since firmware boot.</field>
      <field type="int16_t" name="xacc">Specific force x, raw LSB (AFS_SEL = 1: 8192 LSB/g; +1 g on z at rest).</field>
      <field type="int16_t" name="yacc">Specific force y, raw LSB (8192 LSB/g).</field>
      <field type="int16_t" name="zacc">Specific force z, raw LSB (8192 LSB/g).</field>
      <field type="int16_t" name="xgyro">Angular rate x, raw LSB (FS_SEL = 1: 65.5 LSB/(deg/s)).</field>
      <field type="int16_t" name="ygyro">Angular rate y, raw LSB (65.5 LSB/(deg/s)).</field>
      <field type="int16_t" name="zgyro">Angular rate z, raw LSB (65.5 LSB/(deg/s)).</field>
    </message>
    <message id="52501" name="SB_IMU_DIFFERENTIAL">
      <description>Raw MPU-6050 sample of the IMU on the differential box (sensor frame: x forward, y left along the main shaft, z up with the pendulum hanging; the box turns with the pendulum's forward swing, not with the shell). 16 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sample time since firmware boot.</field>
      <field type="int16_t" name="xacc">Specific force x, raw LSB (AFS_SEL = 1: 8192 LSB/g; +1 g on z at rest).</field>
      <field type="int16_t" name="yacc">Specific force y, raw LSB (8192 LSB/g).</field>
      <field type="int16_t" name="zacc">Specific force z, raw LSB (8192 LSB/g).</field>
      <field type="int16_t" name="xgyro">Angular rate x, raw LSB (FS_SEL = 1: 65.5 LSB/(deg/s)).</field>
      <field type="int16_t" name="ygyro">Angular rate y, raw LSB (65.5 LSB/(deg/s)).</field>
      <field type="int16_t" name="zgyro">Angular rate z, raw LSB (65.5 LSB/(deg/s)).</field>
    </message>
    <message id="52502" name="SB_ENCODERS">
      <description>Quadrature counts of both pendulum motors (HEDL 5540: 2000 counts per motor turn; free-running int32, wrapping). motor1 = 81 (forward + lateral) and motor2 = 81 (forward - lateral) in joint turns. 12 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sample time since firmware boot.</field>
      <field type="int32_t" name="motor1">Motor 1 shaft counts (+ = forward torque direction).</field>
      <field type="int32_t" name="motor2">Motor 2 shaft counts (+ = forward torque direction).</field>
    </message>
    <message id="52503" name="SB_MOTORS">
      <description>Motor current setpoints sent to both ESCON drivers, and the pack as the ADC sees it. 17 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time of the control tick since firmware boot.</field>
      <field type="int16_t" name="setpoint1" units="cA">Motor 1 current setpoint (+ = forward torque).</field>
      <field type="int16_t" name="setpoint2" units="cA">Motor 2 current setpoint (+ = forward torque).</field>
      <field type="int16_t" name="current1" units="cA">Motor 1 current from the ESCON's analog monitor; INT16_MAX when not measured.</field>
      <field type="int16_t" name="current2" units="cA">Motor 2 current from the ESCON's analog monitor; INT16_MAX when not measured.</field>
      <field type="uint16_t" name="pack_voltage" units="mV">Pack voltage (ADC through the 1/8 divider).</field>
      <field type="int16_t" name="pack_current" units="cA">Pack current (ACS712; + = discharge).</field>
      <field type="uint8_t" name="mode" enum="SB_FIRMWARE_MODE">Firmware mode after this tick.</field>
    </message>
    <message id="52504" name="SB_PENDULUM">
      <description>The firmware's estimates of the pendulum and the shell (world frame, docs/twin.md). 20 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time of the estimate since firmware boot.</field>
      <field type="float" name="forward" units="rad">Pendulum-assembly forward angle from the downward vertical (+ = swung towards the heading).</field>
      <field type="float" name="lateral" units="rad">Pendulum lateral angle out of the forward-vertical plane (+ = towards +y).</field>
      <field type="float" name="lateral_joint" units="rad">Pendulum-to-main-shaft lateral joint angle from the encoders (+ = towards +y).</field>
      <field type="float" name="speed" units="m/s">Shell-centre speed along the heading (+ = forward).</field>
    </message>
    <message id="52505" name="SB_CONTROL">
      <description>What the firmware's controllers are aiming at. 17 bytes of payload.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time of the control tick since firmware boot.</field>
      <field type="float" name="speed_ref" units="m/s">Prefiltered speed reference in force.</field>
      <field type="float" name="lateral_ref" units="rad">Prefiltered lateral joint angle reference in force.</field>
      <field type="float" name="forward_cmd" units="rad">Pendulum forward angle the speed loop asks for.</field>
      <field type="uint8_t" name="saturated">1 when the current limit clipped this tick's demand.</field>
    </message>
  </messages>
</mavlink>
