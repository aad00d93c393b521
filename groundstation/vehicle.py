"""What the ground station knows about the rover: the latest telemetry, decoded into SI values.

Pure: decoded pymavlink messages in (``on_message``), values out; no I/O, no wall clock. Every
value carries the rover's sample time (``time_boot_ms`` of the message it came from, in s
since firmware boot), kept apart from when the ground received it.

The path is dead-reckoned on the ground from the firmware's speed estimate (SB_PENDULUM.speed,
shell-centre speed along the heading) and heading (ATTITUDE.yaw, integrated gyro: it drifts,
the rover has no magnetometer), by the trapezoid rule in rover time. A gap in the telemetry
longer than MAX_DR_GAP_S is bridged at the last speed for at most that long, so a dropped
stretch shortens the path rather than inventing one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from protocol._generated import spherebench as mavlink
from protocol.codec import FIRMWARE_MODES

MAX_DR_GAP_S = 0.5
"""Longest telemetry gap (s, rover time) the dead reckoning integrates across."""
_NOT_MEASURED = 0x7FFF  # SB_MOTORS.current1/2 when the ESCON monitor is not read

MODE_NAMES = dict(enumerate(FIRMWARE_MODES))
"""SB_FIRMWARE_MODE value -> name."""


@dataclass
class VehicleState:
    """The rover as its telemetry describes it (SI units; angles in rad; times in s of rover
    time unless named ``*_rx``). ``None`` until the message carrying the value has arrived."""

    time_s: float | None = None  # latest sample time seen, s since firmware boot
    mode: int | None = None  # SB_FIRMWARE_MODE from the HEARTBEAT's custom_mode
    armed: bool = False  # MAV_MODE_FLAG_SAFETY_ARMED of the last HEARTBEAT
    heartbeat_rx: float | None = None  # ground time of the last rover HEARTBEAT, s
    speed_mps: float | None = None  # shell-centre speed along the heading (SB_PENDULUM)
    forward_rad: float | None = None  # firmware's pendulum forward angle (SB_PENDULUM)
    lateral_rad: float | None = None  # firmware's pendulum lateral angle (SB_PENDULUM)
    lateral_joint_rad: float | None = None  # lateral joint angle from the encoders
    speed_ref_mps: float | None = None  # prefiltered speed reference in force (SB_CONTROL)
    lateral_ref_rad: float | None = None  # prefiltered lateral joint reference (SB_CONTROL)
    forward_cmd_rad: float | None = None  # forward angle the speed loop asks for
    saturated: bool = False  # the current limit clipped the last control tick
    setpoint_a: tuple[float, float] | None = None  # motor current setpoints (SB_MOTORS), A
    current_a: tuple[float | None, float | None] | None = None  # measured motor currents, A
    pack_v: float | None = None  # pack voltage as the rover's ADC reads it, V
    pack_a: float | None = None  # pack current, A (+ = discharge)
    pack_t: float | None = None  # sample time of pack_v / pack_a, s
    roll_rad: float | None = None  # shell: lean of the main shaft (ATTITUDE.roll)
    pitch_rad: float | None = None  # shell: spin angle about the shaft (ATTITUDE.pitch)
    yaw_rad: float | None = None  # heading, integrated gyro (ATTITUDE.yaw)
    battery_remaining_pct: int | None = None  # the rover's own BATTERY_STATUS figure, %
    rssi: int | None = None  # RADIO_STATUS.rssi (rover side)
    remrssi: int | None = None  # RADIO_STATUS.remrssi
    rx_errors: int | None = None  # RADIO_STATUS.rxerrors
    x_m: float = 0.0  # dead-reckoned position, m (start = origin, +x = initial heading)
    y_m: float = 0.0
    distance_m: float = 0.0  # path length travelled, m
    top_speed_mps: float = 0.0  # largest |speed| seen, m/s
    frames: dict[str, int] = field(default_factory=dict)  # messages decoded, by name
    _dr_t: float | None = None
    _dr_v: float = 0.0
    _dr_yaw: float = 0.0

    @property
    def mode_name(self) -> str:
        """The firmware mode as a word ("unknown" before the first HEARTBEAT)."""
        return MODE_NAMES.get(self.mode, "unknown") if self.mode is not None else "unknown"

    def on_message(self, msg: Any, now_rx: float | None = None) -> None:
        """Take one decoded message from the rover; ``now_rx``: ground receive time (s) of
        the frame, only kept for the HEARTBEAT. Messages of other systems are ignored by the
        caller (the session checks sysids)."""
        name = msg.get_type()
        self.frames[name] = self.frames.get(name, 0) + 1
        handler = _HANDLERS.get(name)
        if handler is not None:
            handler(self, msg, now_rx)

    def _sample_time(self, msg: Any) -> float:
        t = msg.time_boot_ms * 1e-3
        if self.time_s is None or t > self.time_s:
            self.time_s = t
        return t

    def _dead_reckon(self, t: float, v: float) -> None:
        if self._dr_t is not None:
            dt = t - self._dr_t
            if dt <= 0.0:
                return
            if dt > MAX_DR_GAP_S:
                dt = MAX_DR_GAP_S
                v = self._dr_v
            mean_v = 0.5 * (v + self._dr_v)
            self.x_m += mean_v * dt * math.cos(self._dr_yaw)
            self.y_m += mean_v * dt * math.sin(self._dr_yaw)
            self.distance_m += abs(mean_v) * dt
        self._dr_t, self._dr_v = t, v
        if self.yaw_rad is not None:
            self._dr_yaw = self.yaw_rad


def _heartbeat(s: VehicleState, m: Any, now_rx: float | None) -> None:
    s.mode = int(m.custom_mode)
    s.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    s.heartbeat_rx = now_rx


def _pendulum(s: VehicleState, m: Any, _: float | None) -> None:
    t = s._sample_time(m)
    s.speed_mps, s.forward_rad = float(m.speed), float(m.forward)
    s.lateral_rad, s.lateral_joint_rad = float(m.lateral), float(m.lateral_joint)
    s.top_speed_mps = max(s.top_speed_mps, abs(s.speed_mps))
    s._dead_reckon(t, s.speed_mps)


def _control(s: VehicleState, m: Any, _: float | None) -> None:
    s._sample_time(m)
    s.speed_ref_mps, s.lateral_ref_rad = float(m.speed_ref), float(m.lateral_ref)
    s.forward_cmd_rad, s.saturated = float(m.forward_cmd), bool(m.saturated)


def _motors(s: VehicleState, m: Any, _: float | None) -> None:
    s.pack_t = s._sample_time(m)
    s.setpoint_a = (m.setpoint1 * 0.01, m.setpoint2 * 0.01)
    s.current_a = tuple(None if c == _NOT_MEASURED else c * 0.01 for c in (m.current1, m.current2))
    s.pack_v, s.pack_a = m.pack_voltage * 1e-3, m.pack_current * 0.01


def _attitude(s: VehicleState, m: Any, _: float | None) -> None:
    s._sample_time(m)
    s.roll_rad, s.pitch_rad, s.yaw_rad = float(m.roll), float(m.pitch), float(m.yaw)


def _battery(s: VehicleState, m: Any, _: float | None) -> None:
    s.battery_remaining_pct = int(m.battery_remaining)


def _radio(s: VehicleState, m: Any, _: float | None) -> None:
    s.rssi, s.remrssi, s.rx_errors = int(m.rssi), int(m.remrssi), int(m.rxerrors)


_HANDLERS = {
    "HEARTBEAT": _heartbeat,
    "SB_PENDULUM": _pendulum,
    "SB_CONTROL": _control,
    "SB_MOTORS": _motors,
    "ATTITUDE": _attitude,
    "BATTERY_STATUS": _battery,
    "RADIO_STATUS": _radio,
}
