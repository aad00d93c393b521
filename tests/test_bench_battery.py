"""``spherebench bench battery`` (spherebench/bench/battery.py) on a short twin mission."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from estimator.battery import nominal_current_a
from estimator.battery_calibration import calibrate, format_calibration
from sim.battery import PackParams
from sim.scenario import Scenario, load_scenario
from spherebench.bench.battery import (
    TARGET_REMAINING_ERROR_MIN,
    TARGET_REMAINING_ERROR_PCT_LIGHT,
    TARGET_SOC_ERROR_PCT,
    VOLTMETER_ACCURACY,
    VOLTMETER_DIGIT_V,
    bench_battery,
)
from spherebench.cli import main

PACK = PackParams()
DURATION_S = 150.0
START_SOC = 0.5015  # crosses 50 % after ~70 s at the mission's ~0.7 A


def _short() -> Scenario:
    sc = load_scenario("battery_mission_60min")
    return dataclasses.replace(
        sc, duration=DURATION_S, initial=dataclasses.replace(sc.initial, soc=START_SOC)
    )


@pytest.fixture(scope="module")
def reports() -> dict[float, dict[str, Any]]:
    """The bench on the short mission with the estimator's capacity 5 % low and 5 % high."""
    return {cf: bench_battery(_short(), capacity_factor=cf, r0_factor=1.2) for cf in (0.95, 1.05)}


@pytest.fixture(params=[0.95, 1.05], ids=["capacity-5pct", "capacity+5pct"])
def report(request: pytest.FixtureRequest, reports: dict[float, dict[str, Any]]) -> dict[str, Any]:
    return reports[request.param]


def test_estimator_is_fed_the_sb_motors_telemetry_at_10_hz(report: dict[str, Any]) -> None:
    tele = report["telemetry"]
    assert tele["rate_hz"] == pytest.approx(10.0, rel=1e-6)
    assert abs(tele["sb_motors"] - 10 * DURATION_S) <= 2
    assert tele["frames_ok"] > tele["sb_motors"]  # the codec saw the whole downlink
    # the counted charge from the quantised telemetry against the twin's own counter
    q = report["charge_used_ah"]
    assert q["estimate"] == pytest.approx(q["true"], abs=0.002)


def test_short_mission_meets_the_issue_targets(report: dict[str, Any]) -> None:
    assert report["soc_true"]["end"] < 0.5 < report["soc_true"]["start"]
    assert report["soc_error_max_pct"] <= TARGET_SOC_ERROR_PCT
    assert report["remaining_error_min_at_50pct"] <= TARGET_REMAINING_ERROR_MIN


def test_remaining_truth_is_the_time_to_empty_at_the_same_current(report: dict[str, Any]) -> None:
    rem = report["remaining_at_50pct"]
    assert rem["soc_true"] == pytest.approx(0.5, abs=1e-4)
    full_min = report["unit"]["capacity_ah"] * 60.0  # A min of this unit's whole pack
    assert rem["nominal_true_min"] == pytest.approx(0.5 * full_min / nominal_current_a(), rel=3e-4)
    assert rem["present_true_min"] == pytest.approx(0.5 * full_min / rem["draw_a"], rel=3e-4)
    assert report["remaining_error_min_at_50pct"] == pytest.approx(
        abs(rem["nominal_est_min"] - rem["nominal_true_min"])
    )
    assert report["remaining_error_min_at_50pct_present_draw"] == pytest.approx(
        abs(rem["present_est_min"] - rem["present_true_min"])
    )


def test_the_unit_varies_and_the_pulse_test_measures_it(report: dict[str, Any]) -> None:
    u, m = report["unit"], report["ocv_model"]
    assert abs(u["ocv_offset_cell_v"]) <= 0.020
    assert abs(u["capacity_ah"] / PACK.capacity_ah - 1.0) <= 0.05
    assert abs(u["r0_ohm"] / PACK.r0_ohm - 1.0) <= 0.20
    assert m["capacity_ah"] == pytest.approx(u["capacity_ah"], rel=0.01)
    assert report["soc_error_max_pct_published_curve"] is not None


def _heavy_short() -> Scenario:
    sc = load_scenario("battery_mission_heavy")
    return dataclasses.replace(
        sc, duration=150.0, initial=dataclasses.replace(sc.initial, soc=0.5025)
    )


