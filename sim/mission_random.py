"""Random closed-loop missions for testing estimators on ground nobody tuned them on.

``random_mission(seed, terrain)`` returns a scenario as a plain dict (the TOML tables of
sim/scenario.py), ``mission_toml`` writes it as TOML; same seed and arguments, same mission.
Pure logic: no file, no clock, no global random state (``numpy.random.default_rng(seed)``).

What a mission holds (the ranges are module constants, and tests/test_mission_random.py checks
them on many seeds):

* terrain ``flat``, ``slope`` (a plane of 1..12 deg), ``ramp`` (flat floor, an incline of
  3..12 deg, a wide plateau) or ``grid`` (thesis sec. 4.4.2's sinusoid, its amplitude set for a
  steepest slope of 3..12 deg); ``terrain=None`` picks one from the seed;
* ``[drive] mode = "closed-loop"`` with a reference table of ``[t s, speed m/s, third]`` rows:
  speeds up to 2.5 m/s (lower on steep ground: ``speed_cap_mps``), cruises, reversals, stops,
  steady turns both ways and weaving; the third column stays within +-20 so it is valid both as
  a yaw rate in deg/s and as the lateral pendulum angle in deg (the firmware's ``steer_mode``
  is left at its default);
* every speed is held at least ``|change| / ACCEL_MPS2 + MIN_HOLD_S`` (the firmware slews its
  speed reference at 1.2 m/s^2, so the rover reaches each speed and holds it a while);
* the rover at rest with zero references for the first ``START_S`` (boot calibration, 1 s),
  no hand at boot (no ``[initial] release_s``), a stop at the end;
* on bounded ground (ramp, grid) the planner dead-reckons the commanded path twice, the third
  column read as a yaw rate (deg/s) and as a lateral angle (deg; the twin's closed loop then
  turns at about ``LATERAL_YAW_GAIN`` deg/s per deg at 1 m/s and above), and keeps both inside
  its box (``BOUND_MARGIN_M``, ``RAMP_BOX_M``), reversing or driving straight back when a
  segment would leave; there every turn is followed by its mirror and every weave is a
  symmetric S (half, full, ..., half swings), so the commanded heading comes back to where it
  was whichever way the firmware reads the column;
* a lossy NRF24 link (``[radio]``: 0..25 % loss in bursts of 1..4 packets, 3..15
  retransmissions) and the seed as the sensor-noise seed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

TERRAIN_KINDS = ("flat", "slope", "ramp", "grid")
DURATION_S = 90.0  # default mission length, s
START_S = 2.0  # rest with zero references from boot (calibration 1 s, then a pause), s
END_STOP_S = 3.0  # the last row: stop and stay still this long, s
SLOPE_RANGE_DEG = (1.0, 12.0)  # slope terrain
RAMP_SLOPE_RANGE_DEG = (3.0, 12.0)  # ramp incline
GRID_SLOPE_RANGE_DEG = (3.0, 12.0)  # grid: steepest slope atan(A k)
SLOPE_MAX_DEG = 12.0
SPEED_MAX_MPS = 2.5
SPEED_MIN_MPS = 0.3  # slowest non-zero speed of a segment, m/s
THIRD_MAX = 20.0  # |third column|: deg/s of yaw rate or deg of lateral angle
THIRD_MIN = 5.0  # smallest |third| of a turn or weave
ACCEL_MPS2 = 1.2  # the firmware's speed slew (rc_core.c accel_max_mps2), m/s^2
MIN_HOLD_S = 1.0  # a speed is held this long after the slew at least, s
SEGMENT_HOLD_S = (1.5, 6.0)  # extra hold of a segment after its slew, s
GRID_WAVENUMBER = 6.0 * math.pi / 10.0  # rad/m, sim/scene.py
GRID_SIZE_M = 40.0  # grid side, m (the 201 x 201 heightfield: 0.2 m spacing)
BOUND_MARGIN_M = 6.0  # grid: the planned path stays this far inside its edges, m
# ramp: the planned path stays this far behind the foot, past the top edge and off the centre
# line (m); the ramp is RAMP_WIDTH_M wide and its plateau RAMP_PLATEAU_M long
RAMP_BOX_M = (10.0, 15.0, 12.0)
RAMP_WIDTH_M = 40.0
RAMP_PLATEAU_M = 40.0
SEGMENT_KINDS = ("cruise", "turn", "weave", "stop", "reverse")
_SEGMENT_P = (0.25, 0.2, 0.2, 0.15, 0.2)
_PLAN_DT = 0.1  # dead-reckoning step, s
# yaw rate (deg/s) per deg of lateral reference at >= LATERAL_YAW_FULL_MPS: measured on the twin
# (closed loop, flat: 10 and 20 deg at 0.5, 1 and 2 m/s give 1.7..2.2 deg/s per deg), rounded up
LATERAL_YAW_GAIN = 2.3
LATERAL_YAW_FULL_MPS = 0.5


def speed_cap_mps(slope_deg: float) -> float:
    """Highest speed (m/s) the generator asks for on ground whose steepest slope is
    ``slope_deg`` (deg): 2.5 m/s on the flat, 0.1 m/s less per degree (1.3 m/s at 12 deg)."""
    return SPEED_MAX_MPS - 0.1 * abs(slope_deg)


def _cents(speed_mps: float) -> float:
    """A speed magnitude (m/s) rounded down to 0.01 m/s (so a rounded speed never exceeds its
    cap)."""
    return math.floor(speed_mps * 100.0 + 1e-9) / 100.0


def terrain_for_seed(seed: int) -> str:
    """The terrain kind a seed picks when none is asked for (uniform over TERRAIN_KINDS)."""
    rng = np.random.default_rng([seed, 7])
    return TERRAIN_KINDS[int(rng.integers(len(TERRAIN_KINDS)))]


def _terrain(kind: str, rng: np.random.Generator) -> tuple[dict[str, Any], float]:
    """The ``[terrain]`` table and its steepest slope (deg)."""
    if kind == "flat":
        return {"kind": "flat"}, 0.0
    if kind == "slope":
        s = round(float(rng.uniform(*SLOPE_RANGE_DEG)), 2)
        return {"kind": "slope", "slope_deg": s}, s
    if kind == "ramp":
        s = round(float(rng.uniform(*RAMP_SLOPE_RANGE_DEG)), 2)
        t = {
            "kind": "ramp",
            "slope_deg": s,
            "ramp_start": round(float(rng.uniform(3.0, 10.0)), 2),
            "ramp_length": round(float(rng.uniform(3.0, 8.0)), 2),
            "crest_radius": round(float(rng.uniform(0.5, 2.0)), 2),
            "plateau_length": RAMP_PLATEAU_M,
            "ramp_width": RAMP_WIDTH_M,
        }
        return t, s
    if kind == "grid":
        s = round(float(rng.uniform(*GRID_SLOPE_RANGE_DEG)), 2)
        amp = round(math.tan(math.radians(s)) / GRID_WAVENUMBER, 4)
        return {"kind": "grid", "amplitude": amp, "size": GRID_SIZE_M}, s
    raise ValueError(f"terrain must be one of {', '.join(TERRAIN_KINDS)}, got {kind!r}")


def _box(kind: str, ter: dict[str, Any]) -> tuple[float, float, float] | None:
    """The planning box on bounded ground, (x_min, x_max, half width) in m, or None (flat and
    slope are planes without edges). The ramp's box herds the rover over the incline."""
    if kind == "grid":
        half = ter["size"] / 2.0 - BOUND_MARGIN_M
        return -half, half, half
    if kind == "ramp":
        top = ter["ramp_start"] + ter["ramp_length"]
        return ter["ramp_start"] - RAMP_BOX_M[0], top + RAMP_BOX_M[1], RAMP_BOX_M[2]
    return None


