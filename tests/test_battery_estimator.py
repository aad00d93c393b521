"""Battery estimator (estimator/battery.py), its capacity learner, divider calibration and the
pulse-rest OCV fit; the truth in the synthetic runs is sim.battery's BatteryPack, the estimator
gets only what a user knows (the datasheet model, or the fit of a pulse-rest log)."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimator import cell_chemistry as chem
from estimator.battery import BatteryEstimator, Debounce, EstimatorParams, nominal_current_a
from estimator.battery_calibration import (
    CalibrationError,
    OcvFit,
    calibrate,
    fit_ocv_log,
    format_calibration,
    parse_calibration,
)
from estimator.energy import budget
from protocol.codec import MavCodec, dialect
from sim.battery import BatteryPack, PackParams, unit_variation
from sim.sensors import AdcModel, AdcSpec
from spherebench.bench.battery import simulated_ocv_test

PACK = PackParams()
_FITS: dict[PackParams, OcvFit] = {}


def _fit(pack: PackParams) -> OcvFit:
    """The pulse-rest test fit of ``pack`` with a precise logger (cached per pack)."""
    if pack not in _FITS:
        _FITS[pack] = fit_ocv_log(*simulated_ocv_test(pack))
    return _FITS[pack]


def _ocv(p: EstimatorParams, soc: float) -> float:
    """The estimator's own OCV (V) at ``soc``: its table, interpolated."""
    return float(np.interp(soc, p.ocv_soc, p.ocv_v))


def _feed_rest(est: BatteryEstimator, volts: float, amps: float = 0.0) -> float:
    """Feed the start-up rest window; returns the time (s) it ended."""
    t = 0.0
    while est.update(t, volts, amps) is None:
        t += 0.1
    return t


def test_coulomb_counting_of_a_constant_current() -> None:
    p = EstimatorParams.from_pack(PACK, capacity_factor=1.05, r0_factor=0.8)
    est = BatteryEstimator(p)
    bias = 0.15  # the current sensor's zero offset: seen at rest, removed afterwards
    v50 = _ocv(p, 0.5)
    t0 = _feed_rest(est, v50, bias)  # OCV at SoC 0.5
    assert est.current_offset_a == pytest.approx(bias)
    i, dt, n = 3.0, 0.1, 6000  # 3 A for 600 s
    for k in range(1, n + 1):
        e = est.update(t0 + k * dt, v50 - 1.0, i + bias)
    assert e is not None
    assert e.charge_used_ah == pytest.approx(i * n * dt / 3600.0, rel=1e-9)
    assert e.soc_coulomb == pytest.approx(0.5 - i * n * dt / 3600.0 / p.capacity_ah, rel=1e-9)
    # the draw low-pass (tau 60 s) has settled on 3 A after 10 tau
    assert e.draw_a == pytest.approx(i, rel=1e-3)
    usable = e.soc * p.capacity_ah * 3600.0
    assert e.remaining_s == pytest.approx(usable / e.draw_a)
    assert e.remaining_nominal_s == pytest.approx(usable / nominal_current_a())


def test_nominal_current_is_chapter_3_hourly_charge() -> None:
    assert nominal_current_a() == pytest.approx(budget()["capacity_1h_ah"])


def test_initial_soc_from_resting_voltage_inverts_the_ocv() -> None:
    p = EstimatorParams.from_pack(PACK)
    est = BatteryEstimator(p)
    soc = 0.37
    _feed_rest(est, _ocv(p, soc))
    assert est.x[0] == pytest.approx(soc, abs=1e-9)


