"""``spherebench bench battery``: the battery estimator against the twin's truth on a mission.

The twin flies a closed-loop scenario (default: the built-in ``battery_mission_60min``) with the
C firmware in the loop. The estimator (:mod:`estimator.battery`) gets exactly what the ground
station gets: every MAVLink frame that reaches the ground is parsed by the real codec
(:class:`protocol.codec.MavCodec`) and each decoded SB_MOTORS message goes to
:meth:`BatteryEstimator.on_message` (``pack_voltage`` mV and ``pack_current`` cA of the 10-bit
ADC, 10 Hz, timed by ``time_boot_ms``). The estimator's capacity and R0 are off from the truth
(default x 0.95 and x 1.2); its start-up SoC and current offset come from its own rest window.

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
  ``remaining_error_min_at_50pct`` is scored at the nominal mix: it is the figure the target
  was set for (the thesis's endurance regime, ~47 min left at 50 %), and the present draw of a
  twin mission on the flat is ~0.7 A, where 3 min of ~7 h left is 0.35 % of the capacity,
  finer than the +-5 % capacity error allows without a full-discharge capacity measurement.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from estimator.battery import BatteryEstimator, EstimatorParams
from estimator.battery_calibration import (
    CalibrationError,
    DividerCalibration,
    calibrate,
    format_calibration,
    parse_calibration,
)
from protocol.codec import MavCodec, Message
from sim.battery import PackParams
from sim.runner import run_scenario
from sim.scenario import Scenario, load_scenario
from sim.sil import GroundLink, closed_loop_twin

DEFAULT_SCENARIO = "battery_mission_60min"
TARGET_SOC_ERROR_PCT = 2.0
TARGET_REMAINING_ERROR_MIN = 3.0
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


def read_calibration(path: str | Path) -> DividerCalibration:
    """A calibration file (TOML, :mod:`estimator.battery_calibration`); one-line errors."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(
            f"{p}: cannot read the calibration file ({getattr(exc, 'strerror', None) or exc}); "
            "give the path of the TOML written at calibration"
        ) from None
    return parse_calibration(text, str(p))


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
    capacity_factor: float = 0.95,
    r0_factor: float = 1.2,
    pack: PackParams | None = None,
    calibration: str | Path | DividerCalibration | None = None,
) -> dict[str, Any]:
    """Run the scenario, feed the estimator and return the report (see the module docstring).
    ``calibration``: a calibration file or object; None performs the simulated procedure."""
    pack = pack or PackParams()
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
    twin = closed_loop_twin(sc)
    adc = twin.sensors.adc_model
    taps: list[SbMotorsTap] = []

    def tap(op: GroundLink) -> GroundLink:
        taps.append(SbMotorsTap(op))
        return taps[-1]

    res = run_scenario(sc, twin=twin, wrap_operator=tap)
    msgs = taps[0].messages
    tr = res.trace
    if cal_given is None:
        cal = simulated_calibration(tr["t"], tr["pack_voltage_v"], msgs, sc.seed)
        with tempfile.TemporaryDirectory() as d:  # through the user's file path, both ways
            f = Path(d) / "battery_calibration.toml"
            f.write_text(format_calibration(cal), encoding="utf-8")
            cal = read_calibration(f)
    else:
        cal = cal_given
    params = EstimatorParams.from_pack(pack, capacity_factor, r0_factor, voltage_scale=cal.gain)
    out = run_estimator(params, msgs)
    raw = run_estimator(EstimatorParams.from_pack(pack, capacity_factor, r0_factor), msgs)
    t = out["t"]
    soc_true = np.interp(t, tr["t"], tr["soc"])
    after = t >= 60.0

    def err_max(x: np.ndarray) -> float | None:
        e = np.abs(x[after] - soc_true[after])
        return float(100.0 * np.nanmax(e)) if e.size and np.isfinite(e).any() else None

    rem: dict[str, float | None] = {"t_s": None}
    err_present = err_nominal = None
    cross = np.flatnonzero((soc_true <= 0.5) & np.isfinite(out["soc"]))
    if cross.size:
        k = int(cross[0])
        draw = float(out["draw_a"][k])
        q_true_as = soc_true[k] * pack.capacity_ah * 3600.0  # A s to empty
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
        err_nominal = abs(out["remaining_nominal_s"][k] - true_nom_s) / 60.0
    dt = np.diff(t)
    return {
        "scenario": sc.name,
        "duration_s": sc.duration,
        "capacity_factor": capacity_factor,
        "r0_factor": r0_factor,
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
        "remaining_error_min_at_50pct": err_nominal,
        "remaining_error_min_at_50pct_present_draw": err_present,
        "remaining_at_50pct": rem,
        "warnings": {
            "low_at_end": bool(len(t) and out["low"][-1]),
            "critical_at_end": bool(len(t) and out["critical"][-1]),
        },
        "targets": {
            "soc_error_max_pct": TARGET_SOC_ERROR_PCT,
            "remaining_error_min_at_50pct": TARGET_REMAINING_ERROR_MIN,
        },
        "wall_s": res.summary["wall_seconds"],
    }


def format_battery(r: dict[str, Any]) -> str:
    """A short text report of :func:`bench_battery`'s result."""

    def f(x: float | None, unit: str) -> str:
        return "n/a" if x is None else f"{x:.2f} {unit}"

    rem, cal = r["remaining_at_50pct"], r["calibration"]
    lines = [
        f"battery estimator on {r['scenario']} ({r['duration_s']:.0f} s, capacity x"
        f"{r['capacity_factor']}, R0 x{r['r0_factor']}); true SoC "
        f"{r['soc_true']['start']:.3f} -> {r['soc_true']['end']:.3f}, mean draw "
        f"{r['mean_current_a']:.2f} A; {r['telemetry']['sb_motors']} SB_MOTORS messages",
        f"  divider calibration ({cal['source']}): gain {cal['gain']:.5f} "
        f"({cal['reference_v']:.2f} V / {cal['telemetered_v']:.3f} V), off by "
        f"{cal['gain_error_pct']:+.3f} %",
        f"  soc_error_max_pct (t >= 60 s):    {f(r['soc_error_max_pct'], '%')}"
        f"  (target <= {TARGET_SOC_ERROR_PCT} %)",
        f"    coulomb only: {f(r['soc_error_max_pct_coulomb_only'], '%')}, EKF without divider"
        f" calibration: {f(r['soc_error_max_pct_uncalibrated_divider'], '%')}",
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
            f"error {f(r['remaining_error_min_at_50pct_present_draw'], 'min')} (not scored)",
        ]
    return "\n".join(lines)
