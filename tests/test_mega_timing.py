"""The Mega's timing between the twin and the firmware core (sim/mega_timing.py), against the
closed forms of its parts, and the closed loop flown with it on, doubled and off."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.mega_timing import (
    DLPF_DELAY_S,
    FLIGHT_DLPF_CFG,
    ImuLowPass,
    MegaTiming,
    SetpointPath,
    escon_quantise,
)
from sim.runner import run_scenario
from sim.scenario import ScenarioError, load_scenario, parse_scenario, with_timing_scale

REPO = Path(__file__).resolve().parent.parent
DT = 0.001


def test_the_twin_models_the_dlpf_setting_the_flight_driver_writes():
    src = (REPO / "firmware/avr/drivers/drv_mpu6050.c").read_text()
    hdr = (REPO / "firmware/avr/drivers/drv_mpu6050.h").read_text()
    name = re.search(r"\{MPU6050_CONFIG, (MPU6050_DLPF_\w+),", src).group(1)
    value = int(re.search(rf"#define {name} (0x[0-9a-fA-F]+)u", hdr).group(1), 16)
    assert value == FLIGHT_DLPF_CFG


@pytest.mark.parametrize("cfg", [1, 3, 5])
def test_dlpf_lags_a_ramp_by_the_datasheet_group_delay(cfg):
    lpf = ImuLowPass(MegaTiming(dlpf_cfg=cfg), DT)
    t = np.arange(0, 1.0, DT)
    out = np.array([lpf.update(np.full(12, ti)).copy() for ti in t])
    a_delay, g_delay = DLPF_DELAY_S[cfg]
    lag = t[-1] - out[-1]  # a ramp through a linear filter lags by its DC group delay
    assert lag[0] == pytest.approx(g_delay, abs=1e-6)
    assert lag[3] == pytest.approx(a_delay, abs=1e-6)


def test_dlpf_cfg3_gyro_is_3db_down_near_its_42hz_bandwidth():
    lpf = ImuLowPass(MegaTiming(), DT)
    t = np.arange(0, 2.0, DT)
    x = np.sin(2 * math.pi * 42.0 * t)
    y = np.array([lpf.update(np.full(12, xi))[0] for xi in x])
    gain_db = 20 * math.log10(np.abs(y[1000:]).max())
    assert -4.5 < gain_db < -2.0


def test_timing_scale_zero_passes_everything_through():
    tm = MegaTiming(scale=0.0)
    assert tm.ideal and tm.total_delay_s == 0.0
    lpf = ImuLowPass(tm, DT)
    lpf.update(np.zeros(12))
    assert np.all(lpf.update(np.arange(12.0)) == np.arange(12.0))


def test_setpoint_applies_after_the_compute_delay_then_follows_the_escon_lag():
    tm = MegaTiming(scale=1.0)
    path = SetpointPath(tm)
    path.command((2.0, -1.0), 0.0)
    t, acc = 0.0, [0.0, 0.0]
    while t < 0.05 - 1e-12:
        a = path.applied(t, DT)
        acc[0] += a[0] * DT
        acc[1] += a[1] * DT
        t += DT
    # closed form: the integral of a step delayed by d through a first-order lag tau, to T
    q0, q1 = escon_quantise(2.0, 5.0), escon_quantise(-1.0, 5.0)
    lost = tm.compute_delay_s + tm.escon_tau_s
    assert acc[0] == pytest.approx(q0 * (0.05 - lost), rel=1e-6)
    assert acc[1] == pytest.approx(q1 * (0.05 - lost), rel=1e-6)
    path2 = SetpointPath(tm)
    path2.command((2.0, 0.0), 0.0)
    assert path2.applied(0.0, DT) == (0.0, 0.0)  # nothing arrives inside the delay


def test_escon_resolves_the_set_value_to_a_tenth_of_a_percent_of_duty():
    fs = 5.0
    step = fs / 400.0  # 0.1 % of duty over the 80 % span of +-full scale
    vals = {round(escon_quantise(a, fs) / step, 6) for a in np.linspace(-fs, fs, 5001)}
    assert all(abs(v - round(v)) < 1e-6 for v in vals)
    assert escon_quantise(9.0, fs) == pytest.approx(fs)
    assert abs(escon_quantise(1.234, fs) - 1.234) <= step


def test_timing_keys_are_validated_with_one_line_errors():
    base = {"duration": 1.0, "drive": {"mode": "closed-loop", "reference": [[0, 0, 0]]}}
    for key, bad in (("timing_scale", -1.0), ("dlpf_cfg", 9), ("compute_delay_s", 0.2)):
        with pytest.raises(ScenarioError, match=rf"\[firmware\] {key}"):
            parse_scenario({**base, "firmware": {key: bad}})
    with pytest.raises(ScenarioError, match=r"\[physics\] tick"):
        parse_scenario({**base, "physics": {"tick": 0.01}})
    sc = parse_scenario(base)
    assert sc.firmware.timing_scale == 1.0 and sc.physics.tick == sc.physics.timestep
    ideal = parse_scenario({**base, "firmware": {"timing_scale": 0.0}})
    assert ideal.physics.tick == ideal.firmware.tick


def _lateral_step(scale: float) -> dict:
    sc = with_timing_scale(load_scenario("lateral_step_10deg"), scale)
    return run_scenario(replace(sc, seed=5)).summary["metrics"]


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_lateral_step_meets_its_targets_at_the_megas_timing_and_at_twice_it(scale):
    m = _lateral_step(scale)["lateral_step"]
    assert m["settling_time_s"] <= 3.0
    assert m["overshoot_pct"] <= 5.0


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_speed_step_2p5mps_meets_its_targets_at_the_megas_timing_and_at_twice_it(scale):
    sc = with_timing_scale(load_scenario("speed_step_2p5mps"), scale)
    m = run_scenario(replace(sc, seed=6)).summary["metrics"]
    assert m["rise_time_s"] <= 3.0 and m["settling_time_s"] <= 6.0 and m["overshoot_pct"] <= 4.0


def test_a_large_delay_visibly_degrades_the_loop():
    """The timing model is in the loop: ten times the Mega's delays shake the lateral step."""
    calm, shaken = _lateral_step(0.0), _lateral_step(10.0)
    assert shaken["lateral_step"]["overshoot_pct"] > calm["lateral_step"]["overshoot_pct"] + 1.0
