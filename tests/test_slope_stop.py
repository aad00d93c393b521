"""A stop on a slope holds: a ball has no brake, so a failsafe or a disarm that turned the
motors off once still would let it roll away downhill (it did: the estimator mission's seed 13
rolled off a 4 deg slope after a 0.5 s radio gap and tumbled). The firmware disarms after a
stop only where the pendulum's world lean is within REST_LEAN_MAX (level ground); elsewhere it
holds, armed in failsafe, until the link is back and it is re-armed, or it is killed.

Closed loop, the C firmware in the loop, a total radio loss at rest; the slopes and seeds are
drawn at random (not tuned on)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.firmware import default_params
from sim.runner import run_scenario

from .helpers import scenario

_RNG = np.random.default_rng(20261225)
_CASES = [
    (float(s), int(k))
    for s, k in zip(
        np.round(_RNG.uniform(3.0, 12.0, size=2), 1), _RNG.integers(100, 9999, size=2), strict=True
    )
]
FAILSAFE, ARMED, DISARMED = 3, 2, 1
LOSS = (15.0, 23.0)  # s: the radio is down for 8 s while the rover rests (calibrated by then)


def _rest_through_a_loss(slope_deg: float, seed: int):
    terrain = {"kind": "slope", "slope_deg": slope_deg} if slope_deg else {"kind": "flat"}
    drive = {
        "mode": "closed-loop",
        "reference": [[0.0, 0.0, 0.0]],
        "link_down": [list(LOSS)],
    }
    return run_scenario(scenario(duration=26.0, seed=seed, terrain=terrain, drive=drive))


@pytest.mark.parametrize(("slope_deg", "seed"), _CASES)
def test_a_failsafe_on_a_slope_holds_the_rover_where_it_stopped(slope_deg: float, seed: int):
    r = _rest_through_a_loss(slope_deg, seed)
    tr = r.trace
    t, mode = np.asarray(tr["t"]), np.asarray(tr["fw_mode"])
    during = (t > LOSS[0] + 1.0) & (t < LOSS[1])
    assert mode[int(np.searchsorted(t, LOSS[0])) - 1] == ARMED
    assert set(mode[during].tolist()) == {FAILSAFE}  # held, never disarmed
    x, y = np.asarray(tr["x"]), np.asarray(tr["y"])
    k0 = int(np.searchsorted(t, LOSS[0]))
    drift = np.hypot(x[during] - x[k0], y[during] - y[k0])
    assert float(drift.max()) < 0.05  # m: it stays where the loss found it
    # the pendulum really is holding it: the closed-form hold lean, asin(R sin(a) / a_com),
    # is well past the disarm limit on these slopes
    lean = np.abs(np.asarray(tr["forward_deg"])[during])
    assert float(lean.min()) > math.degrees(default_params()["rest_lean_max_rad"])
    # the link is back: the operator's next arm resumes
    assert mode[-1] == ARMED


def test_a_failsafe_on_level_ground_still_turns_the_motors_off():
    r = _rest_through_a_loss(0.0, 7)
    tr = r.trace
    t, mode = np.asarray(tr["t"]), np.asarray(tr["fw_mode"])
    p = default_params()
    off = t > LOSS[0] + p["failsafe_timeout_s"] + p["still_time_s"] + 0.2
    assert DISARMED in set(mode[off & (t < LOSS[1])].tolist())
