"""Scripted operator input for headless runs: a TOML file of timed references and presses.

Format (every key checked; times in s from the script's start, which is the first poll)::

    duration = 30.0                  # optional: finished() after it (default: last time + 1 s)
    reference = [                    # [t, speed_mps, lateral_deg], each held until the next
      [0.0, 0.0, 0.0],               # (0 before the first row); times strictly increasing
      [2.0, 1.0, 0.0],
    ]
    enable = [[1.5, 27.0]]           # dead-man held for t_from <= t < t_to
    arm = [1.0]                      # press times (each an edge in exactly one sample)
    disarm = [28.0]
    estop = []                       # controlled stop: brake to still, hold, disarm
    kill = []                        # motors off at once

Speeds are within +-2.5 m/s (MANUAL_CONTROL's full scale), lateral references within +-90 deg
(the session clamps to the rover's limit). ``parse_script`` is pure (a pydantic model checks
the table; the ranges are declared once, on its fields); ScriptInput reads the file and keeps
the clock origin.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from pydantic_core import ErrorDetails

from groundstation.input.base import MAX_LATERAL_DEG, InputError, OperatorInput, read_toml
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

SOURCE = "script"
SCRIPTS_DIR = Path(__file__).resolve().parents[1] / "scripts"
PRESS_KINDS = ("arm", "disarm", "estop", "kill")
KEYS = ("duration", "reference", "enable", *PRESS_KINDS)


class ScriptError(InputError):
    """A script file is unreadable or has a bad entry (one line naming file and entry)."""


@dataclass(frozen=True)
class Script:
    """A parsed script (times in s from its start)."""

    reference: tuple[tuple[float, float, float], ...]
    """(t, speed_mps, lateral_deg) rows, t strictly increasing."""
    enable: tuple[tuple[float, float], ...]
    """[t_from, t_to) windows with the dead-man held."""
    presses: dict[str, tuple[float, ...]]
    """PRESS_KINDS -> sorted press times."""
    duration: float
    """Length of the script, s."""

    def references_at(self, t: float) -> tuple[float, float]:
        """(speed m/s, lateral deg) in force at ``t`` (0, 0 before the first row)."""
        times = [row[0] for row in self.reference]
        k = bisect.bisect_right(times, t) - 1
        if k < 0:
            return 0.0, 0.0
        return self.reference[k][1], self.reference[k][2]

    def enabled_at(self, t: float) -> bool:
        """Whether the dead-man is held at ``t``."""
        return any(a <= t < b for a, b in self.enable)

    def pressed_in(self, kind: str, after: float, upto: float) -> bool:
        """Whether a ``kind`` press falls in (after, upto]."""
        return any(after < p <= upto for p in self.presses[kind])


Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite TOML integer or float (not a bool), read as a float."""
Seconds = Annotated[Number, Field(ge=0.0)]
"""A time from the script's start, s."""
SpeedMps = Annotated[Number, Field(ge=-MANUAL_SPEED_FULL_SCALE_MPS, le=MANUAL_SPEED_FULL_SCALE_MPS)]
LateralDeg = Annotated[Number, Field(ge=-MAX_LATERAL_DEG, le=MAX_LATERAL_DEG)]


class _ScriptFile(BaseModel):
    """The script file's table, its fields in the order they are checked (KEYS lists them in
    the order the format gives them)."""

    model_config = ConfigDict(extra="forbid")

    reference: list[tuple[Seconds, SpeedMps, LateralDeg]] = []
    enable: list[tuple[Seconds, Seconds]] = []
    arm: list[Seconds] = []
    disarm: list[Seconds] = []
    estop: list[Seconds] = []
    kill: list[Seconds] = []
    duration: Annotated[Number, Field(gt=0.0)] | None = None

    @field_validator("reference")
    @classmethod
    def _times_increase(cls, rows: list[tuple[float, float, float]]) -> list:
        for i in range(1, len(rows)):
            if rows[i][0] <= rows[i - 1][0]:
                raise ValueError(
                    f"reference[{i}] time {rows[i][0]:g} s is not after the row before"
                )
        return rows

    @field_validator("enable")
    @classmethod
    def _windows_end_after_they_start(cls, rows: list[tuple[float, float]]) -> list:
        for i, (a, b) in enumerate(rows):
            if b <= a:
                raise ValueError(f"enable[{i}] t_to {b:g} s must be after t_from {a:g} s")
        return rows


_COLUMNS = {"reference": ("time", "speed_mps", "lateral_deg"), "enable": ("t_from", "t_to")}
"""The names of a row's numbers, for messages."""
_RANGES = {
    "speed_mps": "must be within +-{:g} m/s",
    "lateral_deg": "must be within +-{:g} deg",
    "duration": "must be > {:g} s",
}
"""What a number out of its range must be; every other number is a time."""
_NOT_A_NUMBER = ("float_type", "finite_number")
_NOT_A_ROW = ("tuple_type", "too_short", "too_long", "missing")


