"""Scenario files: TOML in, a validated, frozen ``Scenario`` out.

Every key is declared once in ``_SCHEMA`` with its type and default; an unknown key, a wrong
type, a bad value or a missing required field raises ``ScenarioError`` with one line that names
the field and says what would be accepted.
"""

from __future__ import annotations

import contextvars
import itertools
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from sim.scenario_model import (  # noqa: F401  re-exported: the scenario's public types
    DRIVE_MODES,
    RADIO_MODELS,
    RAMP_SLOPE_DEG,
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
    """A scenario file that cannot be run; the message is one line naming the field."""


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _table3(width: int) -> Callable[[Any], bool]:
    def check(v: Any) -> bool:
        return (
            isinstance(v, list)
            and len(v) > 0
            and all(isinstance(r, list) and len(r) == width and all(map(_number, r)) for r in v)
        )

    return check


_KINDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "float": (_number, "a number"),
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "rows3": (_table3(3), "a list of [t, a, b] rows of numbers"),
    "rows2": (_table3(2), "a list of [t_from, t_to] rows of numbers"),
    "floats": (
        lambda v: isinstance(v, dict) and all(map(_number, v.values())),
        "a table of name = number",
    ),
    "params": (
        lambda v: isinstance(v, dict) and all(_number(x) or isinstance(x, str) for x in v.values()),
        'a table of name = number (steer_mode = "yaw_rate" or "lateral")',
    ),
}

TERRAIN_KEYS: dict[str, set[str]] = {
    "flat": set(),
    "slope": {"slope_deg"},
    "grid": {"amplitude", "size"},
    "step": {"height", "gap"},
    "ramp": {"slope_deg", "ramp_start", "ramp_length", "plateau_length", "ramp_width",
             "crest_radius"},
}  # fmt: skip
"""The [terrain] keys each kind uses; another one is an error (it would be silently ignored)."""

# section -> key -> kind; "" is the top level
_SCHEMA: dict[str, dict[str, str]] = {
    "": {"duration": "float", "seed": "int", "name": "str", "description": "str"},
    "terrain": {
        "kind": "str",
        "slope_deg": "float",
        "height": "float",
        "gap": "float",
        "amplitude": "float",
        "size": "float",
        "ramp_start": "float",
        "ramp_length": "float",
        "plateau_length": "float",
        "ramp_width": "float",
        "crest_radius": "float",
    },
    "drive": {
        "mode": "str",
        "currents": "rows3",
        "hold": "rows3",
        "reference": "rows3",
        "command_period": "float",
        "link_down": "rows2",
    },
    "physics": {
        "timestep": "float",
        "tick": "float",
        "dissipation": "bool",
        "lateral_limit_deg": "float",
        "torsional_friction": "float",
    },
    "initial": {
        "forward_deg": "float",
        "lateral_deg": "float",
        "soc": "float",
        "release_s": "float",
        "heading_deg": "float",
    },
    "sensors": {"noise": "bool"},
    "battery": {"unit_variation": "bool"},
    "firmware": {
        "tick": "float",
        "params": "params",
        "signing_key_file": "str",
        "timing_scale": "float",
        "accel_calibration": "str",
        "dlpf_cfg": "int",
        "compute_delay_s": "float",
        "escon_tau_s": "float",
    },
    "radio": {
        "model": "str",
        "air_rate": "int",
        "loss": "float",
        "mean_burst": "float",
        "arc": "int",
        "ard_us": "float",
    },
    "trace": {"period": "float"},
}


def _where(section: str, key: str) -> str:
    return f"[{section}] {key}" if section else key


_ERRORS: contextvars.ContextVar[list[tuple[str, str]] | None] = contextvars.ContextVar(
    "scenario_errors", default=None
)
"""While parse_scenario runs: the errors found so far, (where, message) (each check goes on
past a failure, so one pass reports them all)."""


def _fail(message: str, where: str = "") -> None:
    """One error at ``where`` (the key): collected while parse_scenario runs (once per key: a
    mistyped value is not also reported missing), raised at once otherwise."""
    errors = _ERRORS.get()
    if errors is None:
        raise ScenarioError(message)
    if not (where and any(w == where for w, _ in errors)):
        errors.append((where, message))


def _clean(*prefixes: str) -> bool:
    """No error reported so far at a key starting with any of ``prefixes`` (a check that
    depends on those keys would only repeat it)."""
    errors = _ERRORS.get() or []
    return not any(w.startswith(p) for w, _ in errors for p in prefixes)


