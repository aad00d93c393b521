"""Fault: total radio loss while driving at 2.5 m/s (lockstep, firmware in the loop): the rover
is stopped and disarmed; the time and distance to stop against closed-form bounds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sim.firmware import default_params
from sim.runner import run_scenario
from sim.scenario import load_scenario
from sim.scene import rolling_mass_kg
from sim.twin import Twin
from spherebench.bench.soak_figures import StopFigures, stop_after_cut, stop_bounds


@pytest.fixture(scope="module")
def stop(fault_figures_dir: Path) -> tuple[StopFigures, dict[str, float]]:
    sc = load_scenario("fault_radio_loss_2p5mps")
    res = run_scenario(sc)
    tr = res.trace
    t_cut = sc.drive.link_down[0][0]
    params = default_params()
    s = stop_after_cut(
        tr["t"], tr["speed"], tr["x"], tr["y"], tr["fw_mode"], t_cut, params["still_speed_mps"]
    )
    mass = rolling_mass_kg(Twin(sc).model)
    bounds = stop_bounds(s.speed_at_cut, params, sc.drive.command_period, sc.trace_period, mass)
    after = tr["t"] >= t_cut
    bounds["max_pendulum_deg_after_cut"] = float(abs(tr["forward_deg"][after]).max())
    bounds["max_motor_current_a"] = float(res.summary["metrics"]["max_motor_current_a"])
    fig = {"fault": "radio_loss_2p5mps", **s.__dict__, "bounds": bounds}
    d_min = bounds["distance_min_m"]
    print(f"\nradio loss at {s.speed_at_cut:.2f} m/s: failsafe after {s.failsafe_s:.2f} s, "
          f"still after {s.still_s:.2f} s, disarmed after {s.disarmed_s:.2f} s, "
          f"{s.distance_m:.2f} m to stop (closed form >= {d_min:.2f} m)")  # fmt: skip
    (fault_figures_dir / "radio_loss.json").write_text(json.dumps(fig, indent=2) + "\n")
    return s, bounds


def test_rover_was_at_full_speed_when_the_link_went(stop: tuple[StopFigures, dict]) -> None:
    s, _ = stop
    assert s.speed_at_cut == pytest.approx(2.5, abs=0.05)


def test_failsafe_starts_one_timeout_after_the_last_command(stop: tuple[StopFigures, dict]) -> None:
    s, b = stop
    assert s.failsafe_s is not None
    assert b["failsafe_min_s"] <= s.failsafe_s <= b["failsafe_max_s"]


def test_rover_stops_and_disarms_within_the_bound(stop: tuple[StopFigures, dict]) -> None:
    s, b = stop
    assert s.still_s is not None and s.disarmed_s is not None
    # disarmed only after still_time_s of standing still (the firmware's own speed estimate)
    assert s.disarmed_s >= s.failsafe_s + default_params()["still_time_s"]
    assert s.disarmed_s <= b["disarmed_max_s"]


def test_stopping_distance_is_no_shorter_than_the_slew_limit_allows(
    stop: tuple[StopFigures, dict],
) -> None:
    s, b = stop
    a_max = default_params()["brake_decel_mps2"]
    assert s.distance_m >= b["distance_min_m"]
    # and no longer than coasting to the failsafe plus braking at half the slew limit
    assert s.distance_m <= s.speed_at_cut * b["failsafe_max_s"] + s.speed_at_cut**2 / a_max
    assert math.isfinite(s.distance_m)


def test_braking_stops_within_3_s_and_3p5_m_of_the_loss_no_sooner_than_physics_allows(
    stop: tuple[StopFigures, dict],
) -> None:
    s, b = stop
    assert s.first_still_s is not None
    assert b["physics_stop_min_s"] <= s.first_still_s <= 3.0
    assert b["physics_stop_min_m"] <= s.first_still_m <= 3.5
    # at the firmware's braking current, and the pendulum well short of 90 deg (where its
    # weight could not brake more, and beyond which it would swing over)
    p = default_params()
    assert b["max_motor_current_a"] <= p["brake_current_a"] + 1e-6
    assert b["max_pendulum_deg_after_cut"] < 70.0
