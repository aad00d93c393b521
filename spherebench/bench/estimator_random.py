"""``spherebench bench estimator --random N``: the pendulum-angle filters and the firmware's own
estimate on N generated missions (sim/mission_random.py) nobody tuned on: worst, median and
p95 per filter, in up to two worker processes."""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from spherebench.bench.estimator import (
    EVAL_START_S,
    FILTERS,
    FIRMWARE_TARGET_RMS_DEG,
    TARGET_BASELINE_RATIO,
    TARGET_MAX_DEG,
    TARGET_RMS_DEG,
    capture,
    checks,
    errors,
)


def _mission_stats(ef: np.ndarray, el: np.ndarray | None = None) -> dict[str, float]:
    """One mission's RMS and max error (deg) over both angles pooled (forward only when ``el``
    is None)."""
    both = np.degrees(ef if el is None else np.concatenate([ef, el]))
    return {"rms_deg": float(np.sqrt(np.mean(both**2))), "max_deg": float(np.max(np.abs(both)))}


def random_mission_run(seed: int, terrain: str | None = None) -> dict[str, Any]:
    """Fly generated mission ``seed`` (sim/mission_random.py) and score every filter and the
    firmware's own forward estimate (trace ``fw_forward_deg`` against ``forward_deg``) on it:
    seed, terrain, steepest-slope description, per-name ``rms_deg`` / ``max_deg`` (deg).
    Judged from EVAL_START_S after the firmware's boot calibration ended: with no hand at
    boot a rover on a slope rolls to its rest first (the firmware holds its joints and waits),
    and until then no estimate, the firmware's or the ground's, has a still start."""
    from sim.mission_random import random_mission
    from sim.scenario import parse_scenario

    m = random_mission(seed, terrain)
    cap = capture(parse_scenario(m, src=m["name"]))
    out: dict[str, Any] = {"seed": seed, "terrain": m["terrain"]["kind"], "name": m["name"]}
    start = cap.calibrated_s + EVAL_START_S
    out["eval_start_s"] = start
    for name, make in FILTERS.items():
        out[name] = _mission_stats(*errors(make(), cap, start))
    if cap.fw_forward_rad is None:
        raise ValueError("bench estimator: the closed-loop trace has no fw_forward_deg")
    keep = cap.t_s >= start - 1e-9
    d = cap.fw_forward_rad[keep] - cap.forward_rad[keep]
    out["firmware_onboard"] = _mission_stats((d + math.pi) % (2.0 * math.pi) - math.pi)
    out["imu_frames"] = cap.frames.get("SB_IMU_DIFFERENTIAL", 0)
    out["duration_s"] = cap.scenario.duration
    return out


def _spread(runs: list[dict[str, Any]], name: str) -> dict[str, float]:
    """Worst (``rms_deg``, ``max_deg``), median and p95 of one name's per-mission figures."""
    out: dict[str, float] = {}
    for key in ("rms_deg", "max_deg"):
        v = np.array([r[name][key] for r in runs])
        out[key] = float(np.max(v))
        out[f"{key}_median"] = float(np.median(v))
        out[f"{key}_p95"] = float(np.percentile(v, 95))
    out["worst_seed"] = int(runs[int(np.argmax([r[name]["rms_deg"] for r in runs]))]["seed"])
    return out


def bench_random(
    n: int,
    first_seed: int = 1000,
    terrain: str | None = None,
    workers: int = 2,
    show_progress: bool = False,
) -> dict[str, Any]:
    """``bench estimator --random N``: generated missions ``first_seed .. first_seed + n - 1``
    in up to 2 worker processes (a progress bar on stderr when ``show_progress``). Per filter
    and for ``firmware_onboard``: ``rms_deg`` and ``max_deg`` the worst over the missions,
    ``*_median`` and ``*_p95``; ``missions`` lists every mission's figures. ``checks`` are the
    Kalman targets on the worst figures (against the best baseline's worst RMS), plus
    ``firmware_rms_ok`` (worst firmware RMS <= FIRMWARE_TARGET_RMS_DEG), which ``pass`` leaves
    out."""
    import concurrent.futures as cf
    import multiprocessing as mp
    from functools import partial

    seeds = list(range(first_seed, first_seed + n))
    workers = max(1, min(2, workers, n))
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="mission", file=sys.stderr, leave=False)
    runs: list[dict[str, Any]] = []
    run = partial(random_mission_run, terrain=terrain)
    if workers == 1:
        for seed in seeds:
            runs.append(run(seed))
            if bar is not None:
                bar.update(1)
    else:
        with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            for r in pool.map(run, seeds):
                runs.append(r)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    stats = {name: _spread(runs, name) for name in FILTERS}
    onboard = _spread(runs, "firmware_onboard")
    expected = sum(r["duration_s"] for r in runs) * 25.0
    report: dict[str, Any] = {
        "scenario": "random",
        "seeds": seeds,
        "terrain": terrain,
        "tuning_seeds": "< 1000 (dev: generated missions 1..30)",
        "eval_start_s": EVAL_START_S,
        "filters": stats,
        "firmware_onboard": onboard,
        "imu_frames_lost_fraction": max(0.0, 1.0 - sum(r["imu_frames"] for r in runs) / expected),
        "missions": runs,
        "targets": {
            "rms_deg": TARGET_RMS_DEG,
            "max_deg": TARGET_MAX_DEG,
            "rms_vs_best_baseline": TARGET_BASELINE_RATIO,
            "firmware_onboard_rms_deg": FIRMWARE_TARGET_RMS_DEG,
        },
    }
    report["checks"] = checks(stats)
    report["checks"]["firmware_rms_ok"] = onboard["rms_deg"] <= FIRMWARE_TARGET_RMS_DEG
    return report


def format_random(report: dict[str, Any]) -> str:
    """The human table of ``bench_random``: worst / median / p95 RMS and max (deg) per filter."""
    n = len(report["seeds"])
    lines = [
        f"bench estimator --random {n}: seeds {report['seeds'][0]}..{report['seeds'][-1]} "
        f"(tuned on seeds {report['tuning_seeds']}), IMU frames lost "
        f"{100 * report['imu_frames_lost_fraction']:.1f} %",
        f"{'filter':<18}{'RMS worst':>10}{'median':>8}{'p95':>8}{'max worst':>10}{'median':>8}"
        f"{'p95':>8}  worst seed",
    ]
    rows = [*report["filters"].items(), ("firmware_onboard", report["firmware_onboard"])]
    for name, s in rows:
        lines.append(
            f"{name:<18}{s['rms_deg']:>10.3f}{s['rms_deg_median']:>8.3f}{s['rms_deg_p95']:>8.3f}"
            f"{s['max_deg']:>10.3f}{s['max_deg_median']:>8.3f}{s['max_deg_p95']:>8.3f}"
            f"  {s['worst_seed']}"
        )
    c = report["checks"]
    lines.append(
        f"kalman: worst RMS <= {TARGET_RMS_DEG} {'ok' if c['rms_ok'] else 'MISSED'}, worst max <= "
        f"{TARGET_MAX_DEG} {'ok' if c['max_ok'] else 'MISSED'}, / best baseline "
        f"{c['rms_ratio_to_best_baseline']:.2f} <= {TARGET_BASELINE_RATIO} "
        f"{'ok' if c['ratio_ok'] else 'MISSED'}; firmware worst RMS <= {FIRMWARE_TARGET_RMS_DEG} "
        f"{'ok' if c['firmware_rms_ok'] else 'MISSED'} (reported, not in PASS)"
    )
    lines.append("PASS" if c["pass"] else "FAIL")
    return "\n".join(lines)
