"""What the ground station's MAVLink session (groundstation.session) tells the operator: its
status for the screen and the events for the screen and the log."""

from __future__ import annotations

from dataclasses import dataclass

LINK_STATES = ("connected", "degraded", "lost")
"""The link as the session judges it, best first."""


@dataclass(frozen=True)
class SessionEvent:
    """Something the operator should see and the log should keep."""

    t_s: float
    """When, on the session's clock, s."""
    level: str
    """"info", "warning" or "error"."""
    text: str


@dataclass(frozen=True)
class SessionStatus:
    """The session's view now, for the screen."""

    link_state: str
    """One of LINK_STATES."""
    rover_mode: str | None
    """Firmware mode from the last rover HEARTBEAT (None before one)."""
    rover_armed: bool | None
    """MAV_MODE_FLAG_SAFETY_ARMED of the last rover HEARTBEAT (None before one)."""
    heartbeat_age_s: float | None
    """Time since the last rover HEARTBEAT, s."""
    loss_fraction: float
    """Rover frames missing over the last LOSS_WINDOW_S (0..1)."""
    pending_command: str | None
    """"arm", "disarm", "estop" or "kill" while it waits for its ACK."""
    rssi: int | None
    """RADIO_STATUS rssi of the last one seen (None before one)."""
    remrssi: int | None
    frames_received: int
    """Rover frames seen."""
    frames_missing: int
    """Rover frames inferred lost from sequence gaps."""