def _check_types(raw: Mapping[str, Any], src: str) -> dict[str, dict[str, Any]]:
    """The tables by section, unknown keys and mistyped values left out (and reported)."""
    out: dict[str, dict[str, Any]] = {s: {} for s in _SCHEMA}
    for key, value in raw.items():
        if key in _SCHEMA and key and isinstance(value, dict):
            for sub, v in value.items():
                if sub not in _SCHEMA[key]:
                    allowed = ", ".join(_SCHEMA[key])
                    _fail(
                        f"{src}: unknown key [{key}] {sub} (allowed: {allowed})", f"[{key}] {sub}"
                    )
                elif _check_value(key, sub, v, src):
                    out[key][sub] = v
        elif key in _SCHEMA[""]:
            if _check_value("", key, value, src):
                out[""][key] = value
        else:
            allowed = ", ".join([*_SCHEMA[""], *(f"[{s}]" for s in _SCHEMA if s)])
            _fail(f"{src}: unknown key {key!r} (allowed: {allowed})", key)
    return out


def _check_value(section: str, key: str, value: Any, src: str) -> bool:
    check, want = _KINDS[_SCHEMA[section][key]]
    if not check(value):
        _fail(f"{src}: {_where(section, key)} must be {want}, got {value!r}", _where(section, key))
        return False
    return True


def _require(cond: bool, src: str, where: str, what: str) -> None:
    if not cond:
        _fail(f"{src}: {where} {what}", where)


def _rows(rows: list[list[float]], src: str, where: str) -> tuple[tuple[float, float, float], ...]:
    times = [r[0] for r in rows]
    _require(times[0] >= 0, src, where, "must start at t >= 0")
    _require(
        all(b > a for a, b in itertools.pairwise(times)),
        src,
        where,
        "times must increase strictly",
    )
    return tuple((float(a), float(b), float(c)) for a, b, c in rows)


def parse_scenario(raw: Mapping[str, Any], src: str = "scenario") -> Scenario:
    """Validate a parsed TOML mapping and build a ``Scenario``; ``src`` names it in errors.
    Every error in the mapping is reported in one pass: ScenarioError's message has one line
    per error, each naming its key (and row)."""
    errors: list[tuple[str, str]] = []
    token = _ERRORS.set(errors)
    try:
        scenario = _parse_scenario(raw, src)
    except ScenarioError as exc:  # raised directly: it cannot go on past this one
        errors.append(("", str(exc)))
    except (TypeError, ValueError, KeyError, ArithmeticError):
        if not errors:
            raise
        # a later step tripped over a value already reported: the reports say it all
    finally:
        _ERRORS.reset(token)
    if errors:
        raise ScenarioError("\n".join(dict.fromkeys(m for _, m in errors)))
    return scenario


