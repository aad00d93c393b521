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

The file's tables are checked by pydantic models (the ranges are declared once, on their
fields) and the first problem, in the order of the file's tables, is raised as a one-line
MappingError naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails

from groundstation.input.base import MAX_LATERAL_DEG, InputError, read_toml
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

MAPPINGS_DIR = Path(__file__).resolve().parents[1] / "mappings"
DEFAULT_MAPPING = MAPPINGS_DIR / "gamepad.toml"
"""The mapping used when none is named: an Xbox-layout gamepad under SDL."""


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


Index = Annotated[int, Field(strict=True, ge=0)]
"""An SDL axis or button index (an integer, not a bool)."""
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite TOML integer or float (not a bool), read as a float."""
Deadband = Annotated[Number, Field(ge=0.0, lt=1.0)]
Expo = Annotated[Number, Field(ge=0.0, le=1.0)]


class _Table(BaseModel):
    """A table of the mapping file: every key known and every key given."""

    model_config = ConfigDict(extra="forbid")


class _SpeedTable(_Table):
    """[speed]: the axis read as the speed reference, m/s."""

    axis: Index
    max_mps: Annotated[Number, Field(gt=0.0, le=MANUAL_SPEED_FULL_SCALE_MPS)]
    deadband: Deadband
    expo: Expo
    invert: Annotated[bool, Field(strict=True)]


class _LateralTable(_Table):
    """[lateral]: the axis read as the lateral joint angle reference, degrees."""

    axis: Index
    max_deg: Annotated[Number, Field(gt=0.0, le=MAX_LATERAL_DEG)]
    deadband: Deadband
    expo: Expo
    invert: Annotated[bool, Field(strict=True)]


class _ButtonsTable(_Table):
    """[buttons]: role -> SDL button index, each button used once."""

    enable: Index
    arm: Index
    disarm: Index
    estop: Index

    @model_validator(mode="after")
    def _all_different(self) -> _ButtonsTable:
        seen: dict[int, str] = {}
        for role, index in self.model_dump().items():
            if index in seen:
                raise ValueError(f"[buttons] {role} is button {index}, already {seen[index]}")
            seen[index] = role
        return self


class _MappingFile(_Table):
    """The whole file; [lateral] may not reuse the speed axis."""

    name: Annotated[str, Field(strict=True)]
    speed: _SpeedTable
    lateral: _LateralTable
    buttons: _ButtonsTable

    @field_validator("lateral")
    @classmethod
    def _not_the_speed_axis(cls, lateral: _LateralTable, info: ValidationInfo) -> _LateralTable:
        speed = info.data.get("speed")  # absent when [speed] itself is bad
        if speed is not None and lateral.axis == speed.axis:
            raise ValueError(f"[lateral] axis is the speed axis too ({speed.axis})")
        return lateral


BUTTON_ROLES = tuple(_ButtonsTable.model_fields)
"""The button roles, in the order of the [buttons] table: enable, arm, disarm, estop."""


def _order(err: ErrorDetails, data: dict[str, Any]) -> tuple[tuple[int, int], ...]:
    """Sort key putting first the problem a reader meets first: in each table its unknown keys
    (in file order), then its missing keys, then its entries (in field order)."""
    key: list[tuple[int, int]] = []
    table: Any = data
    model: Any = _MappingFile
    loc = err["loc"]
    for depth, part in enumerate(loc):
        fields = list(model.model_fields)
        last = depth == len(loc) - 1
        if last and err["type"] == "extra_forbidden":
            key.append((0, list(table).index(part)))
        elif last and err["type"] == "missing":
            key.append((1, fields.index(part)))
        else:
            key.append((2, fields.index(part)))
        if not last:
            table, model = table[part], model.model_fields[part].annotation
    return tuple(key)


def _range(field: FieldInfo, value: float) -> str:
    """``must be ...`` for a number outside the field's declared range."""
    bound = {
        name: getattr(m, name)
        for m in field.metadata
        for name in ("ge", "gt", "le", "lt")
        if hasattr(m, name)
    }
    if "gt" in bound and value == bound["gt"]:
        return f"must be > {bound['gt']:g}"
    top = f"< {bound['lt']:g}" if "lt" in bound else f"<= {bound['le']:g}"
    return f"must be >= {bound.get('ge', bound.get('gt')):g} and {top}, got {value:g}"


def _message(err: ErrorDetails) -> str:
    """The one line (without the file) for a pydantic error on the mapping file."""
    if err["type"] == "value_error":  # the cross-entry checks above say the whole line
        return str(err["ctx"]["error"])
    loc, value = err["loc"], err["input"]
    model: Any = _MappingFile
    prefix = ""
    if len(loc) == 2:
        model, prefix = model.model_fields[loc[0]].annotation, f"[{loc[0]}] "
    key = str(loc[-1])
    if err["type"] == "extra_forbidden":
        return f"{prefix}{key} is not a mapping key (known: {', '.join(model.model_fields)})"
    if err["type"] == "missing":
        return f"{prefix}{key} is missing"
    field = model.model_fields[key]
    kind = field.annotation
    if isinstance(kind, type) and issubclass(kind, BaseModel):
        return f"[{key}] must be a table"
    where = f"{prefix}{key}"
    if kind is str:
        return f"{where} must be a string"
    if kind is bool:
        return f"{where} must be true or false, got {value!r}"
    if kind is int:
        return f"{where} must be an index >= 0, got {value!r}"
    if err["type"] in ("float_type", "finite_number"):
        return f"{where} must be a number, got {value!r}"
    return f"{where} {_range(field, value)}"


def parse_mapping(data: dict[str, Any], origin: str) -> JoystickMapping:
    """A JoystickMapping from a parsed TOML table; ``origin`` names it in errors. Raises
    MappingError (one line naming the key) for an unknown, missing or bad entry."""
    try:
        table = _MappingFile.model_validate(data)
    except ValidationError as exc:
        first = min(exc.errors(), key=lambda err: _order(err, data))
        raise MappingError(f"mapping {origin}: {_message(first)}") from None
    sp, lat = table.speed, table.lateral
    return JoystickMapping(
        name=table.name,
        speed=AxisMap(sp.axis, sp.max_mps, sp.deadband, sp.expo, sp.invert),
        lateral=AxisMap(lat.axis, lat.max_deg, lat.deadband, lat.expo, lat.invert),
        buttons=table.buttons.model_dump(),
        origin=origin,
    )


def load_mapping(path: str | Path) -> JoystickMapping:
    """Read and check a mapping file. Raises MappingError (one line) when it is missing, not
    TOML, or has a bad entry."""
    p = Path(path)
    hint = f"give an existing file (e.g. {DEFAULT_MAPPING})"
    data = read_toml(p, "mapping", hint, MappingError)
    return parse_mapping(data, str(p))
