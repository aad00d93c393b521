"""The ground station's core: one object that turns downlink bytes into state, estimates,
telemetry and log records, and operator input into uplink bytes.

No sockets and no wall clock: the caller (groundstation.app over Zenoh, spherebench.commands.replay
from a log) passes the bytes and ``now`` (ground time, s, monotonic). Everything it holds is
optional except the session: a replay has no input, a test may have no view or log.

Data path per downlink chunk: MavCodec (CRC, framing) -> for each rover frame: mission log,
MAVLink forwarder, session (link state, arming), vehicle state, the pendulum filter, the
battery estimator (SB_MOTORS) -> the view at DISPLAY_PERIOD_S of rover time. Per ``step``:
input -> session -> uplink bytes -> mission log. Events (session, battery warnings, bridge)
go to the view's text log and to ``on_event`` (the terminal).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from groundstation.input.base import OperatorInput
from groundstation.vehicle import VehicleState
from protocol.codec import ROVER_SYSTEM_ID, MavCodec, split_frames

PART_NAMES = {
    "log": "mission log",
    "forward": "MAVLink forwarding",
    "pendulum": "pendulum estimator",
    "battery": "battery estimator",
    "view": "Rerun view",
}
DISPLAY_PERIOD_S = 0.1
"""Rover time between two samples sent to the view (10 Hz: what a person can read)."""


class Log(Protocol):
    """Where every frame goes (protocol.mission_log.MissionLogWriter)."""

    def write(self, t_us: int, frame: bytes) -> None:
        """One frame received or sent at ``t_us`` (µs since 1970)."""
        ...


@dataclass
class Event:
    """Something the operator must see: ground time (s, monotonic), level ("info" | "warn" |
    "error"), and the rover's own time (s since its boot, the latest sample's) when known."""

    t: float
    level: str
    text: str
    rover_time_s: float | None = None


@dataclass
class EstimatorScore:
    """Running error of the ground pendulum estimate against the twin's truth (twin only)."""

    n: int = 0
    sum_sq: float = 0.0
    max_abs: float = 0.0

    def add(self, err_rad: float) -> None:
        """One error sample, rad."""
        self.n += 1
        self.sum_sq += err_rad * err_rad
        self.max_abs = max(self.max_abs, abs(err_rad))

    @property
    def rms_deg(self) -> float | None:
        """RMS error, deg (None before any sample)."""
        return math.degrees(math.sqrt(self.sum_sq / self.n)) if self.n else None

    @property
    def max_deg(self) -> float | None:
        """Largest error, deg (None before any sample)."""
        return math.degrees(self.max_abs) if self.n else None


def _utc(wall_us: int) -> str:
    """ISO 8601 UTC (ms) of a wall-clock time in µs since 1970."""
    import datetime as dt

    t = dt.datetime.fromtimestamp(wall_us / 1e6, tz=dt.UTC)
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


@dataclass
class StationParts:
    """The optional parts of a ground station (None: not used)."""

    input: Any = None  # groundstation.input.base.InputSource
    view: Any = None  # groundstation.rerun_view view
    log: Any = None  # protocol.mission_log.MissionLogWriter
    forward: Any = None  # groundstation.mavlink_out.MavlinkOut
    pendulum: Any = None  # estimator.pendulum filter (on_message / estimate)
    battery: Any = None  # estimator.battery.BatteryEstimator
    on_event: Callable[[Event], None] | None = None
    wall_us: Callable[[float], int] = field(default=lambda now: round(now * 1e6))


