"""Scenario files: TOML in, a validated, frozen ``Scenario`` out.

Each key is declared once, on its ``sim.scenario_model`` dataclass field, with its type, default
and range; pydantic checks them all in one pass, then ``sim.scenario_checks`` checks what spans
fields. An unknown key, a wrong type, a bad value or a missing required field raises
``ScenarioError``, one line per error, each naming the field and saying what would be accepted.
This module reads the TOML's shape into the dataclasses' and says pydantic's errors in its words.
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sim.scenario_checks import Report, check_across_fields
from sim.scenario_model import (  # noqa: F401  re-exported: the scenario's public types
    DRIVE_MODES,
    RADIO_MODELS,
    RAMP_SLOPE_DEG,
    TERRAIN_KEYS,
    TERRAINS,
    Battery,
    Drive,
    Firmware,
    Initial,
    Physics,
    Radio,
    Scenario,
    Schedule,
    Sensors,
    Terrain,
)

BUILTIN_DIR = Path(__file__).parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario file that cannot be run; the message is one line per error, naming the field."""


_TYPE_WORDS: dict[Any, str] = {
    float: "a number",
    float | None: "a number",
    int: "an integer",
    bool: "true or false",
    str: "a string",
    tuple[tuple[float, float, float], ...]: "a list of [t, a, b] rows of numbers",
    tuple[tuple[float, float], ...]: "a list of [t_from, t_to] rows of numbers",
    tuple[tuple[str, float], ...]: "a table of name = number "
    '(steer_mode = "yaw_rate" or "lateral")',
}
"""What a TOML value of each field type is, as an error says it."""

_MISSING: dict[str, str] = {"duration": " (simulated seconds, e.g. duration = 10.0)"}
"""The hint after "is missing" for a required key."""

_NO_ROWS = object()
"""What an empty TOML array becomes: every table of rows needs one, and no field type takes
this, so pydantic reports it at its key (or the key as unknown)."""


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


@functools.cache
def _sections() -> dict[str, type]:
    """The TOML tables that are ``Scenario`` sections, by name: their dataclasses."""
    return {k: t for k, t in _hints(Scenario).items() if dataclasses.is_dataclass(t)}


def _toml_path(loc: tuple[Any, ...]) -> tuple[str, ...]:
    """The TOML key of the ``Scenario`` field at pydantic's ``loc``: (table, key) or (key,)."""
    if loc[0] == "trace_period":
        return ("trace", "period")
    if loc[0] in _sections() and len(loc) > 1:
        return (loc[0], loc[1])
    return (loc[0],)


def _where(path: tuple[str, ...]) -> str:
    return f"[{path[0]}] {path[1]}" if len(path) == 2 else path[0]


def _unknown_top(key: str) -> str:
    names = [n for n in _hints(Scenario) if n not in _sections() and n != "trace_period"]
    allowed = ", ".join([*names, *(f"[{s}]" for s in (*_sections(), "trace"))])
    return f"unknown key {key!r} (allowed: {allowed})"


def _unknown_in(table: str, key: str, allowed: list[str]) -> str:
    return f"unknown key [{table}] {key} (allowed: {', '.join(allowed)})"


def _toml_fields(raw: Mapping[str, Any], report: Report) -> dict[str, Any]:
    """The TOML tables as ``Scenario``'s fields: [trace] period is ``trace_period``,
    [firmware.params] the core's sorted (name, value) table. An unknown top-level key, an
    unknown [trace] key and a [firmware.params] value that is no number are reported and left
    out."""
    sections = _sections()
    fields: dict[str, Any] = {}
    for key, value in raw.items():
        if key in (*sections, "trace") and isinstance(value, dict):
            fields[key] = {k: _NO_ROWS if v == [] else v for k, v in value.items()}
        elif key in _hints(Scenario) and key not in sections and key != "trace_period":
            fields[key] = value
        else:
            report.add(key, _unknown_top(key))
    for key, value in fields.pop("trace", {}).items():
        if key == "period":
            fields["trace_period"] = value
        else:
            report.add(f"[trace] {key}", _unknown_in("trace", key, ["period"]))
    firmware = fields.get("firmware", {})
    if isinstance(firmware.get("params"), dict):
        firmware["params"] = _param_table(firmware["params"], report)
    _ramp_slope(fields)
    return fields


def _ramp_slope(fields: dict[str, Any]) -> None:
    """A ramp without a (valid) slope_deg gets RAMP_SLOPE_DEG, not Terrain's default."""
    if fields.get("terrain", {}).get("kind") == "ramp":
        fields["terrain"].setdefault("slope_deg", RAMP_SLOPE_DEG)


@functools.cache
def _param_table_adapter() -> Any:
    from pydantic import TypeAdapter

    from sim.scenario_fields import Number, Text

    return TypeAdapter(dict[Text, Number | Text], config={"allow_inf_nan": False})


def _param_table(table: Mapping[str, Any], report: Report) -> Any:
    """[firmware.params] as the core's sorted (name, value) table, ``steer_mode`` named by its
    mode; a table that is not all name = number or string is left for Firmware to refuse."""
    from pydantic import ValidationError

    from sim.firmware import STEER_MODES

    try:
        _param_table_adapter().validate_python(table)
    except ValidationError:
        return table
    out: dict[str, Any] = {}
    for name, v in table.items():
        where = f"[firmware.params] {name}"
        if name == "steer_mode":
            modes = ", ".join(map(repr, STEER_MODES))
            report.require(v in STEER_MODES, where, f"must be one of {modes}, got {v!r}")
            if v in STEER_MODES:
                out[name] = float(STEER_MODES.index(v))
        elif isinstance(v, str):
            report.add(where, f"{where} must be a number")
        else:
            out[name] = v
    return tuple(sorted(out.items()))


