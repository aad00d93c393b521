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
(the session clamps to the rover's limit). ``parse_script`` is pure; ScriptInput reads the
file and keeps the clock origin.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.operator_input import InputError, OperatorInput, read_toml
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

SOURCE = "script"
SCRIPTS_DIR = Path(__file__).resolve().parent / "scripts"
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


def _fail(origin: str, where: str, problem: str) -> ScriptError:
    return ScriptError(f"script {origin}: {where} {problem}")


def _num(origin: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(origin, where, f"must be a finite number, got {value!r}")
    return float(value)


def _time(origin: str, where: str, value: Any) -> float:
    t = _num(origin, where, value)
    if t < 0.0:
        raise _fail(origin, where, f"is a time and must be >= 0 s, got {t:g}")
    return t


def _rows(origin: str, key: str, value: Any, width: int) -> list[list[Any]]:
    if not isinstance(value, list):
        raise _fail(origin, key, "must be a list")
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != width:
            raise _fail(origin, f"{key}[{i}]", f"must be a list of {width} numbers, got {row!r}")
    return value


def parse_script(data: dict[str, Any], origin: str) -> Script:
    """A Script from a parsed TOML table; ``origin`` names it in errors. Raises ScriptError
    (one line naming the entry) for an unknown key or a bad entry."""
    for key in data:
        if key not in KEYS:
            raise _fail(origin, key, f"is not a script key (known: {', '.join(KEYS)})")
    reference: list[tuple[float, float, float]] = []
    for i, row in enumerate(_rows(origin, "reference", data.get("reference", []), 3)):
        where = f"reference[{i}]"
        t = _time(origin, f"{where} time", row[0])
        v = _num(origin, f"{where} speed_mps", row[1])
        lat = _num(origin, f"{where} lateral_deg", row[2])
        if abs(v) > MANUAL_SPEED_FULL_SCALE_MPS:
            raise _fail(origin, f"{where} speed_mps", f"must be within +-2.5 m/s, got {v:g}")
        if abs(lat) > 90.0:
            raise _fail(origin, f"{where} lateral_deg", f"must be within +-90 deg, got {lat:g}")
        if reference and t <= reference[-1][0]:
            raise _fail(origin, f"{where} time", f"{t:g} s is not after the row before")
        reference.append((t, v, lat))
    enable: list[tuple[float, float]] = []
    for i, row in enumerate(_rows(origin, "enable", data.get("enable", []), 2)):
        a = _time(origin, f"enable[{i}] t_from", row[0])
        b = _time(origin, f"enable[{i}] t_to", row[1])
        if b <= a:
            raise _fail(origin, f"enable[{i}]", f"t_to {b:g} s must be after t_from {a:g} s")
        enable.append((a, b))
    presses: dict[str, tuple[float, ...]] = {}
    for kind in PRESS_KINDS:
        times = data.get(kind, [])
        if not isinstance(times, list):
            raise _fail(origin, kind, "must be a list of press times, s")
        presses[kind] = tuple(sorted(_time(origin, f"{kind}[{i}]", t) for i, t in enumerate(times)))
    last = max(
        [0.0, *(r[0] for r in reference), *(b for _, b in enable)]
        + [t for ts in presses.values() for t in ts]
    )
    if "duration" in data:
        duration = _num(origin, "duration", data["duration"])
        if duration <= 0.0:
            raise _fail(origin, "duration", f"must be > 0 s, got {duration:g}")
    else:
        duration = last + 1.0
    return Script(tuple(reference), tuple(enable), presses, duration)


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
