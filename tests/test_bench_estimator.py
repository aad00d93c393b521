"""``spherebench bench estimator``: the filters on the twin's real telemetry (C firmware in the
loop, NRF24 losses, real MAVLink frames) against the twin's ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spherebench.bench.estimator import (
    HELD_OUT_SEEDS,
    TARGET_BASELINE_RATIO,
    TARGET_MAX_DEG,
    TARGET_RMS_DEG,
    TUNING_SEEDS,
    _braking_rows,
    bench_estimator,
)
from spherebench.cli import main


@pytest.fixture(scope="module")
def report() -> dict:
    # one held-out seed of the standard mission (the bench's default runs three)
    return bench_estimator(seeds=[HELD_OUT_SEEDS[0]])


def test_held_out_seeds_are_not_the_tuning_seeds() -> None:
    assert not set(HELD_OUT_SEEDS) & set(TUNING_SEEDS)


def test_the_mission_loses_telemetry_frames(report: dict) -> None:
    assert 0.01 < report["imu_frames_lost_fraction"] < 0.5


def test_kalman_meets_the_issue_targets_on_a_held_out_seed(report: dict) -> None:
    # the max away from failsafe stops: whether the lossy link's random bursts set one off
    # depends on every frame sent before (the radio's draws), and the braking's 50 deg swing
    # is the one case the max target is known to miss (docs/benchmarks.md); RMS is over every row
    k = report["filters"]["kalman"]
    best = min(report["filters"][b]["rms_deg"] for b in ("madgwick", "mahony", "complementary"))
    assert k["rms_deg"] <= TARGET_RMS_DEG
    assert k["max_deg_outside_failsafe"] <= TARGET_MAX_DEG
    assert k["rms_deg"] <= TARGET_BASELINE_RATIO * best
    assert report["failsafe_braking_s"] < 5.0  # most of the mission is judged


def test_failsafe_rows_are_those_of_the_stop_and_its_settling() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    mode = np.where((t >= 3.0) & (t < 3.5), 3, 2)
    rows = _braking_rows(t, mode)
    assert rows is not None
    covered = t[rows]
    assert covered.min() == pytest.approx(3.0) and covered.max() == pytest.approx(5.5, abs=0.011)
    assert _braking_rows(t, None) is None


def test_plain_tilt_filters_are_fooled_by_the_rovers_accelerations(report: dict) -> None:
    for name in ("madgwick", "mahony", "complementary"):
        assert report["filters"][name]["max_deg"] > 3.0  # docs/reference.md: degrees of error


def test_cli_json_has_the_issue_keys(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["bench", "estimator", "--seed", str(HELD_OUT_SEEDS[1]), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert set(out["filters"]) == {"kalman", "madgwick", "mahony", "complementary"}
    for f in out["filters"].values():
        assert {"rms_deg", "max_deg"} <= set(f)
    assert code == (0 if out["checks"]["pass"] else 1)
    assert out["seeds"] == [HELD_OUT_SEEDS[1]]


def test_cli_refuses_an_open_loop_scenario_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "estimator", "--scenario", "thesis_test1_straight"]) == 2
    err = capsys.readouterr().err.strip()
    assert "closed-loop" in err and "\n" not in err


def test_cli_names_a_missing_scenario_file(
    capsys: pytest.CaptureFixture[str], tmp_path: pytest.TempPathFactory
) -> None:
    missing = f"{tmp_path}/nope.toml"
    assert main(["bench", "estimator", "--scenario", missing]) == 2
    err = capsys.readouterr().err.strip()
    assert "nope.toml" in err and "\n" not in err


@pytest.mark.slow
def test_random_missions_report_worst_median_and_p95(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["bench", "estimator", "--random", "2", "--first-seed", "1000", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["seeds"] == [1000, 1001]
    assert min(out["seeds"]) >= 1000  # never a tuning seed
    names = {"kalman", "madgwick", "mahony", "complementary"}
    assert set(out["filters"]) == names
    for s in [*out["filters"].values(), out["firmware_onboard"]]:
        for key in ("rms_deg", "max_deg"):
            assert s[key] >= s[f"{key}_p95"] >= s[f"{key}_median"] - 1e-12 >= 0.0
        assert s["max_deg"] >= s["rms_deg"]
    for name in [*names, "firmware_onboard"]:  # the worst is the worst mission's figure
        worst = max(m[name]["rms_deg"] for m in out["missions"])
        assert (out["filters"].get(name) or out["firmware_onboard"])["rms_deg"] == worst
    assert code == (0 if out["checks"]["pass"] else 1)
    assert isinstance(out["checks"]["firmware_rms_ok"], bool)