def _parse_scenario(raw: Mapping[str, Any], src: str) -> Scenario:
    t = _check_types(raw, src)
    top = t[""]
    _require(
        "duration" in top, src, "duration", "is missing (simulated seconds, e.g. duration = 10.0)"
    )
    _require(top["duration"] > 0, src, "duration", f"must be > 0 s, got {top['duration']}")

    ter_raw = dict(t["terrain"])
    if ter_raw.get("kind") == "ramp":
        ter_raw.setdefault("slope_deg", RAMP_SLOPE_DEG)
    ter = Terrain(**{k: float(v) if k != "kind" else v for k, v in ter_raw.items()})
    _require(
        ter.kind in TERRAINS,
        src,
        "[terrain] kind",
        f"must be one of {', '.join(TERRAINS)}, got {ter.kind!r}",
    )
    stray = sorted(set(t["terrain"]) - {"kind"} - TERRAIN_KEYS.get(ter.kind, set()))
    _require(
        not stray,
        src,
        f"[terrain] {', '.join(stray)}",
        f"does not apply to kind {ter.kind!r} (its keys: "
        f"{', '.join(sorted(TERRAIN_KEYS.get(ter.kind, set()))) or 'none'})",
    )
    _require(
        -30.0 <= ter.slope_deg <= 30.0,
        src,
        "[terrain] slope_deg",
        f"must be within -30..30 deg, got {ter.slope_deg}",
    )
    _require(
        0.0 < ter.height <= 0.2,
        src,
        "[terrain] height",
        f"must be within 0..0.2 m, got {ter.height}",
    )
    _require(0.0 <= ter.gap <= 5.0, src, "[terrain] gap", f"must be within 0..5 m, got {ter.gap}")
    _require(
        0.0 <= ter.amplitude <= 1.0,
        src,
        "[terrain] amplitude",
        f"must be within 0..1 m, got {ter.amplitude}",
    )
    _require(
        2.0 <= ter.size <= 200.0, src, "[terrain] size", f"must be within 2..200 m, got {ter.size}"
    )
    _check_ramp(ter, src)

    d = t["drive"]
    mode = d.get("mode", "open-loop")
    _require(
        mode in DRIVE_MODES,
        src,
        "[drive] mode",
        f"must be one of {', '.join(DRIVE_MODES)}, got {mode!r}",
    )
    if mode == "open-loop" and d:  # no [drive] table at all: coast with zero currents
        _require(
            "currents" in d,
            src,
            "[drive] currents",
            "is missing (open-loop needs [[t, motor1_A, motor2_A], ...])",
        )
    if mode == "hold":
        _require(
            "hold" in d,
            src,
            "[drive] hold",
            "is missing (hold needs [[t, forward_deg, lateral_deg], ...])",
        )
    if mode == "closed-loop":
        _require(
            "reference" in d,
            src,
            "[drive] reference",
            "is missing (closed-loop needs [[t, speed_mps, lateral_deg], ...])",
        )
    drive = Drive(
        mode=mode,
        reference=_rows(d["reference"], src, "[drive] reference") if "reference" in d else (),
        command_period=float(d.get("command_period", Drive.command_period)),
        link_down=tuple((float(a), float(b)) for a, b in d.get("link_down", [])),
        currents=_rows(d["currents"], src, "[drive] currents")
        if "currents" in d
        else Drive.currents,
        hold=_rows(d["hold"], src, "[drive] hold") if "hold" in d else (),
    )
    for _, a, b in drive.currents:
        _require(abs(a) <= 50 and abs(b) <= 50, src, "[drive] currents", "must be within +-50 A")
    for _, v, lat in drive.reference:
        _require(
            abs(v) <= 5 and abs(lat) <= 60,
            src,
            "[drive] reference",
            "speeds must be within +-5 m/s and lateral angles within +-60 deg",
        )
    if drive.mode == "closed-loop":
        from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS  # one source: the link's

        full = MANUAL_SPEED_FULL_SCALE_MPS

        for i, (t_row, v, _) in enumerate(drive.reference):
            _require(
                abs(v) > 5 or abs(v) <= full,  # past 5 m/s: reported above already
                src,
                f"[drive] reference at t = {t_row:g} s (row {i + 1})",
                f"asks {v:g} m/s, beyond MANUAL_CONTROL's +-{full:g} m/s (the joystick's full "
                "scale the ground station sends it at)",
            )
    _require(
        0.0 < drive.command_period <= 1.0,
        src,
        "[drive] command_period",
        f"must be within 0..1 s, got {drive.command_period}",
    )
    _require(
        all(b > a >= 0 for a, b in drive.link_down),
        src,
        "[drive] link_down",
        "rows must be [t_from, t_to] with 0 <= t_from < t_to",
    )

    fw_raw = t["firmware"]
    fw = Firmware(
        tick=float(fw_raw.get("tick", Firmware.tick)),
        params=tuple(sorted(_firmware_params(fw_raw.get("params", {}), src).items())),
        signing_key_file=str(fw_raw.get("signing_key_file", "")),
        accel_calibration=str(fw_raw.get("accel_calibration", Firmware.accel_calibration)),
        **{
            k: (int(fw_raw[k]) if k == "dlpf_cfg" else float(fw_raw[k]))
            for k in ("timing_scale", "dlpf_cfg", "compute_delay_s", "escon_tau_s")
            if k in fw_raw
        },
    )
    _require(
        0.001 <= fw.tick <= 0.1,
        src,
        "[firmware] tick",
        f"must be within 0.001..0.1 s, got {fw.tick}",
    )
    _check_firmware_params(fw, src)
    _check_timing(fw, src)
    ph_raw = dict(t["physics"])
    timed = mode == "closed-loop" and fw.timing_scale > 0.0
    if mode == "closed-loop" and "tick" not in ph_raw:
        # the drive chain runs every physics step, so a tick of the control period is exact;
        # with the Mega's delays on, the twin ticks at the physics step so they resolve to it
        ph_raw["tick"] = ph_raw.get("timestep", Physics.timestep) if timed else fw.tick
    ph = Physics(**{k: (v if isinstance(v, bool) else float(v)) for k, v in ph_raw.items()})
    _require(
        0.0001 <= ph.timestep <= 0.005,
        src,
        "[physics] timestep",
        f"must be within 0.0001..0.005 s, got {ph.timestep}",
    )
    steps = ph.tick / ph.timestep
    _require(
        abs(steps - round(steps)) < 1e-9 and round(steps) >= 1,
        src,
        "[physics] tick",
        f"must be a whole multiple of the timestep {ph.timestep} s, got {ph.tick}",
    )
    _require(
        0.0 < ph.lateral_limit_deg <= 60.0,
        src,
        "[physics] lateral_limit_deg",
        f"must be within 0..60 deg, got {ph.lateral_limit_deg}",
    )
    _require(
        0.0001 <= ph.torsional_friction <= 0.25,
        src,
        "[physics] torsional_friction",
        f"must be within 0.0001..0.25 m (the shell radius), got {ph.torsional_friction}",
    )

    ini = Initial(**{k: float(v) for k, v in t["initial"].items()})
    _require(0.0 <= ini.soc <= 1.0, src, "[initial] soc", f"must be within 0..1, got {ini.soc}")
    for name, v in (
        ("forward_deg", ini.forward_deg),
        ("lateral_deg", ini.lateral_deg),
        ("heading_deg", ini.heading_deg),
    ):
        _require(
            v is None or abs(v) <= 180, src, f"[initial] {name}", "must be within -180..180 deg"
        )

    if mode == "closed-loop" and _clean("[physics]"):
        per = fw.tick / ph.tick
        _require(
            abs(per - round(per)) < 1e-9 and round(per) >= 1,
            src,
            "[firmware] tick",
            f"must be a whole multiple of the twin tick {ph.tick} s, got {fw.tick}",
        )
    if timed and _clean("[firmware] tick"):
        _require(
            abs(ph.tick - ph.timestep) < 1e-12,
            src,
            "[physics] tick",
            f"must equal the timestep {ph.timestep} s while [firmware] timing_scale > 0 (the "
            f"Mega's delays resolve to the twin tick), got {ph.tick}; leave it out",
        )
    _require(
        not _clean("duration") or 0.0 <= ini.release_s <= top["duration"],
        src,
        "[initial] release_s",
        f"must be within 0..duration s, got {ini.release_s}",
    )
    period = float(t["trace"].get("period", Scenario.trace_period))
    per_tick = period / ph.tick
    _require(
        not _clean("[physics]", "[firmware] tick")
        or (round(per_tick) >= 1 and abs(per_tick - round(per_tick)) < 1e-9),
        src,
        "[trace] period",
        f"must be a whole multiple of the tick {ph.tick} s, got {period}",
    )
    seed = top.get("seed", 1)
    _require(seed >= 0, src, "seed", f"must be >= 0, got {seed}")
    return Scenario(
        duration=float(top["duration"]),
        seed=seed,
        name=top.get("name", ""),
        description=top.get("description", ""),
        trace_period=period,
        terrain=ter,
        drive=drive,
        physics=ph,
        initial=ini,
        sensors=Sensors(**t["sensors"]),
        battery=Battery(**t["battery"]),
        firmware=fw,
        radio=_radio(t["radio"], src),
    )