def _inside(box: tuple[float, float, float] | None, x: float, y: float) -> bool:
    """Whether (x, y) (m) is inside the planning box."""
    return box is None or (box[0] < x < box[1] and abs(y) < box[2])


class _Planner:
    """Dead reckoning of the commanded path under both readings of the third column: speed
    slewed at ACCEL_MPS2 (m/s^2); heading turned at the column read as deg/s (scaled down below
    0.3 m/s: a pendulum rover turns by rolling), and at LATERAL_YAW_GAIN times it read as a
    lateral angle (deg; scaled down below LATERAL_YAW_FULL_MPS). Positions in m, heading rad."""

    def __init__(self, kind: str, ter: dict[str, Any]) -> None:
        self.box = _box(kind, ter)
        self.v = 0.0
        self.poses = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]  # (x, y, psi) per reading

    @staticmethod
    def _yaw_rate(k: int, third: float, v: float) -> float:
        """Yaw rate (rad/s) of reading ``k`` (0 yaw rate, 1 lateral angle) at speed v (m/s)."""
        if k == 0:
            return math.radians(third) * min(1.0, abs(v) / 0.3)
        return math.radians(LATERAL_YAW_GAIN * third) * min(1.0, abs(v) / LATERAL_YAW_FULL_MPS)

    def fly(self, speed: float, third: float, dur: float, commit: bool = True) -> bool:
        """Fly ``dur`` s of (speed m/s, third); whether both readings stay inside; ``commit``
        keeps the new state."""
        v, poses = self.v, [list(p) for p in self.poses]
        ok = True
        for _ in range(max(1, round(dur / _PLAN_DT))):
            dv = speed - v
            v += math.copysign(min(abs(dv), ACCEL_MPS2 * _PLAN_DT), dv)
            for k, p in enumerate(poses):
                p[2] += self._yaw_rate(k, third, v) * _PLAN_DT
                p[0] += v * math.cos(p[2]) * _PLAN_DT
                p[1] += v * math.sin(p[2]) * _PLAN_DT
                ok = ok and _inside(self.box, p[0], p[1])
        if commit:
            self.v, self.poses = v, [(p[0], p[1], p[2]) for p in poses]
        return ok

    def homeward_sign(self) -> float:
        """+1 or -1: the speed sign that drives straight towards the planning box's middle
        (the readings' mean distance along their headings)."""
        cx = 0.0 if self.box is None else 0.5 * (self.box[0] + self.box[1])
        d = sum((cx - x) * math.cos(psi) - y * math.sin(psi) for x, y, psi in self.poses)
        return 1.0 if d >= 0.0 else -1.0

    def copy(self) -> _Planner:
        """A planner in the same state (to try a segment on)."""
        p = _Planner.__new__(_Planner)
        p.box, p.v, p.poses = self.box, self.v, list(self.poses)
        return p