def test_ekf_converges_from_a_wrong_initial_soc() -> None:
    """Synthetic data from sim.battery's BatteryPack (known truth); the estimator has the
    pack's pulse-test fit with capacity x0.95 and R0 x1.2 and starts 15 % off (its rest window
    sees a wrong voltage)."""
    rng = np.random.default_rng(3)
    truth = BatteryPack(PACK, soc=0.8)
    p = EstimatorParams.from_fit(_fit(PACK), capacity_factor=0.95, r0_factor=1.2)
    est = BatteryEstimator(p)
    t = _feed_rest(est, _ocv(p, 0.65))
    assert abs(est.x[0] - truth.soc) > 0.1
    dt = 0.1
    for k in range(int(1200 / dt)):  # 20 min of a 0-6 A square wave with a 60-s period
        i = 6.0 if (k * dt) % 60.0 < 30.0 else 0.0
        v = truth.step(i, dt)
        t += dt
        e = est.update(t, v + rng.normal(0.0, 0.03), i + rng.normal(0.0, 0.05))
        if t > 600.0:
            assert e is not None and abs(e.soc - truth.soc) < 0.02
    assert e is not None and e.soc_sigma < 0.02


def test_debounce_needs_ten_seconds_to_raise_and_to_clear() -> None:
    d = Debounce(10.0)
    assert not d.update(True, 0.0)
    assert not d.update(True, 9.9)
    assert not d.update(False, 9.95)  # interrupted: the 10 s start again
    assert not d.update(True, 10.0)
    assert not d.update(True, 19.9)
    assert d.update(True, 20.0)
    assert d.update(False, 25.0)
    assert d.update(False, 34.9)
    assert not d.update(False, 35.0)


def test_low_and_critical_warnings_follow_the_soc_with_debounce() -> None:
    p = EstimatorParams.from_pack(PACK, low_soc=0.2, critical_soc=0.1)
    est = BatteryEstimator(p)
    v = _ocv(p, 0.15)
    t0 = _feed_rest(est, v)
    e = est.update(t0 + 9.0, v, 0.0)
    assert e is not None and not e.low and not e.critical
    e = est.update(t0 + 10.0, v, 0.0)
    assert e is not None and e.low and not e.critical


def _sb_motors(time_ms: int, mv: int, ca: int, setpoint_ca: int) -> dialect.MAVLink_message:
    """An SB_MOTORS message as the ground station gets it: encoded and decoded by the codec."""
    msg = dialect.MAVLink_sb_motors_message(
        time_ms, setpoint_ca, -setpoint_ca, 32767, 32767, mv, ca, 2
    )
    (out,) = MavCodec().feed(MavCodec().encode(msg))
    return out


def test_on_message_takes_sb_motors_in_mv_and_ca_timed_by_time_boot_ms() -> None:
    p = EstimatorParams.from_pack(PACK)
    by_msg, by_si = BatteryEstimator(p), BatteryEstimator(p)
    hb = dialect.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
    for k in range(40):
        mv, ca, sp = 30400 - 20 * k, 150 * (k > 12) + 7, 120 * (k > 20)
        e_msg = by_msg.on_message(_sb_motors(100 * k, mv, ca, sp))
        assert by_msg.on_message(hb) is e_msg  # other messages leave it as it was
        e_si = by_si.update(100 * k / 1000.0, mv / 1000.0, ca / 100.0, motors_off=sp == 0)
    assert e_msg == e_si
    assert e_msg is not None and e_msg.t == pytest.approx(3.9)


def test_motors_off_samples_refine_the_current_zero_and_others_do_not() -> None:
    est = BatteryEstimator(EstimatorParams.from_pack(PACK))
    t = _feed_rest(est, 30.0, 0.10)
    n_rest = round(t / 0.1)  # samples at 0, 0.1, .. 0.9 s; the one at t was a driving sample
    for k in range(1, 31):  # motors off: the sensor reads 0.16 A of pure offset
        est.update(t + 0.1 * k, 30.0, 0.16, motors_off=True)
    assert est.current_offset_a == pytest.approx((0.10 * n_rest + 0.16 * 30) / (n_rest + 30))
    before = est.current_offset_a
    est.update(t + 4.0, 29.0, 3.0)  # driving: no information on the zero
    assert est.current_offset_a == before


def test_out_of_order_sample_is_ignored() -> None:
    est = BatteryEstimator(EstimatorParams.from_pack(PACK))
    t0 = _feed_rest(est, 30.0)
    e1 = est.update(t0 + 1.0, 29.5, 5.0)
    assert est.update(t0 + 0.5, 29.5, 5.0) is e1


