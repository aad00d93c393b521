"""Software in the loop: the C firmware core (sim.firmware) flies the twin.

Each control period the twin's virtual sensors are sampled live (sim.sensor_stream, the same
sensor models as the batch path), the raw counts go into the core's input struct, the bytes
the ground station sent (MAVLink: its HEARTBEAT, MANUAL_CONTROL from the scenario's reference
table at the command rate, the arm command until acknowledged) go into the core's radio side,
one ``rc_tick`` runs, its telemetry frames go back to the ground station, and its two current
setpoints go to the drive chain for the next period. Nothing here decides a current: that is
all C. While the scenario's link is down, no byte passes either way.

Timing (sim/mega_timing.py, ``[firmware] timing_scale``): by default the Mega's delays sit
between the twin and the core, so the loop is flown as the flight image will fly it: the IMU
truth passes the MPU-6050's DLPF at every twin tick (1 ms), the setpoint of the sample taken
at t applies from t + the sample-to-setpoint time, quantised and lagged as the ESCON resolves
its PWM set value. ``timing_scale = 0`` is the old ideal loop: the sample taken at the start of
the period, its setpoint applied for the whole period at once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from protocol._generated import spherebench as mavlink
from protocol.codec import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    MANUAL_SPEED_FULL_SCALE_MPS,
    manual_control_from,
)
from sim.firmware import (
    MODES,
    OUTPUT_FLOATS,
    STEER_MODES,
    FirmwareCore,
    escon_full_scale,
    params_of,
    steer_full_scale,
)
from sim.imu_calibration import six_position_params
from sim.mega_timing import ImuLowPass, MegaTiming, SetpointPath
from sim.scenario import Scenario, ScenarioError, Schedule
from sim.sensor_stream import SensorStream
from sim.sensors import ImuSpec
from sim.twin import Twin

TELEMETRY_COLUMNS = (
    "fw_mode", "fw_speed_mps", "fw_speed_ref_mps", "fw_forward_deg", "fw_forward_cmd_deg",
    "fw_lateral_deg", "fw_lateral_joint_deg", "fw_lateral_ref_deg", "fw_pack_v", "fw_pack_a",
    "fw_heading_deg", "fw_yaw_rate_dps", "fw_yaw_rate_ref_dps", "fw_calib_state",
    "fw_heading_ref_deg",
)  # fmt: skip
_SRC = {name: i for i, name in enumerate(OUTPUT_FLOATS)}


ARM_RETRY_S = 0.5
ROVER_SIGNING_LINK_ID = 1
"""The link id the rover signs its own frames with (the ground station's are 0)."""


def _signing_key(path: str) -> bytes | None:
    """The key of ``[firmware] signing_key_file`` (protocol.signing.load_key_file: one-line
    SigningKeyError when unusable), None when signing is off."""
    if not path:
        return None
    from protocol.signing import load_key_file

    return load_key_file(path)


class GroundLink(Protocol):
    """The far side of the rover's radio: a scripted operator in lockstep runs, a modelled
    air link, or a live ground station over Zenoh. Times are simulated seconds."""

    def to_rover(self, now: float) -> bytes:
        """Bytes that reach the rover's radio by ``now``."""
        ...

    def from_rover(self, data: bytes, now: float) -> None:
        """Bytes the rover's radio sent at ``now``."""
        ...

    def summary(self) -> dict:
        """What the link saw, for the run's JSON summary."""
        ...


class ScriptedOperator:
    """The ground station a scenario stands in for, speaking MAVLink: a GCS HEARTBEAT at 1 Hz,
    MANUAL_CONTROL (dead-man held) from the reference table at ``command_period``, and
    MAV_CMD_COMPONENT_ARM_DISARM every 0.5 s until the rover acknowledges it.

    The table's third column is the steering reference in degrees (yaw rate, deg/s, or the
    lateral angle, deg, by the firmware's steer_mode); ``steer_full_scale`` is what
    MANUAL_CONTROL y = +-1000 means in radians (the firmware's yaw_rate_max_rad_s or
    lateral_max_rad)."""

    def __init__(
        self,
        reference: Schedule,
        command_period_s: float,
        steer_full_scale: float,
        target: int,
        signing_key: bytes | None = None,
        upload_params: dict[str, float] | None = None,
    ) -> None:
        """``signing_key``: sign every frame (MAVLink v2, link 0) with it, the timestamp kept
        on simulated time (10 µs units since t = 0), so a run stays reproducible.
        ``upload_params``: PARAM_SET these (MAVLink names, e.g. ACC_OFF_X) once at the start,
        as a ground station uploads a unit's stored calibration to a board it cannot flash."""
        self.reference = reference
        self.period = command_period_s
        self.steer_full_scale = steer_full_scale
        self.target = target
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = 1
            self.mav.signing.sign_outgoing = True
        self._uploads = dict(upload_params or {})
        self._next_manual = 0.0
        self._next_heartbeat = 0.0
        self._next_arm = 0.0
        self.armed_at: float | None = None
        self.received: dict[str, int] = {}
        self.bad_frames = 0
        self._pending = bytearray()
        self._names = {mid: cls.msgname for mid, cls in mavlink.mavlink_map.items()}

    def to_rover(self, now: float) -> bytes:
        """What the ground station sends at ``now`` (s)."""
        mav, out = self.mav, bytearray()
        if mav.signing.sign_outgoing:  # never behind the rover's clock (replay window)
            mav.signing.timestamp = max(mav.signing.timestamp, round(now * 1e5) + 1)
        if now >= self._next_heartbeat - 1e-9:
            self._next_heartbeat += 1.0
            out += mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            ).pack(mav)
        for name, value in self._uploads.items():
            out += mav.param_set_encode(
                self.target, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
            ).pack(mav)
        self._uploads.clear()
        if self.armed_at is None and now >= self._next_arm - 1e-9:
            self._next_arm = now + ARM_RETRY_S
            out += mav.command_long_encode(
                self.target, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
            ).pack(mav)
        if now >= self._next_manual - 1e-9:
            self._next_manual += self.period
            speed, steer_deg = self.reference.at(now)
            out += manual_control_from(
                speed, math.radians(steer_deg), self.steer_full_scale, True, self.target
            ).pack(mav)
        return bytes(out)

    def from_rover(self, data: bytes, now: float) -> None:
        """Telemetry from the rover at ``now`` (s). Frames are counted by their v2 header
        (decoding every telemetry frame in Python would cost more than the firmware tick);
        COMMAND_ACK frames are decoded in full, CRC checked, to learn when arming took."""
        buf = self._pending
        buf += data
        i = 0
        while True:
            start = buf.find(b"\xfd", i)
            if start < 0 or len(buf) - start < 12:
                i = len(buf) if start < 0 else start
                break
            end = start + 12 + buf[start + 1] + (13 if buf[start + 2] & 1 else 0)
            if end > len(buf):
                i = start
                break
            msgid = buf[start + 7] | buf[start + 8] << 8 | buf[start + 9] << 16
            name = self._names.get(msgid)
            if name is None:
                self.bad_frames += 1
                i = start + 1  # not a frame start after all: resynchronise
                continue
            self.received[name] = self.received.get(name, 0) + 1
            if msgid == mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
                self._on_ack(bytes(buf[start:end]), now)
            i = end
        del buf[:i]

    def summary(self) -> dict:
        """Frames received by type, bad frames, and when the arm command was accepted."""
        return {
            "frames_down": dict(sorted(self.received.items())),
            "bad_frames_down": self.bad_frames,
            "armed_at_s": self.armed_at,
        }

    def _on_ack(self, frame: bytes, now: float) -> None:
        for msg in self.mav.parse_buffer(frame) or ():
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
            elif (
                msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
                and msg.result == mavlink.MAV_RESULT_ACCEPTED
                and self.armed_at is None
            ):
                self.armed_at = now


