"""Booting with no hand on the shell, on any slope the motors can hold, and holding a heading.

The closed form the slopes are judged against: resting on a slope alpha, the joint must hold
the whole rover's rolling torque M g R sin(alpha) (the pendulum's weight about the shaft
balances it), so with both motors at the ESCON 50/5's continuous current the steepest slope is
asin(2 k I_cont / (M g R)), M the model's total mass (table 4.1), k the joint torque per motor
amp (N k_T eta, table 3.1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.firmware import default_params
from sim.metrics import STILL_MPS, heading_hold, yaw_rate_deg_s
from sim.runner import RunResult, run_scenario
from sim.scenario import parse_scenario
from sim.scene import build_scene
from sim.sensors import G0_M_S2

from .helpers import R as R_SHELL
from .helpers import scenario


def steepest_holdable_slope_deg() -> float:
    """asin(2 k I_cont / (M g R)), deg: the closed form of the module docstring."""
    sc = parse_scenario({"duration": 1.0})
    model = build_scene(sc.terrain, sc.physics).model
    mass = float(sum(model.body_mass[1:]))
    p = default_params()
    torque = 2.0 * p["torque_per_amp"] * p["current_limit_a"]
    return math.degrees(math.asin(torque / (mass * G0_M_S2 * R_SHELL)))


def _boot(slope_deg: float, seed: int, duration: float = 25.0) -> RunResult:
    terrain = {"kind": "slope", "slope_deg": slope_deg} if slope_deg else {"kind": "flat"}
    drive = {"mode": "closed-loop", "reference": [[0.0, 0.0, 0.0]]}
    return run_scenario(scenario(duration=duration, seed=seed, terrain=terrain, drive=drive))


def _mode_time(r: RunResult, mode: str) -> float | None:
    hits = [m["t"] for m in r.summary["firmware"]["modes"] if m["mode"] == mode]
    return hits[0] if hits else None


def test_steepest_holdable_slope_is_16_deg_from_the_thesis_masses_and_drives():
    a = steepest_holdable_slope_deg()
    assert 15.5 < a < 16.5  # 21.9 kg, 2 x 1.49 N m/A x 5 A: 16.1 deg


_RNG = np.random.default_rng(20261220)
_SLOPES = [0.0, 8.0, 11.0, 15.0, *np.round(_RNG.uniform(1.0, 15.0, size=2), 1).tolist()]
_SEEDS = [13, 14, 15, 16, *_RNG.integers(1000, 9999, size=2).tolist()]


@pytest.mark.parametrize(("slope_deg", "seed"), list(zip(_SLOPES, _SEEDS, strict=True)))
def test_boot_without_a_hand_is_still_within_10_s_of_arming(slope_deg: float, seed: int):
    assert slope_deg < 0.95 * steepest_holdable_slope_deg()
    r = _boot(slope_deg, seed)
    tr = r.trace
    t_arm = _mode_time(r, "armed")
    assert t_arm is not None, r.summary["firmware"]["modes"]
    speed = np.abs(tr["speed"])
    moving = np.flatnonzero((tr["t"] >= t_arm) & (speed >= STILL_MPS))
    t_still = float(tr["t"][moving[-1] + 1]) if moving.size else t_arm
    assert moving.size == 0 or moving[-1] + 1 < tr["t"].size, "never still"
    assert t_still - t_arm <= 10.0
    assert r.summary["metrics"]["time_to_still_s"] is not None
    # the firmware's forward estimate, the one it flies on, agrees with the truth at rest
    rest = tr["t"] >= t_still + 2.0
    err = np.abs(tr["fw_forward_deg"][rest] - tr["forward_deg"][rest])
    assert err.max() < 1.0, err.max()
    assert (tr["fw_calib_state"][rest] == 0).all()  # RC_CAL_DONE


def test_calibration_on_a_slope_waits_for_the_rover_to_rest_and_says_why():
    r = _boot(11.0, 13, duration=15.0)
    tr = r.trace
    t_done = _mode_time(r, "disarmed")
    assert t_done is not None
    p = default_params()
    # the held rover rolls to its rest (the centre of mass over the contact) first
    assert t_done > p["calibration_s"] + 1.0
    cal = tr["t"] < t_done
    assert np.abs(tr["speed"][cal]).max() > 0.1  # it did move, and calibration waited
    # while it moved the firmware said why (gyro, accelerometer or joint motion)
    assert set(np.unique(tr["fw_calib_state"][cal])) & {2.0, 3.0, 4.0}
    # the window that counted was at rest
    window = (tr["t"] >= t_done - p["calibration_s"] + 0.05) & cal
    assert np.abs(tr["speed"][window]).max() < STILL_MPS


def _straight(slope_deg: float, heading_deg: float, seed: int) -> RunResult:
    terrain = {"kind": "slope", "slope_deg": slope_deg} if slope_deg else {"kind": "flat"}
    drive = {"mode": "closed-loop", "reference": [[0, 0, 0], [10.0, 1.0, 0], [23.0, 0.0, 0]]}
    return run_scenario(
        scenario(
            duration=27.0,
            seed=seed,
            terrain=terrain,
            drive=drive,
            initial={"heading_deg": heading_deg},
        )
    )


_ACROSS_SEEDS = _RNG.integers(1000, 9999, size=2).tolist()


@pytest.mark.parametrize(
    ("slope_deg", "heading_deg", "seed", "max_heading_error_deg", "max_cross_track_m"),
    [
        (0.0, 0.0, 2, 3.0, 0.3),
        (0.0, 137.0, 3, 3.0, 0.3),
        (8.0, 0.0, 7, 3.0, 0.3),  # straight up
        (8.0, 180.0, 9, 3.0, 0.3),  # straight down
        (11.0, 0.0, 4, 3.0, 0.3),
        (8.0, 90.0, _ACROSS_SEEDS[0], 5.0, 0.3),  # across, 90 deg from the fall line
        (8.0, -90.0, _ACROSS_SEEDS[1], 5.0, 0.3),
    ],
)
def test_heading_holds_with_the_stick_centred_on_flat_ground_and_on_a_slope(
    slope_deg: float,
    heading_deg: float,
    seed: int,
    max_heading_error_deg: float,
    max_cross_track_m: float,
):
    r = _straight(slope_deg, heading_deg, seed)
    m = r.summary["metrics"]
    assert m["heading_error_max_deg"] is not None
    assert m["heading_error_max_deg"] <= max_heading_error_deg
    assert m["cross_track_max_m"] <= max_cross_track_m
    tr = r.trace
    # and it holds the 1 m/s it was asked for, up the slope too (the climb at 1 m/s)
    cruise = (tr["t"] >= 14.0) & (tr["t"] <= 22.0)
    assert abs(float(np.mean(tr["speed"][cruise])) - 1.0) < 0.03
    # it drove its 13 s at 1 m/s: about 12 m (the slew limit takes 1 s of it)
    moved = math.hypot(tr["x"][-1] - tr["x"][0], tr["y"][-1] - tr["y"][0])
    assert 10.0 < moved < 14.0
    # the firmware's heading is the truth's, turned to start from 0 at calibration
    t_arm = _mode_time(r, "armed")
    sel = tr["t"] > t_arm
    truth = np.unwrap(np.radians(tr["heading_deg"][sel]))
    fw = np.unwrap(np.radians(tr["fw_heading_deg"][sel]))
    drift = np.degrees((truth - truth[0]) - (fw - fw[0]))
    assert np.abs(drift).max() < 2.0


def test_heading_hold_metric_on_a_drawn_path():
    """A path at 10 deg for 4 s, then a 5 deg heading error and a 0.3 m side step."""
    t = np.arange(0.0, 10.0, 0.01)
    h = np.where(t < 6.0, 10.0, 15.0)
    d = np.radians(10.0)
    x = t * math.cos(d) - np.where(t < 7.0, 0.0, 0.3) * math.sin(d)
    y = t * math.sin(d) + np.where(t < 7.0, 0.0, 0.3) * math.cos(d)
    trace = {"t": t, "heading_deg": h, "x": x, "y": y}
    ref = ((0.0, 1.0, 0.0), (9.0, 0.0, 0.0))
    out = heading_hold(ref, trace, 10.0, start_s=1.0)
    assert out["heading_error_max_deg"] == pytest.approx(5.0)
    assert out["cross_track_max_m"] == pytest.approx(0.3, abs=1e-9)
    # a turning stretch is not judged, and judging starts 2 s after the stretch
    turning = ((0.0, 1.0, 20.0), (9.0, 0.0, 20.0))
    assert heading_hold(turning, trace, 10.0)["heading_error_max_deg"] is None
    rate = yaw_rate_deg_s({"t": t, "heading_deg": (30.0 * t + 180.0) % 360.0 - 180.0})
    assert np.allclose(rate[1:-1], 30.0)