def test_firmware_reboot_keeps_counting_from_the_new_clock() -> None:
    est = BatteryEstimator(EstimatorParams.from_pack(PACK))
    t0 = _feed_rest(est, 30.0)
    for k in range(1, 101):  # 10 s at 3.6 A before the reboot: 0.01 Ah
        est.update(t0 + 0.1 * k, 29.5, 3.6)
    est.update(0.0, 29.5, 3.6)  # time_boot_ms starts again at 0
    for k in range(1, 101):  # and 10 s more
        e = est.update(0.1 * k, 29.5, 3.6)
    assert e is not None and e.charge_used_ah == pytest.approx(0.02, rel=1e-9)


def test_calibration_gain_is_reference_over_mean_telemetry_and_round_trips() -> None:
    cal = calibrate(30.12, [29.80, 29.84, 29.82], "DMM")
    assert cal.samples == 3
    assert cal.gain == pytest.approx(30.12 / 29.82)
    assert parse_calibration(format_calibration(cal), "cal.toml") == cal


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("reference_v = 30.0\ntelemetered_v = 25.0\n", "outside"),
        ("reference_v = 30.0\n", "missing telemetered_v"),
        ('reference_v = "30"\ntelemetered_v = 30.0\n', "must be a number"),
        ("reference_v = 30.0\ntelemetered_v = 30.0\ngain = 1.0\n", "unknown key 'gain'"),
        ("reference_v = = 3", "not valid TOML"),
    ],
)
def test_bad_calibration_file_is_one_line_naming_the_problem(text: str, words: str) -> None:
    with pytest.raises(CalibrationError) as exc:
        parse_calibration(text, "cal.toml")
    msg = str(exc.value)
    assert msg.startswith("cal.toml: ") and words in msg and "\n" not in msg


def test_divider_error_shifts_the_start_soc_by_the_ocv_slope() -> None:
    """A divider reading 0.5 % high: calibrated, the start-up SoC is exact; uncalibrated, it is
    off by 0.5 % of the voltage over dOCV/dSoC of its table's segment (closed form)."""
    soc, e = 0.52, 0.005
    raw = EstimatorParams.from_pack(PACK)
    v_true = _ocv(raw, soc)
    k = int(np.searchsorted(raw.ocv_soc, soc))  # the segment [k - 1, k] holds soc and soc + e
    slope = (raw.ocv_v[k] - raw.ocv_v[k - 1]) / (raw.ocv_soc[k] - raw.ocv_soc[k - 1])
    assert raw.ocv_v[k - 1] < v_true * (1.0 + e) < raw.ocv_v[k]
    cal = calibrate(v_true, [v_true * (1.0 + e)] * 5)
    good = BatteryEstimator(EstimatorParams.from_pack(PACK, voltage_scale=cal.gain))
    bad = BatteryEstimator(raw)
    _feed_rest(good, v_true * (1.0 + e))
    _feed_rest(bad, v_true * (1.0 + e))
    assert good.x[0] == pytest.approx(soc, abs=1e-9)
    assert bad.x[0] - soc == pytest.approx(e * v_true / slope, rel=1e-6)


def _discharge_and_rest(capacity_factor: float, amps: float, seconds: float) -> BatteryEstimator:
    """The estimator on a BatteryPack truth from SoC 0.95: a start-up rest, ``amps`` in a
    40 s on / 20 s off square wave for ``seconds``, then 200 s at rest; the voltage quantised
    to the 39 mV of the 10-bit ADC behind the 1/8 divider, noise 20 mV, current offset 0.1 A."""
    rng = np.random.default_rng(7)
    truth = BatteryPack(PACK, soc=0.95)
    est = BatteryEstimator(EstimatorParams.from_fit(_fit(PACK), capacity_factor, 1.2))
    lsb = 5.0 / 1023 / 0.125
    t, dt = _feed_rest(est, truth.ocv(), 0.1), 0.1
    n_on = round(seconds / dt)
    for k in range(n_on + round(200.0 / dt)):
        i = amps if k < n_on and (k * dt) % 60.0 < 40.0 else 0.0
        v = truth.step(i, dt)
        t += dt
        est.update(t, lsb * round((v + rng.normal(0.0, 0.02)) / lsb), i + 0.1 + rng.normal(0, 0.04))
    return est