@pytest.mark.parametrize("seed", [101, 977])
def test_soc_and_heavy_targets_on_seeds_nobody_tuned_on(seed: int) -> None:
    """Light (short) and heavy (short) missions on other units: the report's ``heavy``."""
    light = dataclasses.replace(_short(), seed=seed, duration=100.0)
    r = bench_battery(light, heavy=dataclasses.replace(_heavy_short(), seed=seed + 1))
    h = r["heavy"]
    assert r["unit"] != h["unit"]  # another seed, another unit
    for x in (r, h):
        assert x["soc_error_max_pct"] <= TARGET_SOC_ERROR_PCT
    assert h["mean_current_a"] > r["mean_current_a"]
    assert r["remaining_error_pct_at_50pct_present_draw"] <= TARGET_REMAINING_ERROR_PCT_LIGHT
    assert h["remaining_error_min_at_50pct_present_draw"] <= TARGET_REMAINING_ERROR_MIN
    assert (
        r["heavy_remaining_error_min_at_50pct_present_draw"]
        == (h["remaining_error_min_at_50pct_present_draw"])
    )
    assert "heavy_remaining_error_min_at_50pct_present_draw" in r["targets"]


def test_simulated_calibration_is_as_good_as_the_voltmeter(report: dict[str, Any]) -> None:
    cal = report["calibration"]
    assert cal["source"] == "simulated voltmeter reading" and cal["samples"] >= 5
    # accuracy + 2 digits + rounding to 10 mV, plus the telemetry mean's noise (< 0.05 %)
    bound = 100.0 * (VOLTMETER_ACCURACY + 2.5 * VOLTMETER_DIGIT_V / cal["reference_v"]) + 0.05
    assert abs(cal["gain_error_pct"]) <= bound
    # and it is what takes the SoC error from several percent to within the target
    assert report["soc_error_max_pct_uncalibrated_divider"] > TARGET_SOC_ERROR_PCT


def _short_toml(tmp_path: Path) -> Path:
    sc = _short()
    rows = [list(r) for r in sc.drive.reference if r[0] < DURATION_S]
    path = tmp_path / "short.toml"
    path.write_text(
        f'name = "battery_short"\nduration = {DURATION_S}\nseed = {sc.seed}\n'
        f"[initial]\nsoc = {START_SOC}\n[physics]\ntimestep = 0.002\n"
        f'[radio]\nmodel = "ideal"\n[trace]\nperiod = 0.1\n'
        f'[drive]\nmode = "closed-loop"\nreference = {rows}\n'
    )
    return path


def test_wrong_calibration_file_shows_in_the_soc_error(
    tmp_path: Path, capsys, reports: dict[float, dict[str, Any]]
) -> None:
    """A reading 1 % high (e.g. taken from the wrong pack): the SoC starts several percent high
    (1 % of ~30.2 V over the OCV slope, 4-5.6 V per unit SoC here) and the bench exits 1."""
    good = reports[0.95]["calibration"]  # the same mission, default capacity factor
    wrong = calibrate(good["reference_v"] * 1.01, [good["telemetered_v"]], "wrong")
    cal = tmp_path / "cal.toml"
    cal.write_text(format_calibration(wrong))
    scen = _short_toml(tmp_path)
    assert (
        main(
            [
                "bench",
                "battery",
                "--scenario",
                str(scen),
                "--battery-calibration",
                str(cal),
                "--json",
            ]
        )
        == 1
    )
    r = json.loads(capsys.readouterr().out)
    assert r["calibration"]["source"] == "file"
    assert r["calibration"]["gain_error_pct"] == pytest.approx(
        1.0 + good["gain_error_pct"], abs=0.02
    )
    assert r["soc_error_max_pct"] > 0.01 * 30.0 / 5.6 * 100.0 * 0.8  # >= ~4.3 %


@pytest.mark.parametrize(
    ("content", "words"),
    [(None, "cannot read the calibration file"), ("reference_v = 30\n", "missing telemetered_v")],
)
def test_bad_calibration_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys, content: str | None, words: str
) -> None:
    cal = tmp_path / "cal.toml"
    if content is not None:
        cal.write_text(content)
    assert main(["bench", "battery", "--calibration", str(cal)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(cal) in err[0] and words in err[0]