def _segment(
    rng: np.random.Generator, v_now: float, cap: float, bounded: bool
) -> tuple[str, list[tuple[float, float, float]]]:
    """One random segment: its kind and its rows as (duration s, speed m/s, third). On
    ``bounded`` ground a turn comes back (the mirror turn follows) and a weave is a symmetric S."""
    kind = SEGMENT_KINDS[int(rng.choice(len(SEGMENT_KINDS), p=_SEGMENT_P))]
    sign = math.copysign(1.0, v_now) if v_now != 0.0 else float(rng.choice([-1.0, 1.0]))
    if kind == "reverse":
        sign = -sign if v_now != 0.0 else sign
    mag = float(rng.uniform(SPEED_MIN_MPS, cap))
    speed = 0.0 if kind == "stop" else sign * _cents(mag)
    hold = float(rng.uniform(*SEGMENT_HOLD_S))
    slew = abs(speed - v_now) / ACCEL_MPS2
    third = round(float(rng.uniform(THIRD_MIN, THIRD_MAX)) * float(rng.choice([-1.0, 1.0])), 1)
    if kind == "turn":
        if bounded:
            turn = MIN_HOLD_S + 0.5 * hold
            return kind, [
                (slew + MIN_HOLD_S, speed, 0.0),
                (turn, speed, third),
                (turn, speed, -third),
            ]
        return kind, [(slew + MIN_HOLD_S + hold, speed, third)]
    if kind == "weave":
        half = float(rng.uniform(1.0, 3.0))
        n = int(rng.integers(2, 6))
        rows = [(slew + MIN_HOLD_S, speed, 0.0)]
        if bounded:  # +half, -full, +full, ..., +-half, n even: heading and offset come back
            n += n % 2
            rows.append((0.5 * half, speed, third))
            rows += [(half, speed, -third if k % 2 == 0 else third) for k in range(n - 1)]
            rows.append((0.5 * half, speed, third if n % 2 == 0 else -third))
            return kind, rows
        rows += [(half, speed, third if k % 2 == 0 else -third) for k in range(n)]
        return kind, rows
    return kind, [(slew + MIN_HOLD_S + hold, speed, 0.0)]