@pytest.mark.parametrize("capacity_factor", [0.95, 1.05])
def test_capacity_is_learned_from_a_wide_swing_between_rests(capacity_factor: float) -> None:
    est = _discharge_and_rest(capacity_factor, 8.0, 2400.0)  # 0.95 -> ~0.59
    measured = est.capacity.measured_ah
    assert measured is not None and measured == pytest.approx(PACK.capacity_ah, rel=0.01)
    e = est.last
    assert e is not None and e.capacity_ah == est.capacity.capacity_ah
    # fused with the 5 % prior: at least halfway from the prior to the truth
    prior_err = abs(capacity_factor - 1.0) * PACK.capacity_ah
    assert abs(e.capacity_ah - PACK.capacity_ah) < 0.5 * prior_err
    usable = e.soc * e.capacity_ah * 3600.0
    assert e.remaining_nominal_s == pytest.approx(usable / nominal_current_a())


def test_capacity_stays_at_the_prior_when_the_swing_is_small() -> None:
    est = _discharge_and_rest(0.95, 3.0, 600.0)  # ~ 0.95 -> 0.91: below the 15 % swing
    assert est.capacity.measured_ah is None
    assert est.capacity.capacity_ah == pytest.approx(0.95 * PACK.capacity_ah)
    assert est.last is not None and math.isfinite(est.last.soc)


def test_estimator_package_imports_neither_sim_nor_mujoco() -> None:
    """estimator/ is pure: importing every module loads no sim, MuJoCo or Zenoh module."""
    root = Path(__file__).resolve().parents[1]
    mods = sorted(p.stem for p in (root / "estimator").glob("*.py") if p.stem != "__init__")
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module('estimator.' + m)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('sim', 'mujoco', 'zenoh')]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    for p in (root / "estimator").glob("*.py"):
        text = p.read_text(encoding="utf-8")
        assert "from sim" not in text and "import sim" not in text, p.name


def test_published_curve_is_chen2020_on_the_pack_window_not_the_twins_table() -> None:
    # the LG M50 full cell of Chen et al. 2020 spans 2.5 V .. 4.2 V (its test window)
    assert chem.chen2020_cell_ocv_v(0.0) == pytest.approx(2.50, abs=0.01)
    assert chem.chen2020_cell_ocv_v(1.0) == pytest.approx(4.19, abs=0.01)
    socs, volts = chem.published_ocv_table()
    assert socs[0] == 0.0 and socs[-1] == 1.0
    assert volts[0] == pytest.approx(8 * chem.CELL_EMPTY_OCV_V, abs=1e-6)
    assert all(b > a for a, b in itertools.pairwise(volts))
    p = EstimatorParams.datasheet()
    assert p.ocv_v == volts and p.capacity_ah == chem.PackSpec().capacity_ah
    # it is not the twin's table: tens of mV per cell apart in the middle
    twin = [BatteryPack(PACK, soc=s).ocv() / 8 for s in socs]
    assert max(abs(a / 8 - b) for a, b in zip(volts, twin, strict=True)) > 0.05
    # and a pack object gives its label facts only
    other = PackParams(ocv_cell_v=tuple(v + 0.1 for v in PACK.ocv_cell_v), cell_r0_ohm=0.5)
    assert EstimatorParams.from_pack(other) == EstimatorParams.from_pack(PACK)