def _validate(fields: dict[str, Any], raw: Mapping[str, Any], report: Report) -> Scenario:
    """The ``Scenario`` pydantic makes of ``fields``, every error it finds reported. On an error,
    the scenario of what it accepted, for the checks that span fields: a mistyped value or an
    unknown key is taken out of ``fields`` (its default stands in), a value out of its range
    stays in."""
    from pydantic import ValidationError

    from sim.scenario_fields import CHECK_VALUES, scenario_adapter

    adapter = scenario_adapter()
    try:
        return adapter.validate_python(fields)
    except ValidationError as exc:
        errors = exc.errors()
    for err in errors:
        _report(err, fields, raw, report)
    _ramp_slope(fields)
    fields.setdefault("duration", 1.0)  # reported missing; no check that reads it runs
    return adapter.validate_python(fields, context={CHECK_VALUES: False})


def _report(
    err: Mapping[str, Any], fields: dict[str, Any], raw: Mapping[str, Any], report: Report
) -> None:
    """Report one pydantic error in the TOML's words; take a value that is not of its field's
    type (or an unknown key) out of ``fields``."""
    from sim.scenario_fields import RULE_ERROR

    loc = tuple(err["loc"])
    path = _toml_path(loc)
    where = _where(path)
    if err["type"] == RULE_ERROR:
        report.add(where, f"{where} {err['msg']}")
        return
    in_section = loc[0] in _sections() and len(loc) > 1
    table, key = (fields[loc[0]], loc[1]) if in_section else (fields, loc[0])
    table.pop(key, None)
    cls = _sections()[loc[0]] if in_section else Scenario
    if err["type"] == "unexpected_keyword_argument":
        report.add(where, _unknown_in(path[0], path[1], list(_hints(cls))))
    elif err["type"] == "missing" and len(loc) == 1:
        report.add(where, f"{where} is missing{_MISSING.get(where, '')}")
    else:
        given = functools.reduce(lambda t, k: t[k], path, raw)
        report.add(where, f"{where} must be {_TYPE_WORDS[_hints(cls)[key]]}, got {given!r}")


def _with_twin_tick(sc: Scenario, physics_keys: set[str]) -> Scenario:
    """``sc`` with a closed loop's twin tick when [physics] does not give one: the drive chain
    runs every physics step, so a tick of the control period is exact; with the Mega's delays
    on, the twin ticks at the physics step so they resolve to it."""
    if sc.drive.mode != "closed-loop" or "tick" in physics_keys:
        return sc
    timed = sc.firmware.timing_scale > 0.0
    tick = sc.physics.timestep if timed else sc.firmware.tick
    return dataclasses.replace(sc, physics=dataclasses.replace(sc.physics, tick=tick))


def parse_scenario(raw: Mapping[str, Any], src: str = "scenario") -> Scenario:
    """Validate a parsed TOML mapping and build a ``Scenario``; ``src`` names it in errors.
    Every error in the mapping is reported in one pass: ScenarioError's message has one line
    per error, each naming its key (and row)."""
    report = Report()
    fields = _toml_fields(raw, report)
    sc = _validate(fields, raw, report)
    # the keys each table gives, less those pydantic refused (unknown, or of a wrong type)
    given = {name: set(fields.get(name, ())) for name in _sections()}
    sc = _with_twin_tick(sc, given["physics"])
    check_across_fields(sc, given, report)
    if report:
        raise ScenarioError("\n".join(f"{src}: {line}" for line in report.lines()))
    return sc


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario from a TOML file, or a built-in one by name (``spherebench sim --list``)."""
    path = Path(path_or_name)
    if not path.exists():
        builtin = BUILTIN_DIR / f"{path_or_name}.toml"
        if builtin.exists():
            path = builtin
        else:
            names = ", ".join(list_builtin())
            raise ScenarioError(
                f"{path_or_name}: no such file or built-in scenario (built-ins: {names})"
            )
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    sc = parse_scenario(raw, src=str(path))
    return sc if sc.name else _with_name(sc, path.stem)


def with_timing_scale(sc: Scenario, scale: float) -> Scenario:
    """``sc`` with ``[firmware] timing_scale = scale`` (0..10) and, for a closed loop, the twin
    ticking at the physics step as the timing model needs."""
    from dataclasses import replace

    if not 0.0 <= scale <= 10.0:
        raise ScenarioError(f"timing scale must be within 0..10, got {scale}")
    out = replace(sc, firmware=replace(sc.firmware, timing_scale=float(scale)))
    if sc.drive.mode == "closed-loop" and scale > 0.0:
        out = replace(out, physics=replace(sc.physics, tick=sc.physics.timestep))
    return out


def _with_name(sc: Scenario, name: str) -> Scenario:
    from dataclasses import replace

    return replace(sc, name=name)


def list_builtin() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def builtin_description(name: str) -> str:
    """The ``description`` line of a built-in scenario."""
    return load_scenario(name).description