class ClosedLoopPilot:
    """Runs the firmware core at its own period inside the twin's tick loop."""

    def __init__(
        self,
        scenario: Scenario,
        twin: Twin,
        ground: GroundLink | None = None,
        wrap_operator: Callable[[GroundLink], GroundLink] | None = None,
    ) -> None:
        """``ground`` is the far side of the radio; by default the scenario's scripted
        operator (reference table, command rate) behind the scenario's ``[radio]``.
        ``wrap_operator`` wraps that operator before the air link (e.g. a ground station's
        mission log, which records what reaches the ground)."""
        fw = scenario.firmware
        self.core = FirmwareCore({**unit_calibration(scenario, twin), **dict(fw.params),
                                  "tick_s": fw.tick})  # fmt: skip
        key = _signing_key(fw.signing_key_file)
        if key is not None:  # its own frames as link 1; the ground station's are link 0
            self.core.enable_signing(key, link_id=ROVER_SIGNING_LINK_ID)
        self.stream = SensorStream(twin.sensors, fw.tick)
        self.timing = MegaTiming(
            scale=fw.timing_scale,
            dlpf_cfg=fw.dlpf_cfg,
            compute_delay_s=fw.compute_delay_s,
            escon_tau_s=fw.escon_tau_s,
            full_scale_a=escon_full_scale(params_of(self.core.params)),
        )
        self._lpf = None if self.timing.ideal else ImuLowPass(self.timing, twin.tick_s)
        self._path = None if self.timing.ideal else SetpointPath(self.timing)
        self.every = max(1, round(fw.tick / twin.tick_s))
        adc_rate = twin.sensors.adc_model.spec.rate_hz
        self.adc_every = max(1, round(1.0 / (adc_rate * fw.tick)))
        self._check_reference(scenario)
        if ground is None:
            ground = ScriptedOperator(
                Schedule(scenario.drive.reference),
                scenario.drive.command_period,
                self.steer_full_scale,
                self.core.system_id,
                signing_key=key,
            )
            if wrap_operator is not None:
                ground = wrap_operator(ground)
            if scenario.radio.model == "nrf24":
                from sim.air_link import AirLink, link_from

                seed = int(np.random.SeedSequence(scenario.seed).generate_state(1)[0])
                ground = AirLink(ground, link_from(scenario.radio, seed), self.core.system_id)
        self.ground: GroundLink = ground
        self.link_down = scenario.drive.link_down
        if twin.record_sensors:
            raise ValueError(
                "the firmware samples the sensors live: build the twin with "
                "record_sensors=False (closed_loop_twin does)"
            )
        idx = twin.sensor_truth_index
        self._imu_idx = np.asarray(idx[:12])
        self._enc_idx = np.asarray(idx[12:14])
        self._truth = np.empty(12)
        self._n_ticks = 0
        self._n_control = 0
        self.setpoint = (0.0, 0.0)
        self.bytes_up = self.bytes_down = self.bytes_lost = 0
        self.mode_changes: list[tuple[float, str]] = []
        self._mode = -1

    @property
    def steer_mode(self) -> str:
        """The firmware's steering mode: "yaw_rate" or "lateral"."""
        return STEER_MODES[round(self.core.params.steer_mode)]

    @property
    def steer_full_scale(self) -> float:
        """MANUAL_CONTROL y = +-1000 in the firmware's steering units, rad/s or rad."""
        return steer_full_scale(params_of(self.core.params))

    def _check_reference(self, scenario: Scenario) -> None:
        """Refuse, before running, a reference the core would refuse in flight (it would then
        see no valid command and go to failsafe)."""
        lateral = self.steer_mode == "lateral"
        name, unit = ("lateral_max_rad", "deg") if lateral else ("yaw_rate_max_rad_s", "deg/s")
        limit = math.degrees(self.steer_full_scale)
        for t, v, steer in scenario.drive.reference:
            if abs(v) > MANUAL_SPEED_FULL_SCALE_MPS + 1e-6:
                raise ScenarioError(
                    f"[drive] reference at t = {t:g} s: {v:g} m/s is beyond MANUAL_CONTROL's "
                    f"+-{MANUAL_SPEED_FULL_SCALE_MPS:g} m/s (the joystick's full scale)"
                )
            if abs(steer) > limit + 1e-6:
                raise ScenarioError(
                    f"[drive] reference at t = {t:g} s: {steer:g} {unit} is beyond the "
                    f"firmware's {name} {limit:.1f} {unit} under steer_mode {self.steer_mode!r} "
                    f"(lower it, or raise [firmware.params] {name})"
                )

    def _link_up(self, t: float) -> bool:
        return not any(a <= t < b for a, b in self.link_down)

    def setpoint_for_tick(self, twin: Twin) -> tuple[float, float]:
        """The motor current setpoints (A) for the twin's next tick: the mean of what the
        ESCONs are asked for over it."""
        if self._lpf is not None:
            np.take(twin.data.sensordata, self._imu_idx, out=self._truth)
            self._lpf.update(self._truth)
        if self._n_ticks % self.every == 0:
            self._control(twin)
        self._n_ticks += 1
        if self._path is not None:
            return self._path.applied(twin.now, twin.tick_s)
        return self.setpoint

    def _control(self, twin: Twin) -> None:
        core = self.core
        t = twin.now
        sd = twin.data.sensordata
        if self._lpf is not None:
            self.stream.imu_into(self._lpf.out, core.inputs_i16)
        else:
            np.take(sd, self._imu_idx, out=self._truth)
            self.stream.imu_into(self._truth, core.inputs_i16)
        self.stream.encoders_into(sd[self._enc_idx], core.encoders)
        fresh = self._n_control % self.adc_every == 0
        if fresh:
            self.stream.adc_into(twin.battery.voltage, twin.pack_current, core.adc)
        t_us = round(t * 1e6) & 0xFFFFFFFF
        core.t_us[0] = t_us
        link_up = self._link_up(t)
        up = self.ground.to_rover(t)
        if link_up:
            core.link_rx(up, t_us)
            self.bytes_up += len(up)
        else:
            self.bytes_lost += len(up)
        core.tick(fresh)
        down = core.link_tx(t_us)
        if link_up:
            self.ground.from_rover(down, t)
            self.bytes_down += len(down)
        else:
            self.bytes_lost += len(down)
        self._n_control += 1
        c = core.currents
        self.setpoint = (float(c[0]), float(c[1]))
        mode = core.outputs.mode
        if self._path is not None:  # drv_escon: enable pin low only while disarmed
            self._path.command(self.setpoint, t, enabled=MODES[mode] != "disarmed")
        if mode != self._mode:
            self._mode = mode
            self.mode_changes.append((t, MODES[mode]))

    def link_summary(self) -> dict:
        """What crossed the radio: bytes each way, bytes lost while the link was down, the
        frames the ground station received by type, and when the arm command was accepted."""
        return {
            "bytes_up": self.bytes_up,
            "bytes_down": self.bytes_down,
            "bytes_lost": self.bytes_lost,
            **self.ground.summary(),
        }

    def telemetry(self, out: np.ndarray) -> None:
        """The firmware's view now, TELEMETRY_COLUMNS (SI units, degrees where named)."""
        e = self.core.estimates
        deg = 180.0 / math.pi
        out[0] = self.core.outputs.mode
        out[1] = e[_SRC["speed_mps"]]
        out[2] = e[_SRC["speed_ref_mps"]]
        out[3] = e[_SRC["forward_rad"]] * deg
        out[4] = e[_SRC["forward_cmd_rad"]] * deg
        out[5] = e[_SRC["lateral_rad"]] * deg
        out[6] = e[_SRC["lateral_joint_rad"]] * deg
        out[7] = e[_SRC["lateral_ref_rad"]] * deg
        out[8] = e[_SRC["pack_v"]]
        out[9] = e[_SRC["pack_a"]]
        out[10] = e[_SRC["heading_rad"]] * deg
        out[11] = e[_SRC["yaw_rate_rad_s"]] * deg
        out[12] = e[_SRC["yaw_rate_ref_rad_s"]] * deg
        out[13] = self.core.outputs.calib_state
        out[14] = e[_SRC["heading_ref_rad"]] * deg


