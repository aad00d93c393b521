"""``spherebench bench battery``: the battery estimator against the twin's truth on a mission.

The twin flies a closed-loop scenario (default: the built-in ``battery_mission_60min``) with the
C firmware in the loop. The estimator (:mod:`estimator.battery`) gets exactly what the ground
station gets: every MAVLink frame that reaches the ground is parsed by the real codec
(:class:`protocol.codec.MavCodec`) and each decoded SB_MOTORS message goes to
:meth:`BatteryEstimator.on_message` (``pack_voltage`` mV and ``pack_current`` cA of the 10-bit
ADC, 10 Hz, timed by ``time_boot_ms``). The estimator knows only what a user knows: the twin's
pack is one unit drawn from the scenario seed (:func:`sim.battery.unit_variation`: OCV offset
+-20 mV per cell, capacity +-5 %, R0 +-20 %), and the estimator's model comes from the user's
pulse-rest OCV test (:func:`estimator.battery_calibration.fit_ocv_log`), which the bench performs
on that unit as the team would (:func:`simulated_ocv_test`: the test's schedule on a copy of the
unit's pack at SoC 1, logged at 1 Hz through the rover's own ADC, with the divider calibration
applied). ``capacity_factor`` / ``r0_factor`` scale the fitted capacity and R0 (e.g. ageing since
the test; default 1). Beside it, ``soc_error_max_pct_published_curve`` is the datasheet model
alone (:meth:`EstimatorParams.datasheet`: the published curve of
:mod:`estimator.cell_chemistry`, label capacity, typical resistances), which is what the live
ground station runs without a fitted model. Its start-up SoC and current offset come from its own
rest window.

Missions: the light one (default ``battery_mission_60min``, on the flat) and, when the default
scenario is asked for, the heavy one under ``heavy`` (``battery_mission_heavy``: 8 deg slope, 25
% climbing; 5 min, short but representative: it crosses 50 % SoC after ~2 min).

Divider calibration (:mod:`estimator.battery_calibration`): with ``calibration=FILE`` the
user's file is read. Without it the bench performs the team's procedure on the twin: at
``CAL_AT_S`` (pack at rest: no current before the mission's first 2 s) a simulated reference
voltmeter reads the twin's true terminal voltage with a 0.1 % of reading accuracy (one uniform
draw per seed) plus 2 digits of 10 mV (uniform), the telemetered SB_MOTORS voltages timed in
[``CAL_FROM_S``, ``CAL_UNTIL_S``) are averaged, the calibration is written as the user's TOML
file and read back through the same parser a user's file goes through. The figure without
calibration is reported alongside.

Figures (truth interpolated from the trace at each SB_MOTORS time):

* ``soc_error_max_pct``: max over samples with t >= 60 s of |SoC_est - SoC_true| (percent).
* remaining time at the first sample whose true SoC is <= 0.5, against the time the twin's
  pack takes to reach empty (SoC 0: the truth has no earlier cut-off) at the same constant
  current: R_true = SoC_true C_true 3600 / I. Two currents: the estimator's low-pass present
  draw I_f (``..._present_draw``) and the nominal mix of thesis section 3.6, I_nom = 6.33 A.
  ``remaining_error_min_at_50pct`` is scored at the nominal mix (the thesis's endurance
  regime, ~47 min left at 50 %); ``remaining_error_pct_at_50pct_present_draw`` is the present
  draw error over the true remaining time (percent; target 5 % on the light mission) and the
  heavy mission's ``remaining_error_min_at_50pct_present_draw`` has the 3 min target
  (mirrored at the top as ``heavy_remaining_error_min_at_50pct_present_draw``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from estimator.battery import BatteryEstimator, EstimatorParams
from estimator.battery_calibration import (
    OCV_TEST_CURRENT_A,
    OCV_TEST_PULSE_S,
    OCV_TEST_REST_S,
    DividerCalibration,
    calibrate,
    fit_ocv_log,
    format_calibration,
)
from groundstation.calibration_file import read_calibration
from protocol.codec import MavCodec, Message
from sim.battery import BatteryPack, PackParams
from sim.runner import run_scenario
from sim.scenario import Scenario, ScenarioError, load_scenario
from sim.sensors import AdcModel, ImuSpec
from sim.sil import GroundLink, closed_loop_twin
from sim.twin import Twin
from spherebench.output import emit

DEFAULT_SCENARIO = "battery_mission_60min"
HEAVY_SCENARIO = "battery_mission_heavy"
TARGET_SOC_ERROR_PCT = 2.0
TARGET_REMAINING_ERROR_MIN = 3.0
TARGET_REMAINING_ERROR_PCT_LIGHT = 5.0
"""Light mission: remaining time at the present draw within this percent of the truth."""
CAL_AT_S = 1.5
"""Time (s) of the simulated voltmeter reading (armed, 0 m/s reference: no pack current)."""
CAL_FROM_S, CAL_UNTIL_S = 1.0, 1.95
"""Telemetry timed in [CAL_FROM_S, CAL_UNTIL_S) s is averaged for the calibration: apart from
the estimator's own start-up window (t < 0.9 s), so that the two see independent ADC noise, as
when the calibration was done on another day."""
VOLTMETER_ACCURACY = 0.001
"""Simulated reference voltmeter: +- fraction of reading (uniform, one draw per seed)."""
VOLTMETER_DIGIT_V = 0.01
"""Simulated reference voltmeter: resolution (V); +- 2 digits of it, uniform."""


class SbMotorsTap:
    """A GroundLink that decodes what reaches the ground station with the real codec and keeps
    the SB_MOTORS messages (with their arrival time, s), then passes the bytes on."""

    def __init__(self, inner: GroundLink) -> None:
        """Wrap the ground side ``inner`` (the scenario's scripted operator)."""
        self.inner = inner
        self.codec = MavCodec()
        self.messages: list[Message] = []

    def to_rover(self, now: float) -> bytes:
        """What the ground station sends at ``now`` (s): passed through."""
        return self.inner.to_rover(now)

    def from_rover(self, data: bytes, now: float) -> None:
        """Bytes that reached the ground at ``now`` (s): decoded, SB_MOTORS kept."""
        if data:
            for msg in self.codec.feed(data):
                if msg.get_type() == "SB_MOTORS":
                    self.messages.append(msg)
        self.inner.from_rover(data, now)

    def summary(self) -> dict:
        """The inner link's summary."""
        return self.inner.summary()


def simulated_calibration(
    t_trace: np.ndarray, v_true: np.ndarray, messages: list[Message], seed: int
) -> DividerCalibration:
    """The team's one-reading divider calibration performed on the twin (module docstring):
    the reference voltmeter on the true terminal voltage at CAL_AT_S, the mean telemetered
    voltage of the SB_MOTORS messages timed in [CAL_FROM_S, CAL_UNTIL_S)."""
    rng = np.random.default_rng([seed, 0xCA1])
    true_v = float(np.interp(CAL_AT_S, t_trace, v_true))
    reading = true_v * (1.0 + rng.uniform(-1.0, 1.0) * VOLTMETER_ACCURACY)
    reading = round(reading + 2.0 * VOLTMETER_DIGIT_V * rng.uniform(-1.0, 1.0), 2)
    tele = [
        m.pack_voltage / 1000.0
        for m in messages
        if CAL_FROM_S <= m.time_boot_ms / 1000.0 < CAL_UNTIL_S
    ]
    return calibrate(reading, tele, "simulated DMM, 0.1 % + 2 digits (10 mV)")


def simulated_ocv_test(
    pack: PackParams,
    adc: AdcModel | None = None,
    gain: float = 1.0,
    seed: int = 0,
    current_a: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The user's pulse-rest OCV test (:mod:`estimator.battery_calibration`) on a copy of the
    unit's pack from SoC 1: (t s, V, A) at 1 Hz. With ``adc``: as the rover's ADC reads them
    (its divider error and current offset, noise of its own), volts times the divider ``gain``;
    without: a precise logger (1 mV, 1 mA). ``current_a``: the pulse current (A; default
    OCV_TEST_CURRENT_A scaled to the pack's capacity, C/2). The twin's table ends at SoC 0,
    where a real cell's voltage collapses: the discharger's cut-off ends the pulse there."""
    amps_pulse = (
        current_a if current_a is not None else OCV_TEST_CURRENT_A * pack.capacity_ah / 10.0
    )
    truth = BatteryPack(pack, soc=1.0)
    cur: list[float] = []
    volts: list[float] = []

    def run(amps: float, seconds: int) -> None:
        for _ in range(seconds):
            if amps > 0.0 and truth.soc <= 0.0:
                return
            volts.append(truth.step(amps, 1.0))
            cur.append(amps)

    run(0.0, round(OCV_TEST_REST_S))
    for _ in range(100):
        run(amps_pulse, round(OCV_TEST_PULSE_S))
        run(0.0, round(OCV_TEST_REST_S))
        if truth.soc <= 0.0:
            break
    t = np.arange(1.0, len(volts) + 1.0)
    v, i = np.asarray(volts), np.asarray(cur)
    if adc is not None:
        meter = AdcModel(adc.spec, np.random.default_rng([seed, 0x0C7]))
        meter.divider_error, meter.current_offset_a = adc.divider_error, adc.current_offset_a
        v, i = meter.raw_to_si(meter.sample(t, v, i))
        v = v * gain
    return t, np.round(v * 1000.0) / 1000.0, np.round(i * 1000.0) / 1000.0


def run_estimator(params: EstimatorParams, messages: list[Message]) -> dict[str, np.ndarray]:
    """The estimator over SB_MOTORS messages, one row each: ``t`` (s, from time_boot_ms),
    ``soc``, ``soc_coulomb``, ``draw_a``, ``remaining_s``, ``remaining_nominal_s``,
    ``charge_used_ah``, ``low``, ``critical`` (NaN / False before the start-up window ends)."""
    est = BatteryEstimator(params)
    n = len(messages)
    keys = ("soc", "soc_coulomb", "draw_a", "remaining_s", "remaining_nominal_s", "charge_used_ah")
    out = {k: np.full(n, np.nan) for k in keys}
    out["t"] = np.array([m.time_boot_ms / 1000.0 for m in messages])
    out["low"] = np.zeros(n, dtype=bool)
    out["critical"] = np.zeros(n, dtype=bool)
    for k, msg in enumerate(messages):
        e = est.on_message(msg)
        if e is None:
            continue
        for key in keys:
            out[key][k] = getattr(e, key)
        out["low"][k], out["critical"][k] = e.low, e.critical
    return out


def bench_battery(
    scenario: Scenario | str = DEFAULT_SCENARIO,
    capacity_factor: float = 1.0,
    r0_factor: float = 1.0,
    pack: PackParams | None = None,
    calibration: str | Path | DividerCalibration | None = None,
    heavy: Scenario | str | None = "auto",
) -> dict[str, Any]:
    """Run the scenario, feed the estimator and return the report (see the module docstring).
    ``pack``: the exact unit to fly (None: the thesis pack varied by the scenario seed);
    ``calibration``: a divider calibration file or object (None: the simulated procedure);
    ``heavy``: a second mission reported under ``heavy`` ("auto": the heavy built-in when
    ``scenario`` is the default light one, else none)."""
    if isinstance(heavy, str) and heavy == "auto":
        heavy = HEAVY_SCENARIO if scenario == DEFAULT_SCENARIO else None
    report = _bench_one(scenario, capacity_factor, r0_factor, pack, calibration)
    if heavy is not None:
        h = _bench_one(heavy, capacity_factor, r0_factor, pack, calibration)
        report["heavy"] = h
        report["heavy_remaining_error_min_at_50pct_present_draw"] = h[
            "remaining_error_min_at_50pct_present_draw"
        ]
        report["targets"]["heavy_remaining_error_min_at_50pct_present_draw"] = (
            TARGET_REMAINING_ERROR_MIN
        )
        report["wall_s"] += h["wall_s"]
    return report


def _bench_one(
    scenario: Scenario | str,
    capacity_factor: float,
    r0_factor: float,
    pack: PackParams | None,
    calibration: str | Path | DividerCalibration | None,
) -> dict[str, Any]:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if sc.drive.mode != "closed-loop":
        raise ValueError(f"bench battery needs a closed-loop scenario, got {sc.drive.mode!r}")
    cal_given = (
        None
        if calibration is None
        else (
            calibration
            if isinstance(calibration, DividerCalibration)
            else read_calibration(calibration)
        )
    )
    twin = (
        closed_loop_twin(sc)
        if pack is None
        else Twin(sc, imu=ImuSpec(rate_hz=1.0 / sc.firmware.tick), record_sensors=False, pack=pack)
    )
    unit = twin.battery.params  # the truth: only the simulated test and the scoring see it
    adc = twin.sensors.adc_model
    taps: list[SbMotorsTap] = []

    def tap(op: GroundLink) -> GroundLink:
        taps.append(SbMotorsTap(op))
        return taps[-1]

    res = run_scenario(sc, twin=twin, wrap_operator=tap)
    msgs = taps[0].messages
    tr = res.trace
    team_cal = simulated_calibration(tr["t"], tr["pack_voltage_v"], msgs, sc.seed)
    if cal_given is None:
        with tempfile.TemporaryDirectory() as d:  # through the user's file path, both ways
            f = Path(d) / "battery_calibration.toml"
            f.write_text(format_calibration(team_cal), encoding="utf-8")
            cal = read_calibration(f)
    else:
        cal = cal_given
    # the team's pulse-rest test, logged with the team's divider calibration applied
    fit = fit_ocv_log(*simulated_ocv_test(unit, adc, team_cal.gain, sc.seed))
    fitted = EstimatorParams.from_fit(fit, capacity_factor, r0_factor)
    params = dataclasses.replace(fitted, voltage_scale=cal.gain)
    out = run_estimator(params, msgs)
    raw = run_estimator(fitted, msgs)
    published = run_estimator(EstimatorParams.datasheet(voltage_scale=cal.gain), msgs)
    t = out["t"]
    soc_true = np.interp(t, tr["t"], tr["soc"])
    after = t >= 60.0

    def err_max(x: np.ndarray) -> float | None:
        e = np.abs(x[after] - soc_true[after])
        return float(100.0 * np.nanmax(e)) if e.size and np.isfinite(e).any() else None

    rem: dict[str, float | None] = {"t_s": None}
    err_present = err_nominal = err_present_pct = None
    cross = np.flatnonzero((soc_true <= 0.5) & np.isfinite(out["soc"]))
    if cross.size:
        k = int(cross[0])
        draw = float(out["draw_a"][k])
        q_true_as = soc_true[k] * unit.capacity_ah * 3600.0  # A s to empty
        true_s = q_true_as / draw if draw > 1e-6 else math.inf
        true_nom_s = q_true_as / params.nominal_current_a
        rem = {
            "t_s": float(t[k]),
            "soc_true": float(soc_true[k]),
            "soc_est": float(out["soc"][k]),
            "draw_a": draw,
            "nominal_current_a": params.nominal_current_a,
            "present_est_min": out["remaining_s"][k] / 60.0,
            "present_true_min": true_s / 60.0,
            "nominal_est_min": out["remaining_nominal_s"][k] / 60.0,
            "nominal_true_min": true_nom_s / 60.0,
        }
        err_present = abs(out["remaining_s"][k] - true_s) / 60.0
        err_present_pct = 100.0 * abs(out["remaining_s"][k] - true_s) / true_s
        err_nominal = abs(out["remaining_nominal_s"][k] - true_nom_s) / 60.0
    dt = np.diff(t)
    return {
        "scenario": sc.name,
        "seed": sc.seed,
        "duration_s": sc.duration,
        "capacity_factor": capacity_factor,
        "r0_factor": r0_factor,
        "unit": {
            "ocv_offset_cell_v": unit.ocv_offset_cell_v,
            "capacity_ah": unit.capacity_ah,
            "r0_ohm": unit.r0_ohm,
        },
        "ocv_model": {
            "source": "pulse-rest OCV test fit (estimator.battery_calibration.fit_ocv_log)",
            "rests": fit.rests,
            "capacity_ah": fit.capacity_ah,
            "r0_ohm": fit.r0_ohm,
            "r1_ohm": fit.r1_ohm,
            "c1_f": fit.c1_f,
        },
        "adc": {"divider_error": adc.divider_error, "current_offset_a": adc.current_offset_a},
        "calibration": {
            "source": "file" if cal_given is not None else "simulated voltmeter reading",
            "reference_v": cal.reference_v,
            "telemetered_v": cal.telemetered_v,
            "samples": cal.samples,
            "gain": cal.gain,
            # the gain a perfect calibration would find (the twin's divider, known only here)
            "gain_error_pct": 100.0 * (cal.gain * (1.0 + adc.divider_error) - 1.0),
        },
        "telemetry": {
            "sb_motors": len(msgs),
            "rate_hz": float(1.0 / np.median(dt)) if dt.size else None,
            "frames_ok": taps[0].codec.frames_ok,
        },
        "soc_true": {"start": float(tr["soc"][0]), "end": float(tr["soc"][-1])},
        "mean_current_a": float(np.mean(tr["pack_current_a"])),
        "charge_used_ah": {
            "estimate": float(out["charge_used_ah"][-1]) if len(t) else None,
            "true": float(res.summary["charge_used_mah"]) / 1000.0,
        },
        "soc_error_max_pct": err_max(out["soc"]),
        "soc_error_max_pct_coulomb_only": err_max(out["soc_coulomb"]),
        "soc_error_max_pct_uncalibrated_divider": err_max(raw["soc"]),
        "soc_error_max_pct_published_curve": err_max(published["soc"]),
        "remaining_error_min_at_50pct": err_nominal,
        "remaining_error_min_at_50pct_present_draw": err_present,
        "remaining_error_pct_at_50pct_present_draw": err_present_pct,
        "remaining_at_50pct": rem,
        "warnings": {
            "low_at_end": bool(len(t) and out["low"][-1]),
            "critical_at_end": bool(len(t) and out["critical"][-1]),
        },
        "targets": {
            "soc_error_max_pct": TARGET_SOC_ERROR_PCT,
            "remaining_error_min_at_50pct": TARGET_REMAINING_ERROR_MIN,
            "remaining_error_pct_at_50pct_present_draw": TARGET_REMAINING_ERROR_PCT_LIGHT,
        },
        "wall_s": res.summary["wall_seconds"],
    }


def format_battery(r: dict[str, Any]) -> str:
    """A short text report of :func:`bench_battery`'s result (and of its ``heavy`` mission)."""

    def f(x: float | None, unit: str) -> str:
        return "n/a" if x is None else f"{x:.2f} {unit}"

    rem, cal, u, m = r["remaining_at_50pct"], r["calibration"], r["unit"], r["ocv_model"]
    lines = [
        f"battery estimator on {r['scenario']} ({r['duration_s']:.0f} s, seed {r['seed']}); "
        f"true SoC {r['soc_true']['start']:.3f} -> {r['soc_true']['end']:.3f}, mean draw "
        f"{r['mean_current_a']:.2f} A; {r['telemetry']['sb_motors']} SB_MOTORS messages",
        f"  unit: OCV {1000 * u['ocv_offset_cell_v']:+.1f} mV/cell, {u['capacity_ah']:.3f} Ah, "
        f"R0 {1000 * u['r0_ohm']:.1f} mOhm; pulse-test fit: {m['capacity_ah']:.3f} Ah, R0 "
        f"{1000 * m['r0_ohm']:.1f} mOhm ({m['rests']} rests); capacity x{r['capacity_factor']}, "
        f"R0 x{r['r0_factor']}",
        f"  divider calibration ({cal['source']}): gain {cal['gain']:.5f} "
        f"({cal['reference_v']:.2f} V / {cal['telemetered_v']:.3f} V), off by "
        f"{cal['gain_error_pct']:+.3f} %",
        f"  soc_error_max_pct (t >= 60 s):    {f(r['soc_error_max_pct'], '%')}"
        f"  (target <= {TARGET_SOC_ERROR_PCT} %)",
        f"    coulomb only: {f(r['soc_error_max_pct_coulomb_only'], '%')}, EKF without divider"
        f" calibration: {f(r['soc_error_max_pct_uncalibrated_divider'], '%')}, published curve"
        f" (no pulse test): {f(r['soc_error_max_pct_published_curve'], '%')}",
        "  remaining_error_min_at_50pct (nominal mix): "
        f"{f(r['remaining_error_min_at_50pct'], 'min')}"
        f"  (target <= {TARGET_REMAINING_ERROR_MIN} min)",
    ]
    if rem["t_s"] is not None:
        lines += [
            f"    at t = {f(rem['t_s'], 's')}, nominal mix {rem['nominal_current_a']:.2f} A: "
            f"estimate {f(rem['nominal_est_min'], 'min')}, "
            f"truth {f(rem['nominal_true_min'], 'min')}",
            f"    at the present draw {rem['draw_a']:.2f} A: estimate "
            f"{f(rem['present_est_min'], 'min')}, truth {f(rem['present_true_min'], 'min')}, "
            f"error {f(r['remaining_error_min_at_50pct_present_draw'], 'min')} = "
            f"{f(r['remaining_error_pct_at_50pct_present_draw'], '%')}",
        ]
    if "heavy" in r:
        lines += ["", "heavy mission:"] + ["  " + x for x in format_battery(r["heavy"]).split("\n")]
    return "\n".join(lines)


def cmd_bench_battery(args: argparse.Namespace) -> int:
    """``spherebench bench battery``: the battery estimator against the twin on a mission; exit
    1 when a target is missed."""
    try:
        report = bench_battery(args.scenario, calibration=args.calibration)
    except (ValueError, FileNotFoundError) as exc:
        raise ScenarioError(str(exc)) from None
    emit(report, args.json, [format_battery(report)], drop=())
    t = report["targets"]
    ok = [report[k] is not None and report[k] <= t[k] for k in t]
    return 0 if all(ok) else 1


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Add ``battery`` to the ``bench`` subparsers."""
    bbat = bsub.add_parser("battery", help="battery estimator against the twin on a mission")
    bbat.add_argument(
        "--scenario", default="battery_mission_60min", help="closed-loop scenario file or name"
    )
    bbat.add_argument(
        "--battery-calibration",
        "--calibration",  # the old name, kept
        dest="calibration",
        metavar="FILE.toml",
        help="the pack voltage divider's calibration, as `gcs --battery-calibration` takes it "
        "(default: simulate the voltmeter reading)",
    )
    bbat.add_argument("--json", action="store_true", help="print the report as JSON")
    bbat.set_defaults(func=cmd_bench_battery)
