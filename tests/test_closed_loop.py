"""The firmware core flying the twin (software in the loop): the issue's target table, each
row a built-in scenario, tuned on seed 1 and checked on other seeds, sensor noise on."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.runner import run_scenario
from sim.scenario import load_scenario
from sim.sil import ARM_RETRY_S
from spherebench.commands.targets import ROWS

from .helpers import R, scenario, slope_hold_angle_deg

SEEDS = (1, 2, 3)


def _bounds(scenario_name: str) -> dict[str, float]:
    """The bounds of ``scenario_name``'s row of the target table (``spherebench targets``), by
    check name, e.g. {"rise s": 2.0, ...}."""
    return {c.name: c.bound for _, name, checks in ROWS if name == scenario_name for c in checks}


STEP_1MPS = _bounds("speed_step_1mps")
STEP_2P5MPS = _bounds("speed_step_2p5mps")


def _run(name: str, seed: int, **physics: float):
    sc = replace(load_scenario(name), seed=seed)
    if physics:
        sc = replace(sc, physics=replace(sc.physics, **physics))
    return run_scenario(sc)


@pytest.mark.parametrize("seed", SEEDS)
def test_speed_step_1mps_beats_the_thesis_targets(seed):
    m = _run("speed_step_1mps", seed).summary["metrics"]
    assert m["rise_time_s"] <= STEP_1MPS["rise s"]
    assert m["settling_time_s"] <= STEP_1MPS["settle s"]
    assert m["overshoot_pct"] <= STEP_1MPS["overshoot %"]
    assert m["pendulum_swing_deg"] <= STEP_1MPS["swing deg p-p"]
    assert abs(m["steady_state_error"]) < 0.02


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", ["speed_step_2p5mps", "speed_step_minus_2p5mps"])
def test_speed_step_2p5mps_both_ways_meets_targets(name, seed):
    m, target = _run(name, seed).summary["metrics"], _bounds(name)
    assert m["rise_time_s"] <= target["rise s"]
    assert m["settling_time_s"] <= target["settle s"]
    assert m["overshoot_pct"] <= target["overshoot %"]


def test_targets_hold_with_2ms_physics_too():
    m = _run("speed_step_2p5mps", 2, timestep=0.002, tick=0.002).summary["metrics"]
    t = STEP_2P5MPS
    assert (
        m["rise_time_s"] <= t["rise s"]
        and m["settling_time_s"] <= t["settle s"]
        and m["overshoot_pct"] <= t["overshoot %"]
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_lateral_step_at_standstill_settles_without_wobble(seed):
    r = _run("lateral_step_10deg", seed)
    lat, target = r.summary["metrics"]["lateral_step"], _bounds("lateral_step_10deg")
    assert lat["settling_time_s"] <= target["settle s"]
    assert lat["overshoot_pct"] <= target["overshoot %"]
    tr = r.trace
    tail = tr["t"] > tr["t"][-1] - 3.0
    assert np.abs(tr["roll_rate_deg_s"][tail]).max() < 1.0  # the shell has stopped rocking
    assert np.abs(tr["speed"][tail]).max() < 0.02  # a lateral step alone does not drive


@pytest.mark.parametrize("seed", SEEDS)
def test_circle_radius_is_steady_over_60s(seed):
    r = _run("circle_minus_1mps_minus_10deg", seed)
    m = r.summary["metrics"]
    assert m["turn_radius_std_m"] <= _bounds("circle_minus_1mps_minus_10deg")["radius std m"]
    tr = r.trace
    last = tr["t"] >= tr["t"][-1] - 60.0
    turned = np.unwrap(np.radians(tr["heading_deg"][last]))
    # 60 s at 1 m/s on the measured radius is this many turns; the rover must really circle
    expected_turns = 60.0 / (2 * math.pi * m["turn_radius_m"])
    assert abs(turned[-1] - turned[0]) / (2 * math.pi) == pytest.approx(expected_turns, rel=0.05)


def test_tightest_steady_turn_is_below_the_thesis_0_68m():
    m = _run("tightest_turn", 1).summary["metrics"]
    assert R < m["turn_radius_m"] < _bounds("tightest_turn")["radius m"]
    assert m["turn_radius_std_m"] < 0.05


@pytest.mark.parametrize("seed", SEEDS)
def test_holds_still_on_8deg_slope_at_the_static_pendulum_angle(seed, a_m):
    r = _run("slope_hold_8deg_closed_loop", seed)
    m, target = r.summary["metrics"], _bounds("slope_hold_8deg_closed_loop")
    assert m["time_to_still_s"] is not None and m["time_to_still_s"] <= target["still after s"]
    hold_deg = slope_hold_angle_deg(8.0, a_m)
    assert m["final_forward_deg"] == pytest.approx(
        hold_deg, abs=target["|pendulum - asin(R sin a / a)| deg"]
    )
    tr = r.trace
    held = tr["t"] < 1.5  # the operator's hand holds the shell while the firmware boots
    assert np.abs(tr["x"][held]).max() < 2e-3


def test_boots_calibrates_then_arms():
    r = run_scenario(
        scenario(duration=2.0, drive={"mode": "closed-loop", "reference": [[0, 0, 0]]})
    )
    modes = r.summary["firmware"]["modes"]
    assert [x["mode"] for x in modes] == ["calibrating", "disarmed", "armed"]
    # calibration_s at rest; the shell's first settling into the floor may restart it once
    assert 1.0 <= modes[1]["t"] <= 1.1
    next_retry = math.ceil(modes[1]["t"] / ARM_RETRY_S) * ARM_RETRY_S  # the operator's arm
    assert modes[2]["t"] == pytest.approx(next_retry, abs=0.05)
    link = r.summary["link"]
    assert link["armed_at_s"] == pytest.approx(next_retry, abs=0.05)  # the COMMAND_ACK came back
    assert link["frames_down"]["COMMAND_ACK"] >= 2  # refused while calibrating, then accepted
    assert link["bad_frames_down"] == 0


def _drive_1mps_with_link_down(duration: float, down: list[float]):
    """1 m/s from t = 2 s; the operator's commands stop arriving during ``down`` [from, to]."""
    drive = {"mode": "closed-loop", "reference": [[0, 0, 0], [2, 1.0, 0]], "link_down": [down]}
    return run_scenario(scenario(duration=duration, drive=drive))


