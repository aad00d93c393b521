"""Joystick mapping files: which axis is the speed and which the lateral reference, how each is
shaped (deadband, expo, inversion, full scale), and which buttons arm, disarm, stop and hold
the dead-man. Pure: parsing takes the TOML text's table, shaping takes numbers.

File format (every key checked; see groundstation/mappings/gamepad.toml)::

    name = "..."                 # shown to the operator
    [speed]                      # axis -> speed reference
    axis = 1                     # SDL axis index
    max_mps = 1.5                # reference at full deflection, m/s (<= 2.5, MANUAL_CONTROL's)
    deadband = 0.08              # |raw| at or below it reads 0 (0 <= deadband < 1)
    expo = 0.3                   # 0 linear .. 1 cubic
    invert = true                # SDL reads stick-up as negative
    [lateral]                    # axis -> lateral joint angle reference
    axis = 3
    max_deg = 25.0               # reference at full deflection, degrees (+ = left)
    deadband = 0.08
    expo = 0.2
    invert = true                # stick right (+raw) is a right (-) lateral angle
    [buttons]                    # SDL button indices, all different
    enable = 4                   # dead-man: held while driving
    arm = 7
    disarm = 6
    estop = 1

Shaping of a raw axis value r in [-1, 1] (clamped): x = -r if inverted; inside the deadband
0, outside it rescaled so it still reaches +-1, ``x' = sign(x) (|x| - d) / (1 - d)``; then the
usual RC expo ``y = (1 - e) x' + e x'^3``; the reference is ``y * max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.operator_input import InputError, read_toml
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

MAPPINGS_DIR = Path(__file__).resolve().parent / "mappings"
DEFAULT_MAPPING = MAPPINGS_DIR / "gamepad.toml"
"""The mapping used when none is named: an Xbox-layout gamepad under SDL."""

MAX_LATERAL_DEG = 90.0
"""Largest lateral full scale a mapping may ask for (the session clamps to the rover's limit)."""

BUTTON_ROLES = ("enable", "arm", "disarm", "estop")


class MappingError(InputError):
    """A mapping file is unreadable or has a bad entry (one line naming file and key)."""


def shape_axis(raw: float, deadband: float, expo: float, invert: bool) -> float:
    """A raw axis value (-1..1, clamped; NaN reads 0) shaped to -1..1: inversion, deadband
    with rescaling, then expo ``(1 - e) x + e x^3`` (see the module docstring)."""
    if not math.isfinite(raw):
        return 0.0
    x = max(-1.0, min(1.0, raw))
    if invert:
        x = -x
    mag = abs(x)
    if mag <= deadband:
        return 0.0
    x = math.copysign((mag - deadband) / (1.0 - deadband), x)
    return (1.0 - expo) * x + expo * x**3


@dataclass(frozen=True)
class AxisMap:
    """One joystick axis mapped to a reference."""

    axis: int
    """SDL axis index."""
    full_scale: float
    """Reference at full deflection (m/s for speed, degrees for lateral)."""
    deadband: float
    """Raw |value| at or below which the axis reads 0 (0..<1)."""
    expo: float
    """Expo blend, 0 (linear) .. 1 (cubic)."""
    invert: bool
    """Negate the raw value first."""

    def value(self, raw: float) -> float:
        """The reference for a raw axis value (-1..1): shape_axis x full_scale."""
        return shape_axis(raw, self.deadband, self.expo, self.invert) * self.full_scale


@dataclass(frozen=True)
class JoystickMapping:
    """A parsed mapping file."""

    name: str
    speed: AxisMap
    """Axis -> speed reference, m/s."""
    lateral: AxisMap
    """Axis -> lateral joint angle reference, degrees."""
    buttons: dict[str, int]
    """Role (BUTTON_ROLES) -> SDL button index."""
    origin: str
    """Where it came from (the file path), for messages."""

    @property
    def max_axis(self) -> int:
        """Highest axis index the mapping uses."""
        return max(self.speed.axis, self.lateral.axis)

    @property
    def max_button(self) -> int:
        """Highest button index the mapping uses."""
        return max(self.buttons.values())


def _fail(origin: str, where: str, problem: str) -> MappingError:
    return MappingError(f"mapping {origin}: {where} {problem}")


def _check_keys(origin: str, where: str, table: dict[str, Any], allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise _fail(
                origin, f"{where}{key}", f"is not a mapping key (known: {', '.join(allowed)})"
            )
    for key in allowed:
        if key not in table:
            raise _fail(origin, f"{where}{key}", "is missing")


def _number(origin: str, where: str, value: Any, lo: float, hi: float, hi_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(origin, where, f"must be a number, got {value!r}")
    bad = value < lo or (value >= hi if hi_open else value > hi)
    if bad:
        top = f"< {hi:g}" if hi_open else f"<= {hi:g}"
        raise _fail(origin, where, f"must be >= {lo:g} and {top}, got {value:g}")
    return float(value)


def _index(origin: str, where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _fail(origin, where, f"must be an index >= 0, got {value!r}")
    return value


def _axis(origin: str, section: str, table: Any, scale_key: str, scale_max: float) -> AxisMap:
    if not isinstance(table, dict):
        raise _fail(origin, f"[{section}]", "must be a table")
    _check_keys(origin, f"[{section}] ", table, ("axis", scale_key, "deadband", "expo", "invert"))
    full = _number(origin, f"[{section}] {scale_key}", table[scale_key], 0.0, scale_max, False)
    if full <= 0.0:
        raise _fail(origin, f"[{section}] {scale_key}", "must be > 0")
    if not isinstance(table["invert"], bool):
        raise _fail(
            origin, f"[{section}] invert", f"must be true or false, got {table['invert']!r}"
        )
    return AxisMap(
        axis=_index(origin, f"[{section}] axis", table["axis"]),
        full_scale=full,
        deadband=_number(origin, f"[{section}] deadband", table["deadband"], 0.0, 1.0, True),
        expo=_number(origin, f"[{section}] expo", table["expo"], 0.0, 1.0, False),
        invert=table["invert"],
    )


def parse_mapping(data: dict[str, Any], origin: str) -> JoystickMapping:
    """A JoystickMapping from a parsed TOML table; ``origin`` names it in errors. Raises
    MappingError (one line naming the key) for an unknown, missing or bad entry."""
    _check_keys(origin, "", data, ("name", "speed", "lateral", "buttons"))
    if not isinstance(data["name"], str):
        raise _fail(origin, "name", "must be a string")
    speed = _axis(origin, "speed", data["speed"], "max_mps", MANUAL_SPEED_FULL_SCALE_MPS)
    lateral = _axis(origin, "lateral", data["lateral"], "max_deg", MAX_LATERAL_DEG)
    if speed.axis == lateral.axis:
        raise _fail(origin, "[lateral] axis", f"is the speed axis too ({speed.axis})")
    table = data["buttons"]
    if not isinstance(table, dict):
        raise _fail(origin, "[buttons]", "must be a table")
    _check_keys(origin, "[buttons] ", table, BUTTON_ROLES)
    buttons = {role: _index(origin, f"[buttons] {role}", table[role]) for role in BUTTON_ROLES}
    seen: dict[int, str] = {}
    for role, index in buttons.items():
        if index in seen:
            raise _fail(origin, f"[buttons] {role}", f"is button {index}, already {seen[index]}")
        seen[index] = role
    return JoystickMapping(data["name"], speed, lateral, buttons, origin)


def load_mapping(path: str | Path) -> JoystickMapping:
    """Read and check a mapping file. Raises MappingError (one line) when it is missing, not
    TOML, or has a bad entry."""
    p = Path(path)
    hint = f"give an existing file (e.g. {DEFAULT_MAPPING})"
    data = read_toml(p, "mapping", hint, MappingError)
    return parse_mapping(data, str(p))
