"""Closed-loop performance metrics from a ground-truth trace: step response (rise, settling,
overshoot, steady-state error), pendulum swing, lateral step or yaw-rate step, heading hold
(heading error and cross-track), turn radius, time to stand still.

Pure numpy on the trace columns (sim.runner.TRACE_COLUMNS) and the scenario's reference table;
every time is simulated seconds from the step, every speed m/s, every angle degrees.
"""

from __future__ import annotations

import math

import numpy as np

SETTLE_BAND = 0.02  # settling band, fraction of the step
STILL_MPS = 0.02  # |speed| below this counts as still


def _segment(
    rows: tuple[tuple[float, float, float], ...], col: int, end: float
) -> tuple[float, float, float] | None:
    """(t0, t1, value) of the first reference step of column ``col`` to a non-zero value."""
    for i, r in enumerate(rows):
        if r[0] >= end:
            return None  # the run ended before this step
        if r[col] != 0.0:
            t1 = end
            for later in rows[i + 1 :]:
                if later[col] != r[col]:
                    t1 = later[0]
                    break
            return r[0], t1, r[col]
    return None


def step_response(t: np.ndarray, y: np.ndarray, t0: float, t1: float, target: float) -> dict:
    """Rise time (10-90 %), 2 % settling time, overshoot (%) and steady-state error (target
    minus the mean of the last second) of ``y`` stepping from 0 to ``target`` at ``t0``,
    judged until ``t1``. A quantity never reached is None."""
    sel = (t >= t0) & (t <= t1 + 1e-9)
    ts, ys = t[sel] - t0, y[sel] * math.copysign(1.0, target)
    mag = abs(target)
    out: dict = {"step_at_s": t0, "target": target}

    def first(cond: np.ndarray) -> float | None:
        idx = np.flatnonzero(cond)
        return float(ts[idx[0]]) if idx.size else None

    t10, t90 = first(ys >= 0.1 * mag), first(ys >= 0.9 * mag)
    out["rise_time_s"] = t90 - t10 if t10 is not None and t90 is not None else None
    outside = np.flatnonzero(np.abs(ys - mag) > SETTLE_BAND * mag)
    if outside.size == 0:
        out["settling_time_s"] = 0.0
    elif outside[-1] + 1 < ts.size:
        out["settling_time_s"] = float(ts[outside[-1] + 1])
    else:
        out["settling_time_s"] = None
    out["overshoot_pct"] = max(0.0, (float(ys.max()) - mag) / mag * 100.0) if ys.size else None
    last = ts >= ts[-1] - 1.0 if ts.size else ts
    out["steady_state_error"] = (
        float(mag - ys[last].mean()) * math.copysign(1.0, target) if ts.size else None
    )
    return out


def circle_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Least-squares circle through (x, y) (Kasa): centre (cx, cy) and each point's radius."""
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x**2 + y**2
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = sol[0] / 2.0, sol[1] / 2.0
    return float(cx), float(cy), np.hypot(x - cx, y - cy)


HOLD_SETTLE_S = 2.0  # heading hold is judged from this long after a straight stretch starts


def yaw_rate_deg_s(trace: dict[str, np.ndarray]) -> np.ndarray:
    """True yaw rate (deg/s) from the trace's heading, unwrapped."""
    h = np.unwrap(np.radians(trace["heading_deg"]))
    return np.degrees(np.gradient(h, trace["t"])) if h.size > 1 else np.zeros_like(h)