def _order(err: ErrorDetails, data: dict[str, Any]) -> tuple:
    """Sort key putting first the problem a reader meets first: unknown keys (in file order),
    then the entries in field order; in a list of rows every row's shape before any row's
    numbers, and in a row its time, then the other numbers' types, then their ranges."""
    loc = err["loc"]
    if err["type"] == "extra_forbidden":
        return ((0, list(data).index(loc[0])),)
    key: list[tuple[int, ...]] = [(1, list(_ScriptFile.model_fields).index(str(loc[0])))]
    if len(loc) == 1:
        return tuple(key)
    if loc[0] in _COLUMNS and (len(loc) == 2 or err["type"] == "missing"):
        return (*key, (0, int(loc[1])))
    column = int(loc[2]) if len(loc) == 3 else 0
    rank = 0 if column == 0 else (1 if err["type"] in _NOT_A_NUMBER else 3) + column - 1
    return (*key, (1, int(loc[1]), rank))


def _message(err: ErrorDetails, data: dict[str, Any]) -> str:
    """The one line (without the file) for a pydantic error on the script's table."""
    loc, value = err["loc"], err["input"]
    if err["type"] == "value_error":  # the validators above say the whole line
        return str(err["ctx"]["error"])
    key = str(loc[0])
    if err["type"] == "extra_forbidden":
        return f"{key} is not a script key (known: {', '.join(KEYS)})"
    if len(loc) == 1 and err["type"] == "list_type":
        what = "a list of press times, s" if key in PRESS_KINDS else "a list"
        return f"{key} must be {what}"
    columns = _COLUMNS.get(key, ())
    if columns and (len(loc) == 2 or err["type"] in _NOT_A_ROW):
        row = data[key][loc[1]]
        return f"{key}[{loc[1]}] must be a list of {len(columns)} numbers, got {row!r}"
    where = key if len(loc) == 1 else f"{key}[{loc[1]}]"
    name = columns[int(loc[2])] if len(loc) == 3 else key
    if len(loc) == 3:
        where = f"{where} {name}"
    if err["type"] in _NOT_A_NUMBER:
        return f"{where} must be a finite number, got {value!r}"
    limit = abs(next(iter(err["ctx"].values())))
    problem = _RANGES.get(name, "is a time and must be >= {:g} s").format(limit)
    return f"{where} {problem}, got {value:g}"


def parse_script(data: dict[str, Any], origin: str) -> Script:
    """A Script from a parsed TOML table; ``origin`` names it in errors. Raises ScriptError
    (one line naming the entry) for an unknown key or a bad entry."""
    try:
        table = _ScriptFile.model_validate(data)
    except ValidationError as exc:
        first = min(exc.errors(), key=lambda err: _order(err, data))
        raise ScriptError(f"script {origin}: {_message(first, data)}") from None
    presses = {kind: tuple(sorted(getattr(table, kind))) for kind in PRESS_KINDS}
    last = max(
        [0.0, *(r[0] for r in table.reference), *(b for _, b in table.enable)]
        + [t for ts in presses.values() for t in ts]
    )
    duration = last + 1.0 if table.duration is None else table.duration
    return Script(tuple(table.reference), tuple(table.enable), presses, duration)


def load_script(path: str | Path) -> Script:
    """Read and check a script file. Raises ScriptError (one line)."""
    p = Path(path)
    data = read_toml(p, "script", f"give an existing file (examples in {SCRIPTS_DIR})", ScriptError)
    return parse_script(data, str(p))


class ScriptInput:
    """Plays a script file; its time 0 is the first poll's ``now_s``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.script = load_script(path)
        self._t0: float | None = None
        self._last = -math.inf

    def elapsed(self, now_s: float) -> float:
        """Seconds into the script at ``now_s`` (0 before the first poll)."""
        return 0.0 if self._t0 is None else now_s - self._t0

    def finished(self, now_s: float) -> bool:
        """Whether the script's duration has run out at ``now_s``."""
        return self._t0 is not None and now_s - self._t0 >= self.script.duration

    def poll(self, now_s: float) -> OperatorInput:
        """The scripted references, dead-man and presses due since the last poll."""
        if self._t0 is None:
            self._t0 = now_s
        t = now_s - self._t0
        sc = self.script
        speed, lateral = sc.references_at(t)
        edges = {kind: sc.pressed_in(kind, self._last, t) for kind in PRESS_KINDS}
        self._last = max(self._last, t)
        return OperatorInput(
            speed_mps=speed,
            lateral_deg=lateral,
            enable=sc.enabled_at(t),
            arm=edges["arm"],
            disarm=edges["disarm"],
            estop=edges["estop"],
            kill=edges["kill"],
            source=SOURCE,
        )

    def describe(self) -> str:
        """The file and its length."""
        return (
            f"script {self.path} ({self.script.duration:g} s, {len(self.script.reference)} "
            "reference rows)"
        )

    def close(self) -> None:
        """Nothing to release."""
