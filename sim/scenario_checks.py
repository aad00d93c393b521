"""The scenario checks that span fields (each field's own range is on the field, in
``sim.scenario_model``), and the ``Report`` that collects every error of one scenario file, one
line each, once per key.

The checks run on a ``Scenario`` built from whatever pydantic accepted: a mistyped value or an
unknown key is left out (its default stands in), a value out of its range stays in. A check
that would only repeat an error already reported at a key it reads asks ``Report.clean``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from sim.scenario_model import TERRAIN_KEYS, Scenario

Given = Mapping[str, set[str]]
"""Section -> the keys the file gives it (those of a known name and a valid type)."""


class Report:
    """The errors found in one scenario, each a line naming its key (``where``)."""

    def __init__(self) -> None:
        self._errors: list[tuple[str, str]] = []

    def add(self, where: str, line: str, *, instead: bool = False) -> None:
        """The error ``line`` at ``where``: only the first at a key counts (a mistyped value is
        not also out of range), unless ``instead``, which takes the place of that one."""
        for i, (w, _) in enumerate(self._errors):
            if where and w == where:
                if instead:
                    self._errors[i] = (where, line)
                return
        self._errors.append((where, line))

    def require(self, cond: bool, where: str, what: str, *, instead: bool = False) -> None:
        """Unless ``cond``: the error "``where`` ``what``"."""
        if not cond:
            self.add(where, f"{where} {what}", instead=instead)

    def clean(self, *prefixes: str) -> bool:
        """No error reported so far at a key starting with any of ``prefixes`` (a check that
        depends on those keys would only repeat it)."""
        return not any(w.startswith(p) for w, _ in self._errors for p in prefixes)

    def lines(self) -> list[str]:
        """The errors, one line each, in the order found, none twice."""
        return list(dict.fromkeys(line for _, line in self._errors))

    def __bool__(self) -> bool:
        return bool(self._errors)


def check_across_fields(sc: Scenario, given: Given, report: Report) -> None:
    """Every check of ``sc`` that spans fields, into ``report``. A check that trips over a
    value already reported is dropped: the report says it all."""
    checks: tuple[Callable[[Scenario, Given, Report], None], ...] = (
        _terrain_keys,
        _ramp,
        _drive_tables,
        _manual_full_scale,
        _firmware_params,
        _ticks,
        _release,
        _trace_period,
        _radio_bursts,
    )
    for check in checks:
        try:
            check(sc, given, report)
        except (TypeError, ValueError, KeyError, ArithmeticError):
            if not report:
                raise


def _terrain_keys(sc: Scenario, given: Given, report: Report) -> None:
    kind = sc.terrain.kind
    own = TERRAIN_KEYS.get(kind, set())
    stray = sorted(given.get("terrain", set()) - {"kind"} - own)
    report.require(
        not stray,
        f"[terrain] {', '.join(stray)}",
        f"does not apply to kind {kind!r} (its keys: {', '.join(sorted(own)) or 'none'})",
        instead=True,  # whatever its value, the key is the mistake
    )


def _ramp(sc: Scenario, given: Given, report: Report) -> None:
    ter = sc.terrain
    if ter.kind != "ramp":
        return
    report.require(
        0.0 < ter.slope_deg <= 30.0,
        "[terrain] slope_deg",
        f"must be > 0 and <= 30 deg for a ramp (it rises towards +x), got {ter.slope_deg}",
    )
    a = math.radians(ter.slope_deg)
    crest_run = ter.crest_radius * math.tan(a / 2.0) * math.cos(a)
    report.require(
        not report.clean("[terrain] ramp_length", "[terrain] slope_deg")
        or crest_run < ter.ramp_length,
        "[terrain] crest_radius",
        f"{ter.crest_radius} m rounds off more than the whole {ter.ramp_length} m incline "
        "(lower crest_radius or lengthen ramp_length)",
    )
    report.require(
        ter.plateau_length >= ter.ramp_min_plateau,
        "[terrain] plateau_length",
        f"must be at least {ter.ramp_min_plateau:.2f} m for this incline and crest (the "
        f"incline's box and the crest's cylinder end under the plateau), got {ter.plateau_length}",
    )


def _drive_tables(sc: Scenario, given: Given, report: Report) -> None:
    """The table the drive mode runs on is given (no [drive] table at all: coast with zero
    currents)."""
    keys, mode = given.get("drive", set()), sc.drive.mode
    if mode == "open-loop" and keys:
        report.require(
            "currents" in keys,
            "[drive] currents",
            "is missing (open-loop needs [[t, motor1_A, motor2_A], ...])",
        )
    if mode == "hold":
        report.require(
            "hold" in keys,
            "[drive] hold",
            "is missing (hold needs [[t, forward_deg, lateral_deg], ...])",
        )
    if mode == "closed-loop":
        report.require(
            "reference" in keys,
            "[drive] reference",
            "is missing (closed-loop needs [[t, speed_mps, lateral_deg], ...])",
        )


def _manual_full_scale(sc: Scenario, given: Given, report: Report) -> None:
    if sc.drive.mode != "closed-loop":
        return
    from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS  # one source: the link's

    full = MANUAL_SPEED_FULL_SCALE_MPS
    for i, (t_row, v, _) in enumerate(sc.drive.reference):
        report.require(
            abs(v) > 5 or abs(v) <= full,  # past 5 m/s: the field's own range says it
            f"[drive] reference at t = {t_row:g} s (row {i + 1})",
            f"asks {v:g} m/s, beyond MANUAL_CONTROL's +-{full:g} m/s (the joystick's full "
            "scale the ground station sends it at)",
        )


def _firmware_params(sc: Scenario, given: Given, report: Report) -> None:
    from sim.firmware import PARAM_NAMES  # the struct layout only; the library is not loaded

    for name, _ in sc.firmware.params:
        report.require(
            name in PARAM_NAMES,
            f"[firmware.params] {name}",
            "is not a firmware parameter (see firmware/include/rover_core.h, rc_params)",
        )


def _ticks(sc: Scenario, given: Given, report: Report) -> None:
    """The twin tick is whole physics steps, the control period whole twin ticks, and with the
    Mega's delays on the twin ticks at the physics step."""
    ph, fw = sc.physics, sc.firmware
    steps = ph.tick / ph.timestep
    report.require(
        abs(steps - round(steps)) < 1e-9 and round(steps) >= 1,
        "[physics] tick",
        f"must be a whole multiple of the timestep {ph.timestep} s, got {ph.tick}",
    )
    if sc.drive.mode != "closed-loop":
        return
    if report.clean("[physics]"):
        per = fw.tick / ph.tick
        report.require(
            abs(per - round(per)) < 1e-9 and round(per) >= 1,
            "[firmware] tick",
            f"must be a whole multiple of the twin tick {ph.tick} s, got {fw.tick}",
        )
    if fw.timing_scale > 0.0 and report.clean("[firmware] tick"):
        report.require(
            abs(ph.tick - ph.timestep) < 1e-12,
            "[physics] tick",
            f"must equal the timestep {ph.timestep} s while [firmware] timing_scale > 0 (the "
            f"Mega's delays resolve to the twin tick), got {ph.tick}; leave it out",
        )


def _release(sc: Scenario, given: Given, report: Report) -> None:
    report.require(
        not report.clean("duration") or 0.0 <= sc.initial.release_s <= sc.duration,
        "[initial] release_s",
        f"must be within 0..duration s, got {sc.initial.release_s}",
    )


def _trace_period(sc: Scenario, given: Given, report: Report) -> None:
    tick, period = sc.physics.tick, sc.trace_period
    per_tick = period / tick
    report.require(
        not report.clean("[physics]", "[firmware] tick")
        or (round(per_tick) >= 1 and abs(per_tick - round(per_tick)) < 1e-9),
        "[trace] period",
        f"must be a whole multiple of the tick {tick} s, got {period}",
    )


def _radio_bursts(sc: Scenario, given: Given, report: Report) -> None:
    r = sc.radio
    if r.mean_burst > 1.0:  # Gilbert-Elliott: bursts this long cannot lose more than this
        top = r.mean_burst / (1.0 + r.mean_burst)
        report.require(
            r.loss <= top + 1e-12,
            "[radio] loss",
            f"{r.loss} cannot come in bursts of {r.mean_burst} packets (at most {top:.3f}; "
            "use mean_burst = 1 for independent losses)",
        )