class GroundStation:
    """The ground station's logic (see the module docstring)."""

    def __init__(self, session: Any, parts: StationParts | None = None) -> None:
        """``session``: groundstation.session.GcsSession (or None for a listen-only replay)."""
        self.session = session
        self.parts = parts or StationParts()
        self.quit_requested = False
        """True once the operator asked to quit (a confirmed q): the loop ends, then the exit
        stop runs (groundstation.app.ZenohGroundStation.stop_rover)."""
        self.last_input: OperatorInput | None = None
        """The operator's last input sample (the status line shows what is commanded)."""
        self.codec = MavCodec()
        self.vehicle = VehicleState()
        self.score = EstimatorScore()
        self.events: list[Event] = []
        self.battery_estimate: Any = None
        self.frames_up = 0
        self.frames_down = 0
        self.foreign_frames = 0
        self.truth_samples = 0
        self._next_display: float | None = None
        self._warned = {"low": False, "critical": False}
        self.failed_parts: dict[str, str] = {}

    # --- downlink -----------------------------------------------------------------------

    def on_downlink(self, data: bytes, now: float) -> None:
        """Bytes from the bridge (gcs/rx) received at ground time ``now`` (s)."""
        p = self.parts
        for msg in self.codec.feed(data):
            frame = bytes(msg.get_msgbuf())
            if p.log is not None:
                self.guard("log", p.log.write, p.wall_us(now), frame)
            if msg.get_srcSystem() != ROVER_SYSTEM_ID:
                self.foreign_frames += 1
                continue
            self.frames_down += 1
            if p.forward is not None:
                self.guard("forward", p.forward.forward, frame)
            if self.session is not None:
                self.session.on_message(msg, now)
            self.vehicle.on_message(msg, now)
            if p.pendulum is not None:
                self.guard("pendulum", p.pendulum.on_message, msg)
            if p.battery is not None and msg.get_type() == "SB_MOTORS":
                self.guard("battery", self._battery, msg)
            self.guard("view", self._display)
        self._drain_session_events(now)

    def guard(self, part: str, fn: Callable[..., Any], *args: Any) -> Any:
        """Call into an optional part; if it fails, say so once and drive on without it (a
        full disk or a viewer that went away must not stop the ground station)."""
        try:
            return fn(*args)
        except Exception as exc:
            name = PART_NAMES[part]
            setattr(self.parts, part, None)
            self.failed_parts[part] = f"{type(exc).__name__}: {exc}"
            self.event(self.vehicle.time_s or 0.0, "error", f"{name} stopped: {exc}")
            return None

    def _battery(self, msg: Any) -> None:
        est = self.parts.battery.on_message(msg)
        if est is None:
            return
        self.battery_estimate = est
        for level in ("low", "critical"):
            on = bool(getattr(est, level))
            if on != self._warned[level]:
                self._warned[level] = on
                state = "on" if on else "cleared"
                self.event(est.t, "warn" if on else "info", f"battery {level} warning {state}")

    def on_truth(self, truth: dict[str, float]) -> None:
        """A twin/truth sample (bus.truth.parse_truth): scores the pendulum filter's
        estimate at the truth's time (forward and lateral errors both count)."""
        self.truth_samples += 1
        f = self.parts.pendulum
        if f is None or self.vehicle.time_s is None or truth["t"] > self.vehicle.time_s + 0.2:
            return  # no estimate yet, or truth ahead of the telemetry (in flight)
        e = f.estimate(truth["t"])
        if e is None or not math.isfinite(e.forward_rad):
            return
        self.score.add(e.forward_rad - truth["forward"])
        self.score.add(e.lateral_rad - truth["lateral"])

    def _display(self) -> None:
        view, v = self.parts.view, self.vehicle
        if (view is None and self.parts.forward is None) or v.time_s is None:
            return
        if self._next_display is not None and v.time_s < self._next_display:
            return
        self._next_display = v.time_s + DISPLAY_PERIOD_S
        t = v.time_s
        est = self.parts.pendulum.estimate(t) if self.parts.pendulum is not None else None
        if view is None:
            view = _NoView()
        view.log_pose(
            t, v.x_m, v.y_m, v.yaw_rad or 0.0, v.pitch_rad or 0.0,
            est.forward_rad if est is not None else (v.forward_rad or 0.0),
            est.lateral_rad if est is not None else (v.lateral_rad or 0.0),
        )  # fmt: skip
        series: dict[str, float] = {}
        _put(series, "speed_ref_mps", v.speed_ref_mps)
        _put(series, "speed_mps", v.speed_mps)
        _put(series, "lateral_ref_deg", _deg(v.lateral_ref_rad))
        _put(series, "lateral_deg", _deg(v.lateral_rad))
        _put(series, "forward_deg", _deg(v.forward_rad))
        if est is not None:
            _put(series, "lateral_est_deg", _deg(est.lateral_rad))
            _put(series, "forward_est_deg", _deg(est.forward_rad))
        if v.current_a is not None:
            _put(series, "current1_a", v.current_a[0] if v.current_a[0] is not None else None)
            _put(series, "current2_a", v.current_a[1] if v.current_a[1] is not None else None)
        if v.setpoint_a is not None and v.current_a is None:
            _put(series, "current1_a", v.setpoint_a[0])
            _put(series, "current2_a", v.setpoint_a[1])
        _put(series, "pack_v", v.pack_v)
        b = self.battery_estimate
        if b is not None and math.isfinite(b.soc):
            _put(series, "soc_pct", 100.0 * b.soc)
            if math.isfinite(b.remaining_s):
                _put(series, "remaining_min", b.remaining_s / 60.0)
        if self.session is not None:
            _put(series, "link_quality_pct", self.session.link_quality_pct)
        view.log_series(t, **series)
        fwd = self.parts.forward
        if fwd is not None:  # x forward / y left at the start -> north / east, z down
            fwd.send_local_position(round(t * 1000), v.x_m, -v.y_m)

    # --- uplink -------------------------------------------------------------------------

    def step(self, now: float) -> bytes:
        """Read the input and run the session at ground time ``now`` (s); the frames to send
        (also written to the log)."""
        if self.session is None:
            return b""
        inp = self.parts.input.poll(now) if self.parts.input is not None else None
        if inp is not None:
            self.last_input = inp
            self.quit_requested = self.quit_requested or inp.quit
        out = self.session.tick(now, inp)
        self._drain_session_events(now)
        if out and self.parts.log is not None:
            self.guard("log", self._log_uplink, out, now)
        return out

    def pendulum_now(self) -> tuple[float, float] | None:
        """(forward, lateral) pendulum angles (rad, world frame) at the rover's latest time:
        the ground filter's estimate, else the firmware's own (SB_PENDULUM), else None."""
        v = self.vehicle
        if v.time_s is None:
            return None
        est = None
        if self.parts.pendulum is not None:
            est = self.guard("pendulum", self.parts.pendulum.estimate, v.time_s)
        if est is not None:
            return est.forward_rad, est.lateral_rad
        if v.forward_rad is not None and v.lateral_rad is not None:
            return v.forward_rad, v.lateral_rad
        return None

    def _log_uplink(self, data: bytes, now: float) -> None:
        t_us = self.parts.wall_us(now)
        for frame in split_frames(data):  # our own frames: whole, in order
            self.parts.log.write(t_us, frame)
            self.frames_up += 1

    # --- events -------------------------------------------------------------------------

    def event(self, t: float, level: str, text: str) -> None:
        """Record one event and pass it to the view and the terminal."""
        ev = Event(t, level, text, self.vehicle.time_s)
        self.events.append(ev)
        view = self.parts.view
        if view is not None and self.vehicle.time_s is not None:
            try:
                view.log_event(self.vehicle.time_s, level, text)
            except Exception:  # the view fails on its next sample too, and is dropped there
                pass
        if self.parts.on_event is not None:
            self.parts.on_event(ev)

    def _drain_session_events(self, now: float) -> None:
        if self.session is None:
            return
        for ev in self.session.drain_events():
            self.event(now, ev.level, ev.text)

    # --- summary ------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Distance, top speed, estimator RMS (twin only), charge used, remaining time."""
        v, b = self.vehicle, self.battery_estimate
        return {
            "rover_time_s": v.time_s,
            "mode": v.mode_name,
            "distance_m": v.distance_m,
            "top_speed_mps": v.top_speed_mps,
            "position_m": [v.x_m, v.y_m],
            "estimator": {
                "rms_deg": self.score.rms_deg,
                "max_deg": self.score.max_deg,
                "samples": self.score.n // 2,
                "truth": "twin/truth" if self.truth_samples else "none (no twin)",
            },
            "battery": None
            if b is None
            else {
                "soc_pct": 100.0 * b.soc,
                "charge_used_ah": b.charge_used_ah,
                "remaining_min": b.remaining_s / 60.0 if math.isfinite(b.remaining_s) else None,
                "remaining_nominal_min": b.remaining_nominal_s / 60.0,
                "low": b.low,
                "critical": b.critical,
            },
            "link": None if self.session is None else self.session.summary(),
            "frames": {
                "up": self.frames_up,
                "down": self.frames_down,
                "foreign": self.foreign_frames,
                "by_type": dict(v.frames),
                "bad_crc": self.codec.bad_crc,
            },
            "failed_parts": dict(self.failed_parts),
            "events": [
                {
                    "t": e.t,
                    "utc": _utc(self.parts.wall_us(e.t)),
                    "rover_time_s": e.rover_time_s,
                    "level": e.level,
                    "text": e.text,
                }
                for e in self.events
            ],
        }


class _NoView:
    """Stands in for the view when only the forwarder wants the display-rate samples."""

    def log_pose(self, *args: float) -> None:
        """Nothing."""

    def log_series(self, t: float, **values: float) -> None:
        """Nothing."""


def _deg(x: float | None) -> float | None:
    return None if x is None else math.degrees(x)


def _put(d: dict[str, float], key: str, value: float | None) -> None:
    if value is not None and math.isfinite(value):
        d[key] = float(value)
