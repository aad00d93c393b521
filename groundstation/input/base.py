"""What the operator asks for, whatever the device: the OperatorInput value, the InputSource
protocol every device implements, the InputError family and ``read_toml`` for the devices
that read a file.

Only stdlib here: the devices (groundstation.input.joystick, .keyboard, .script) import this
module and nothing else of the package; the factory (groundstation.input) imports the devices.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

MAX_LATERAL_DEG = 90.0
"""Largest lateral reference a mapping or a script may ask for, degrees (the session clamps to
the rover's limit)."""


class InputError(ValueError):
    """An input device or file cannot be used; the message is one line naming the problem and
    the fix (the CLI prints it and exits 2). ``reason`` is the problem alone, without the fix
    (for messages that combine two failures)."""

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason if reason is not None else message


class NoJoystickError(InputError):
    """No joystick at the asked index (the keyboard or a script can stand in)."""


def read_toml(path: str | Path, what: str, hint: str, error: type[InputError]) -> dict:
    """The TOML table of the ``what`` file ``path`` ("mapping", "script"); ``error`` (one
    line, ending in ``hint`` when the file cannot be read) when it is missing or not TOML."""
    import tomllib

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{what} {p}: cannot read it ({exc.strerror}): {hint}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {p}: not valid TOML ({exc})") from None


@dataclass(frozen=True)
class OperatorInput:
    """One sample of the operator's intent.

    ``arm``, ``disarm``, ``estop`` and ``kill`` are edges: True in exactly one sample per
    press. E-STOP is a controlled stop (IEC 60204-1 category 1: the rover brakes to still,
    holds, then its motors go off); kill cuts the motors at once (category 0: it coasts).
    ``enable`` is the dead-man: while it is False the rover is told speed 0 and lateral 0
    whatever the references say.
    """

    speed_mps: float = 0.0
    """Speed reference, m/s (+ = forward)."""
    lateral_deg: float = 0.0
    """Lateral joint angle reference, degrees (+ = towards +y, left)."""
    enable: bool = False
    """Dead-man held."""
    arm: bool = False
    """Arm pressed since the last sample."""
    disarm: bool = False
    """Disarm pressed since the last sample."""
    estop: bool = False
    """Emergency stop (controlled: brake, hold, then motors off) pressed since the last sample."""
    kill: bool = False
    """Kill (motors off at once; the rover coasts) pressed since the last sample."""
    quit: bool = False
    """Quit asked for (and confirmed) since the last sample: the ground station stops and
    disarms the rover, then exits."""
    source: str = ""
    """Which device made it ("joystick", "keyboard", "script")."""


class InputSource(Protocol):
    """A device the operator drives with. ``poll`` never blocks and never raises for a device
    that was opened; a device that goes away reads as neutral (dead-man released)."""

    def poll(self, now_s: float) -> OperatorInput:
        """The operator's intent at ``now_s`` (s, the caller's monotonic clock)."""
        ...

    def close(self) -> None:
        """Release the device (restore the terminal, close the joystick)."""
        ...

    def describe(self) -> str:
        """One line saying what the device is and how to drive it."""
        ...
