"""The default MAVLink traffic between the rover and the ground station: which message, how big
on the wire, how often, which way.

``down`` is rover -> ground (telemetry), ``up`` is ground -> rover (commands). Frame bytes are
MAVLink v2 unsigned: 10 header bytes + payload + 2 CRC bytes = 12 + payload, with the payload at
its full length (v2 truncates trailing zero bytes, so real frames can be shorter: this is the
worst case). Payload sizes: common.xml without extension fields (HEARTBEAT 9, MANUAL_CONTROL 11,
SYS_STATUS 31, BATTERY_STATUS 36, ATTITUDE 28, RADIO_STATUS 9, COMMAND_LONG 33, COMMAND_ACK 3)
and protocol/spherebench.xml (SB_*).

Rates: HEARTBEAT 1 Hz both ways (the MAVLink convention) and MANUAL_CONTROL 25 Hz
(QGroundControl's default joystick rate), from docs/reference.md; the rover's streams at
the rates the rover issue set (raw IMUs and encoders at 25 Hz, motors and estimates at 10 Hz,
controller state at 5 Hz, status at 1 Hz). COMMAND_LONG / COMMAND_ACK (arming) go on demand
and are not part of the steady load.
"""

from __future__ import annotations

from dataclasses import dataclass

MAVLINK2_OVERHEAD = 12  # bytes: 0xFD, len, incompat, compat, seq, sysid, compid, msgid[3], crc[2]
DOWN = "down"  # rover -> ground station
UP = "up"  # ground station -> rover


@dataclass(frozen=True)
class Stream:
    """One message stream: ``frame_bytes`` on the wire, sent ``rate_hz`` times a second."""

    name: str
    frame_bytes: int
    rate_hz: float
    direction: str
    source: str

    @property
    def payload_bytes(self) -> int:
        """MAVLink payload (bytes): the frame without its 12 bytes of v2 framing."""
        return self.frame_bytes - MAVLINK2_OVERHEAD

    @property
    def bytes_per_s(self) -> float:
        """Steady load of this stream (B/s)."""
        return self.frame_bytes * self.rate_hz


def _s(name: str, payload: int, rate_hz: float, direction: str, source: str) -> Stream:
    return Stream(name, MAVLINK2_OVERHEAD + payload, rate_hz, direction, source)


_CONV = "MAVLink convention (docs/reference.md)"
_ROVER = "rover telemetry set (issue 4)"

# The default telemetry set: (message, frame bytes, rate Hz, direction).
DEFAULT_STREAMS: tuple[Stream, ...] = (
    _s("HEARTBEAT", 9, 1.0, UP, _CONV),
    _s("MANUAL_CONTROL", 11, 25.0, UP, "QGroundControl default joystick rate (docs/reference.md)"),
    _s("HEARTBEAT", 9, 1.0, DOWN, _CONV),
    _s("SYS_STATUS", 31, 1.0, DOWN, _ROVER),
    _s("BATTERY_STATUS", 36, 1.0, DOWN, _ROVER),
    _s("ATTITUDE", 28, 10.0, DOWN, _ROVER),
    _s("RADIO_STATUS", 9, 1.0, DOWN, _ROVER),
    _s("SB_IMU_PENDULUM", 16, 25.0, DOWN, _ROVER),
    _s("SB_IMU_DIFFERENTIAL", 16, 25.0, DOWN, _ROVER),
    _s("SB_ENCODERS", 12, 25.0, DOWN, _ROVER),
    _s("SB_MOTORS", 17, 10.0, DOWN, _ROVER),
    _s("SB_PENDULUM", 20, 10.0, DOWN, _ROVER),
    _s("SB_CONTROL", 17, 5.0, DOWN, _ROVER),
)

# Sent on demand (arming and disarming), not part of the steady load.
ON_DEMAND: tuple[Stream, ...] = (
    _s("COMMAND_LONG", 33, 0.0, UP, "on demand"),
    _s("COMMAND_ACK", 3, 0.0, DOWN, "on demand"),
)


def load_bytes_per_s(streams: tuple[Stream, ...] = DEFAULT_STREAMS, direction: str = "") -> float:
    """Steady load (B/s) of ``streams`` in one direction (``up``/``down``), or both if empty."""
    if direction not in ("", UP, DOWN):
        raise ValueError(f"direction must be {UP!r}, {DOWN!r} or empty, got {direction!r}")
    return sum(s.bytes_per_s for s in streams if direction in ("", s.direction))


def frames_per_s(streams: tuple[Stream, ...] = DEFAULT_STREAMS, direction: str = "") -> float:
    """Frames per second of ``streams`` in one direction, or both if ``direction`` is empty."""
    return sum(s.rate_hz for s in streams if direction in ("", s.direction))