@pytest.mark.parametrize("seed", [11, 29, 47])
def test_pulse_rest_fit_recovers_the_unit(seed: int) -> None:
    """The fit of a pulse-rest log (precise logger) against the unit's truth."""
    unit = unit_variation(PACK, seed)
    fit = _fit(unit)
    assert fit.capacity_ah == pytest.approx(unit.capacity_ah, rel=0.005)
    tau = unit.r1_ohm * unit.c1_f
    # the first loaded 1 Hz sample includes 1 s of the RC pair: R0 + R1 (1 - exp(-1 / tau))
    assert fit.r0_ohm == pytest.approx(unit.r0_ohm + unit.r1_ohm * -math.expm1(-1 / tau), rel=0.02)
    assert fit.r1_ohm == pytest.approx(unit.r1_ohm, rel=0.03)
    assert fit.r1_ohm * fit.c1_f == pytest.approx(tau, rel=0.03)
    soc = np.linspace(0.1, 1.0, 91)
    truth_v = np.array([BatteryPack(unit, soc=s).ocv() for s in soc])
    assert np.abs(np.interp(truth_v, fit.ocv_v, fit.ocv_soc) - soc).max() < 0.01


def test_pulse_rest_fit_refuses_a_log_without_the_test() -> None:
    t = np.arange(0.0, 4000.0)
    with pytest.raises(CalibrationError, match="start with the charged pack at rest"):
        fit_ocv_log(t, np.full(t.size, 33.0), np.full(t.size, 5.0))
    with pytest.raises(CalibrationError, match="rests"):
        fit_ocv_log(t, np.full(t.size, 33.0), np.zeros(t.size))


def _drive(unit: PackParams, seed: int) -> float:
    """Max |SoC error| (from 60 s on) of the estimator with the unit's pulse-test fit (logged
    through the rover's ADC, as the team does it) on a 70-min synthetic mission from SoC 0.9:
    a 0-12 A stepped draw, 10 Hz samples of that ADC (10-bit, 0.5 LSB noise, divider error,
    current offset), the divider calibrated within 0.1 %."""
    rng = np.random.default_rng(seed)
    adc = AdcModel(AdcSpec(), np.random.default_rng([seed, 1]))
    gain = (1.0 + rng.uniform(-1e-3, 1e-3)) / (1.0 + adc.divider_error)
    fit = fit_ocv_log(*simulated_ocv_test(unit, adc, gain, seed))
    est = BatteryEstimator(EstimatorParams.from_fit(fit, voltage_scale=gain))
    truth = BatteryPack(unit, soc=0.9)
    dt, n = 0.1, round(4200 / 0.1)
    amps = np.zeros(n)
    amps[10:] = np.repeat(rng.uniform(0.0, 12.0, size=n // 300 + 1), 300)[: n - 10]
    volts = np.array([truth.step(a, dt) for a in amps])
    soc_true = 0.9 - np.cumsum(amps) * dt / 3600.0 / unit.capacity_ah
    v, i = adc.raw_to_si(adc.sample(np.arange(n) * dt, volts, amps))
    worst = 0.0
    for k in range(n):
        e = est.update(k * dt, float(v[k]), float(i[k]), motors_off=amps[k] == 0.0)
        if e is not None and k * dt >= 60.0:
            worst = max(worst, abs(e.soc - soc_true[k]))
    assert soc_true[-1] < 0.35  # the run covers most of the curve
    return worst


@pytest.mark.parametrize("seed", [1001, 2718, 31415, 4242])
def test_soc_error_within_2pct_on_units_nobody_tuned_on(seed: int) -> None:
    assert _drive(unit_variation(PACK, seed), seed) <= 0.02


def test_soc_error_within_2pct_at_the_variation_extremes() -> None:
    """Every cell 20 mV high (or low), capacity and R0 at their bounds."""
    for sign in (1.0, -1.0):
        unit = PackParams(
            ocv_offset_cell_v=0.020 * sign,
            cell_capacity_ah=PACK.cell_capacity_ah * (1.0 - 0.05 * sign),
            cell_r0_ohm=PACK.cell_r0_ohm * (1.0 + 0.2 * sign),
        )
        assert _drive(unit, 7 if sign > 0 else 8) <= 0.02