def heading_hold(
    reference: tuple[tuple[float, float, float], ...],
    trace: dict[str, np.ndarray],
    duration: float,
    start_s: float = 0.0,
) -> dict:
    """Heading error (deg) and cross-track error (m) over every stretch of the reference where
    the yaw-rate column is 0, each judged from HOLD_SETTLE_S after the stretch starts (and not
    before ``start_s``, the end of calibration and arming) against the heading held and the
    line through the position at that instant. None when there is no such stretch."""
    t = trace["t"]
    h = np.unwrap(np.radians(trace["heading_deg"]))
    stretches: list[tuple[float, float]] = []
    for i, r in enumerate(reference):
        end = reference[i + 1][0] if i + 1 < len(reference) else duration
        if r[2] != 0.0:
            continue
        if stretches and abs(stretches[-1][1] - r[0]) < 1e-9:
            stretches[-1] = (stretches[-1][0], end)  # rows that only change the speed
        else:
            stretches.append((r[0], end))
    worst_h = worst_x = None
    for a, b in stretches:
        t0 = max(a, start_s) + HOLD_SETTLE_S
        sel = (t >= t0) & (t <= min(b, duration))
        if sel.sum() < 2:
            continue
        i0 = int(np.flatnonzero(sel)[0])
        eh = float(np.degrees(np.abs(h[sel] - h[i0])).max())
        d = (math.cos(h[i0]), math.sin(h[i0]))
        ct = -(trace["x"][sel] - trace["x"][i0]) * d[1] + (trace["y"][sel] - trace["y"][i0]) * d[0]
        ex = float(np.abs(ct).max())
        worst_h = eh if worst_h is None else max(worst_h, eh)
        worst_x = ex if worst_x is None else max(worst_x, ex)
    return {"heading_error_max_deg": worst_h, "cross_track_max_m": worst_x}


def compute_metrics(
    reference: tuple[tuple[float, float, float], ...],
    trace: dict[str, np.ndarray],
    duration: float,
    release_s: float = 0.0,
    steer_mode: str = "lateral",
    calibrated_s: float = 0.0,
) -> dict:
    """All metrics that apply to this reference table (see the module docstring).
    ``steer_mode``: what the reference's third column is ("lateral": the joint angle, deg;
    "yaw_rate": deg/s). ``calibrated_s``: when the firmware finished calibrating and was armed
    (time to still and heading hold count from then)."""
    t = trace["t"]
    out: dict = {}
    duration = min(duration, float(t[-1]))
    speed_seg = _segment(reference, 1, duration)
    if speed_seg is not None:
        t0, t1, v = speed_seg
        sr = step_response(t, trace["speed"], t0, t1, v)
        out["speed_step"] = sr
        for k in ("rise_time_s", "settling_time_s", "overshoot_pct", "steady_state_error"):
            out[k] = sr[k]
        if sr["settling_time_s"] is not None:
            sel = (t >= t0 + sr["settling_time_s"]) & (t <= t1)
            fwd = trace["forward_deg"][sel]
            out["pendulum_swing_deg"] = float(np.ptp(fwd)) if fwd.size else None
        else:
            out["pendulum_swing_deg"] = None
    lat_seg = _segment(reference, 2, duration)
    if steer_mode == "yaw_rate":
        out.update(heading_hold(reference, trace, duration, calibrated_s))
        if lat_seg is not None:
            t0, t1, rate = lat_seg
            yr = step_response(t, yaw_rate_deg_s(trace), t0, t1, rate)
            out["yaw_rate_step"] = yr
            out["yaw_rate_settling_time_s"] = yr["settling_time_s"]
    elif lat_seg is not None:
        t0, t1, lat = lat_seg
        lr = step_response(t, trace["lateral_joint_deg"], t0, t1, lat)
        tail = (t >= t0 + 0.5 * (t1 - t0)) & (t <= t1)
        lr["roll_rate_rms_deg_s"] = float(np.sqrt(np.mean(trace["roll_rate_deg_s"][tail] ** 2)))
        out["lateral_step"] = lr
    if speed_seg is not None and lat_seg is not None:
        t0 = max(speed_seg[0], lat_seg[0])
        t1 = min(speed_seg[1], lat_seg[1])
        half = (t >= t0 + 0.5 * (t1 - t0)) & (t <= t1)
        if half.sum() >= 10:
            _, _, r = circle_fit(trace["x"][half], trace["y"][half])
            out["turn_radius_m"] = float(r.mean())
            out["turn_radius_std_m"] = float(r.std())
    if all(r[1] == 0.0 for r in reference):
        t_from = max(release_s, calibrated_s)
        moving = np.flatnonzero((t >= t_from) & (np.abs(trace["speed"]) >= STILL_MPS))
        if not math.isfinite(t_from):
            out["time_to_still_s"] = None  # never calibrated: never flown
        elif moving.size == 0:
            out["time_to_still_s"] = 0.0
        elif moving[-1] + 1 < t.size:
            out["time_to_still_s"] = float(t[moving[-1] + 1] - t_from)
        else:
            out["time_to_still_s"] = None
        out["final_forward_deg"] = float(trace["forward_deg"][-1])
    return out