def _check_ramp(ter: Terrain, src: str) -> None:
    for key, lo, hi in (
        ("ramp_start", -100.0, 100.0),
        ("ramp_length", 0.5, 100.0),
        ("plateau_length", 0.5, 200.0),
        ("ramp_width", 1.0, 100.0),
        ("crest_radius", 0.0, 5.0),
    ):
        v = getattr(ter, key)
        _require(
            lo <= v <= hi, src, f"[terrain] {key}", f"must be within {lo:g}..{hi:g} m, got {v}"
        )
    if ter.kind != "ramp":
        return
    _require(
        0.0 < ter.slope_deg <= 30.0,
        src,
        "[terrain] slope_deg",
        f"must be > 0 and <= 30 deg for a ramp (it rises towards +x), got {ter.slope_deg}",
    )
    a = math.radians(ter.slope_deg)
    crest_run = ter.crest_radius * math.tan(a / 2.0) * math.cos(a)
    _require(
        not _clean("[terrain] ramp_length", "[terrain] slope_deg") or crest_run < ter.ramp_length,
        src,
        "[terrain] crest_radius",
        f"{ter.crest_radius} m rounds off more than the whole {ter.ramp_length} m incline "
        "(lower crest_radius or lengthen ramp_length)",
    )
    _require(
        ter.plateau_length >= ter.ramp_min_plateau,
        src,
        "[terrain] plateau_length",
        f"must be at least {ter.ramp_min_plateau:.2f} m for this incline and crest (the "
        f"incline's box and the crest's cylinder end under the plateau), got {ter.plateau_length}",
    )