def random_mission(
    seed: int, terrain: str | None = None, duration_s: float = DURATION_S
) -> dict[str, Any]:
    """A random closed-loop mission (the scenario as TOML tables; see the module docstring).

    ``seed`` (>= 0) sets everything, terrain included when ``terrain`` is None (then
    ``terrain_for_seed``); ``duration_s`` (>= 10 s) the mission length."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    if duration_s < 10.0:
        raise ValueError(f"duration must be >= 10 s, got {duration_s}")
    kind = terrain if terrain is not None else terrain_for_seed(seed)
    rng = np.random.default_rng([seed, 1])
    ter, steepest = _terrain(kind, rng)
    cap = speed_cap_mps(steepest)
    plan = _Planner(kind, ter)
    rows: list[list[float]] = [[0.0, 0.0, 0.0]]
    kinds: list[str] = []
    t, v_now = START_S, 0.0
    end_at = duration_s - END_STOP_S - SPEED_MAX_MPS / ACCEL_MPS2  # room to stop
    while True:
        seg_kind, seg = _segment(rng, v_now, cap, plan.box is not None)
        probe = plan.copy()
        if not all(probe.fly(s, c, d) for d, s, c in seg):
            speed = plan.homeward_sign() * _cents(float(rng.uniform(SPEED_MIN_MPS, cap)))
            hold = MIN_HOLD_S + float(rng.uniform(*SEGMENT_HOLD_S))
            seg_kind, seg = "home", [(abs(speed - v_now) / ACCEL_MPS2 + hold, speed, 0.0)]
        if t + sum(d for d, _, _ in seg) > end_at:
            break
        for d_s, s, c in seg:
            d = math.ceil(d_s * 100.0 - 1e-6) / 100.0  # rows on a 10 ms grid, holds not cut
            plan.fly(s, c, d)
            rows.append([round(t, 2), s, c])
            t = round(t + d, 2)
            v_now = s
        kinds.append(seg_kind)
    rows.append([round(t, 2), 0.0, 0.0])
    duration = duration_s
    loss = round(float(rng.uniform(0.0, 0.25)), 3)
    burst = round(float(rng.uniform(1.0, 4.0)), 2)
    loss = min(loss, round(burst / (1.0 + burst) - 1e-3, 3))
    name = f"random_{kind}_{seed}"
    return {
        "name": name,
        "description": (
            f"Random mission (sim/mission_random.py, seed {seed}): {kind}, steepest "
            f"{steepest:g} deg, speeds up to {max(abs(r[1]) for r in rows):g} m/s; "
            f"segments: {', '.join(kinds)}"
        ),
        "duration": round(float(duration), 2),
        "seed": seed,
        "terrain": ter,
        "physics": {"timestep": 0.002},
        "radio": {
            "model": "nrf24",
            "loss": loss,
            "mean_burst": burst,
            "arc": int(rng.integers(3, 16)),
        },
        "trace": {"period": 0.01},
        "drive": {"mode": "closed-loop", "reference": rows},
    }


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def mission_toml(mission: dict[str, Any]) -> str:
    """The mission (``random_mission``'s dict) as TOML text: top-level keys, then one table per
    section; the reference table one row a line."""
    lines = ["# generated by `spherebench mission random` (sim/mission_random.py)"]
    tables = {k: v for k, v in mission.items() if isinstance(v, dict)}
    for k, v in mission.items():
        if k not in tables:
            lines.append(f"{k} = {_toml_value(v)}")
    for section, body in tables.items():
        lines += ["", f"[{section}]"]
        for k, v in body.items():
            if k == "reference":
                lines.append("reference = [")
                lines += [f"  {_toml_value(r)}," for r in v]
                lines.append("]")
            else:
                lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"