MAVLINK_PARAM_IDS = {
    f"accel_{kind}_{axis}": f"ACC_{kind.upper()}_{axis.upper()}"
    for kind in ("off", "scl")
    for axis in "xyz"
}
"""The stored-calibration parameters under their MAVLink ids (firmware/src/rc_link.c)."""


def unit_calibration(scenario: Scenario, twin: Twin) -> dict[str, float]:
    """The twin unit's stored box-accelerometer calibration as firmware parameters (by
    rc_params name; [firmware] accel_calibration, sim/imu_calibration.py; empty for none or
    ideal sensors): its own seeded draw, so the sensor streams are untouched."""
    if scenario.firmware.accel_calibration != "six_position" or not scenario.sensors.noise:
        return {}  # ideal sensors have nothing to calibrate
    imu = twin.sensors.imu_models["differential"]
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 0x6CA1]))
    return six_position_params(imu.bias_accel_m_s2, imu.scale_error_accel, rng)


def closed_loop_twin(scenario: Scenario) -> Twin:
    """A twin whose IMUs are polled at the firmware's control rate (the MPU-6050 registers
    are read once per tick) and sampled live by the pilot, not recorded in batches, for
    ``drive.mode = "closed-loop"``."""
    return Twin(scenario, imu=ImuSpec(rate_hz=1.0 / scenario.firmware.tick), record_sensors=False)