def test_link_loss_brakes_to_a_stop_then_disarms():
    r = _drive_1mps_with_link_down(14.0, [6.0, 14.0])
    modes = [(x["t"], x["mode"]) for x in r.summary["firmware"]["modes"]]
    names = [m for _, m in modes]
    assert names[-2:] == ["failsafe", "disarmed"]
    t_fs = modes[-2][0]
    last_command = 5.96  # MANUAL_CONTROL every 40 ms; the link drops at 6.0 s
    # failsafe_timeout_s after the last command arrived; over the air it arrives up to one
    # rover packet later (it rides in an ACK payload; the rover sends at least every 40 ms)
    assert last_command + 0.5 <= t_fs <= last_command + 0.5 + 0.05
    tr = r.trace
    after = tr["t"] > modes[-1][0] + 0.05
    assert np.abs(tr["speed"][after]).max() < 0.05
    assert np.abs(tr["motor1_setpoint_a"][after]).max() == 0.0
    assert np.abs(tr["motor2_setpoint_a"][after]).max() == 0.0


def test_link_back_before_the_stop_resumes_driving():
    r = _drive_1mps_with_link_down(12.0, [6.0, 7.0])
    names = [x["mode"] for x in r.summary["firmware"]["modes"]]
    assert names[-2:] == ["failsafe", "armed"]
    assert r.trace["speed"][-1] == pytest.approx(1.0, abs=0.03)


def test_firmware_parameters_come_from_the_scenario():
    raw = {
        "duration": 6.0,
        "drive": {"mode": "closed-loop", "reference": [[0, 0, 0], [2, 2.5, 0]]},
        "firmware": {"params": {"current_limit_a": 1.0}},
    }
    r = run_scenario(scenario(**raw))
    assert r.summary["metrics"]["max_motor_current_a"] <= 1.0 + 1e-6


def test_same_seed_same_trajectory_other_seed_other_sensors():
    sc = replace(load_scenario("speed_step_1mps"), duration=5.0)
    a, b = run_scenario(sc).trace, run_scenario(sc).trace
    c = run_scenario(replace(sc, seed=7)).trace
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["fw_speed_mps"], b["fw_speed_mps"])
    assert not np.array_equal(a["fw_forward_deg"], c["fw_forward_deg"])


def test_firmware_estimates_track_the_truth():
    r = _run("bench_closed_loop", 1)
    tr = r.trace
    armed = tr["fw_mode"] == 2
    assert np.abs(tr["fw_speed_mps"] - tr["speed"])[armed].max() < 0.1
    assert np.abs(tr["fw_forward_deg"] - tr["forward_deg"])[armed].max() < 2.0
    assert np.abs(tr["fw_lateral_joint_deg"] - tr["lateral_joint_deg"])[armed].max() < 0.5
    v_err = np.abs(tr["fw_pack_v"] - tr["pack_voltage_v"])[tr["t"] > 0.1]
    assert v_err.max() < 0.6  # 10-bit ADC through a 1 % divider: about 1 % of 33 V


def _step_over_radio(**radio: float):
    raw = {
        "duration": 10.0,
        "drive": {"mode": "closed-loop", "reference": [[0, 0, 0], [2, 1.0, 0]]},
        "radio": radio,
    }
    return run_scenario(scenario(**raw))


@pytest.mark.parametrize("loss", [0.1, 0.3])
def test_commands_and_telemetry_get_through_bursty_loss(loss):
    r = _step_over_radio(loss=loss, mean_burst=4.0)
    m, link = r.summary["metrics"], r.summary["link"]
    t = STEP_1MPS
    assert (
        m["rise_time_s"] <= t["rise s"]
        and m["settling_time_s"] <= t["settle s"]
        and m["overshoot_pct"] <= t["overshoot %"]
    )
    assert link["armed_at_s"] < 1.5
    assert link["radio"]["down"]["retried"] > 0  # the loss really happened
    ideal = _step_over_radio(loss=0.0)
    n, n0 = sum(link["frames_down"].values()), sum(ideal.summary["link"]["frames_down"].values())
    assert n >= 0.95 * n0


def test_a_link_that_loses_everything_never_arms_the_rover():
    r = _step_over_radio(loss=1.0)
    assert [x["mode"] for x in r.summary["firmware"]["modes"]] == ["calibrating", "disarmed"]
    assert np.abs(r.trace["x"]).max() < 1e-3
    assert r.summary["link"]["armed_at_s"] is None
