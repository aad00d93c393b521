"""Battery estimator (estimator/battery.py), its capacity learner and divider calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.battery import BatteryEstimator, Debounce, EstimatorParams, nominal_current_a
from estimator.battery_calibration import (
    CalibrationError,
    calibrate,
    format_calibration,
    parse_calibration,
)
from estimator.energy import budget
from protocol.codec import MavCodec, dialect
from sim.battery import BatteryPack, PackParams

PACK = PackParams()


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
    t0 = _feed_rest(est, p.ocv_v[6], bias)  # OCV at SoC 0.5
    assert est.current_offset_a == pytest.approx(bias)
    i, dt, n = 3.0, 0.1, 6000  # 3 A for 600 s
    for k in range(1, n + 1):
        e = est.update(t0 + k * dt, p.ocv_v[6] - 1.0, i + bias)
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
    _feed_rest(est, BatteryPack(PACK, soc=soc).ocv())
    assert est.x[0] == pytest.approx(soc, abs=1e-9)


def test_ekf_converges_from_a_wrong_initial_soc() -> None:
    """Synthetic data from sim.battery's BatteryPack (known truth); the estimator starts 15 %
    off (its rest window sees a wrong voltage), has capacity x0.95 and R0 x1.2."""
    rng = np.random.default_rng(3)
    truth = BatteryPack(PACK, soc=0.8)
    p = EstimatorParams.from_pack(PACK, capacity_factor=0.95, r0_factor=1.2)
    est = BatteryEstimator(p)
    t = _feed_rest(est, BatteryPack(PACK, soc=0.65).ocv())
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
    pack = BatteryPack(PACK, soc=0.15)
    t0 = _feed_rest(est, pack.ocv())
    e = est.update(t0 + 9.0, pack.ocv(), 0.0)
    assert e is not None and not e.low and not e.critical
    e = est.update(t0 + 10.0, pack.ocv(), 0.0)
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
    off by 0.5 % of the voltage over dOCV/dSoC of the 0.5..0.6 segment (closed form)."""
    soc, e = 0.52, 0.005
    v_true = BatteryPack(PACK, soc=soc).ocv()
    slope = (PACK.ocv_cell_v[7] - PACK.ocv_cell_v[6]) * PACK.cells_series / 0.1  # V per SoC
    raw = EstimatorParams.from_pack(PACK)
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
    est = BatteryEstimator(EstimatorParams.from_pack(PACK, capacity_factor, 1.2))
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