def _radio(raw: dict[str, Any], src: str) -> Radio:
    r = Radio(
        **{k: (float(v) if k in ("loss", "mean_burst", "ard_us") else v) for k, v in raw.items()}
    )
    _require(
        r.model in RADIO_MODELS,
        src,
        "[radio] model",
        f"must be one of {', '.join(RADIO_MODELS)}, got {r.model!r}",
    )
    _require(
        r.air_rate in (250_000, 1_000_000, 2_000_000),
        src,
        "[radio] air_rate",
        f"must be 250000, 1000000 or 2000000 bit/s, got {r.air_rate}",
    )
    _require(0.0 <= r.loss <= 1.0, src, "[radio] loss", f"must be within 0..1, got {r.loss}")
    _require(r.mean_burst >= 1.0, src, "[radio] mean_burst", f"must be >= 1, got {r.mean_burst}")
    if r.mean_burst > 1.0:  # Gilbert-Elliott: bursts this long cannot lose more than this
        top = r.mean_burst / (1.0 + r.mean_burst)
        _require(
            r.loss <= top + 1e-12,
            src,
            "[radio] loss",
            f"{r.loss} cannot come in bursts of {r.mean_burst} packets (at most {top:.3f}; "
            "use mean_burst = 1 for independent losses)",
        )
    _require(0 <= r.arc <= 15, src, "[radio] arc", f"must be within 0..15, got {r.arc}")
    steps = r.ard_us / 250.0
    _require(
        1 <= round(steps) <= 16 and abs(steps - round(steps)) < 1e-9,
        src,
        "[radio] ard_us",
        f"must be 250..4000 us in steps of 250 us, got {r.ard_us}",
    )
    return r


def _check_timing(fw: Firmware, src: str) -> None:
    from sim.imu_calibration import CALIBRATIONS

    _require(
        fw.accel_calibration in CALIBRATIONS,
        src,
        "[firmware] accel_calibration",
        f"must be one of {', '.join(map(repr, CALIBRATIONS))}, got {fw.accel_calibration!r}",
    )
    _require(
        0.0 <= fw.timing_scale <= 10.0,
        src,
        "[firmware] timing_scale",
        f"must be within 0..10 (1 = the Mega, 0 = no delays), got {fw.timing_scale}",
    )
    _require(
        0 <= fw.dlpf_cfg <= 6,
        src,
        "[firmware] dlpf_cfg",
        f"must be an MPU-6050 DLPF_CFG 0..6, got {fw.dlpf_cfg}",
    )
    for key in ("compute_delay_s", "escon_tau_s"):
        v = getattr(fw, key)
        _require(0.0 <= v <= 0.05, src, f"[firmware] {key}", f"must be within 0..0.05 s, got {v}")


def _firmware_params(raw: Mapping[str, Any], src: str) -> dict[str, float]:
    """[firmware.params] as the core's float table; ``steer_mode`` is named by its mode."""
    from sim.firmware import STEER_MODES

    out: dict[str, float] = {}
    for name, v in raw.items():
        if name == "steer_mode":
            _require(
                v in STEER_MODES,
                src,
                "[firmware.params] steer_mode",
                f"must be one of {', '.join(map(repr, STEER_MODES))}, got {v!r}",
            )
            out[name] = float(STEER_MODES.index(v))
            continue
        _require(not isinstance(v, str), src, f"[firmware.params] {name}", "must be a number")
        out[name] = float(v)
    return out


def _check_firmware_params(fw: Firmware, src: str) -> None:
    from sim.firmware import PARAM_NAMES  # the struct layout only; the library is not loaded

    for name, _ in fw.params:
        _require(
            name in PARAM_NAMES,
            src,
            f"[firmware.params] {name}",
            "is not a firmware parameter (see firmware/include/rover_core.h, rc_params)",
        )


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
