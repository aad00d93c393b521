"""Rerun telemetry throughput: batched ``TelemetryView`` against per-sample ``rr.log``.

Both write the same synthetic telemetry (25 Hz pose + 9 series, 1 Hz battery and link) to an
.rrd; the baseline is measured in the same run, so the ratio is what counts on a shared
machine. Also extrapolates the batched rate to a 60-minute mission (the ``--fast`` replay
target is under 60 s for the whole pipeline, this is the Rerun share of it).

    python3 -m uv run --frozen python -m tests.bench.bench_rerun [--mission-s 600] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from groundstation.rerun_blueprint import (
    EVENTS_PATH,
    GCS_TIMELINE,
    PENDULUM_PATH,
    ROVER_PATH,
    ROVER_TIMELINE,
    SERIES_BY_KEY,
    SHELL_PATH,
    SHELL_RADIUS_M,
    quat_pendulum,
    quat_roll_forward,
    quat_yaw,
)
from groundstation.rerun_view import TelemetryView

RATE_HZ = 25.0
GCS0 = 1_767_225_600.0
FAST = ("speed_ref_mps", "speed_mps", "lateral_ref_deg", "lateral_deg", "lateral_est_deg",
        "forward_deg", "forward_est_deg", "current1_a", "current2_a")  # fmt: skip
SLOW = ("pack_v", "soc_pct", "remaining_min", "link_quality_pct")


def telemetry(mission_s: float) -> Iterator[tuple[float, tuple[float, ...], dict[str, float]]]:
    """(t, pose, series) per 25 Hz tick; slow series once a second."""
    for i in range(int(mission_s * RATE_HZ)):
        t = i / RATE_HZ
        a = 0.4 * t / 3.0
        p = (3 * math.sin(a), 3 * (1 - math.cos(a)), a, 0.4 * t / SHELL_RADIUS_M,
             0.3 * math.sin(t), 0.1 * math.cos(t))  # fmt: skip
        values = {k: math.sin(t + j) for j, k in enumerate(FAST)}
        if i % 25 == 0:
            values.update({k: 50.0 + math.cos(t + j) for j, k in enumerate(SLOW)})
        yield t, p, values


def run_batched(path: Path, mission_s: float) -> float:
    """Wall seconds to log the mission through ``TelemetryView`` into ``path``."""
    t0 = time.perf_counter()
    with TelemetryView("bench-batched", live="none", save_path=path) as view:
        for t, p, values in telemetry(mission_s):
            view.log_pose(t, *p, gcs_s=GCS0 + t)
            view.log_series(t, gcs_s=GCS0 + t, **values)
            if t % 60.0 == 0.0:
                view.log_event(t, "info", f"minute {t / 60:.0f}", gcs_s=GCS0 + t)
    return time.perf_counter() - t0


def run_per_sample(path: Path, mission_s: float) -> float:
    """Wall seconds to log the same mission with one ``rr.log`` per entity and sample."""
    t0 = time.perf_counter()
    rec = rr.RecordingStream("spherebench", recording_id="bench-per-sample")
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(path)
    for t, p, values in telemetry(mission_s):
        rec.set_time(ROVER_TIMELINE, duration=t)
        rec.set_time(GCS_TIMELINE, timestamp=GCS0 + t)
        x, y, head, pitch, fwd, lat = p
        rec.log(ROVER_PATH, rr.Transform3D(translation=[x, y, SHELL_RADIUS_M],
                                           quaternion=quat_yaw(np.array(head))))  # fmt: skip
        rec.log(SHELL_PATH, rr.Transform3D(quaternion=quat_roll_forward(np.array(pitch))))
        q = quat_pendulum(np.array(fwd), np.array(lat))
        rec.log(PENDULUM_PATH, rr.Transform3D(quaternion=q))
        for k, v in values.items():
            rec.log(SERIES_BY_KEY[k].path, rr.Scalars(v))
        if t % 60.0 == 0.0:
            rec.log(EVENTS_PATH, rr.TextLog(f"minute {t / 60:.0f}", level="INFO"))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def count_samples(path: Path) -> dict[str, int]:
    """Temporal rows per entity in an .rrd (read back with rerun's reader)."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for ch in RrdReader(path).stream().collect().stream():
        if not ch.is_static:
            counts[ch.entity_path] = counts.get(ch.entity_path, 0) + ch.num_rows
    return counts


def bench_rerun_throughput(mission_s: float = 600.0, out_dir: Path | None = None) -> dict[str, Any]:
    """Log ``mission_s`` s of telemetry both ways; samples/s, ratio, 60-min extrapolation."""
    ticks = int(mission_s * RATE_HZ)
    samples = sum(3 + len(v) for _, _, v in telemetry(mission_s))  # 3 transforms + scalars
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(out_dir) if out_dir is not None else Path(tmp)
        wall_b = run_batched(d / "batched.rrd", mission_s)
        wall_p = run_per_sample(d / "per_sample.rrd", mission_s)
        counts_b, counts_p = count_samples(d / "batched.rrd"), count_samples(d / "per_sample.rrd")
        size_b = (d / "batched.rrd").stat().st_size
    same = {k: counts_b.get(k) for k in counts_p} == counts_p
    rep = {
        "mission_s": mission_s,
        "ticks": ticks,
        "samples": samples,
        "batched_s": wall_b,
        "per_sample_s": wall_p,
        "batched_samples_per_s": samples / wall_b,
        "per_sample_samples_per_s": samples / wall_p,
        "speedup": wall_p / wall_b,
        "batched_60min_s": wall_b * 3600.0 / mission_s,
        "same_samples": same,
        "batched_rrd_bytes": size_b,
    }
    rep["lines"] = [
        f"rerun telemetry, {mission_s:.0f} s mission at {RATE_HZ:.0f} Hz "
        f"({ticks} ticks, {samples} samples):",
        f"  per-sample rr.log : {wall_p:6.2f} s  {samples / wall_p:10.0f} samples/s (baseline)",
        f"  batched columns   : {wall_b:6.2f} s  {samples / wall_b:10.0f} samples/s "
        f"({wall_p / wall_b:.1f}x the baseline)",
        f"  60-min mission, batched: {rep['batched_60min_s']:.1f} s (target < 60 s end to end)",
        f"  both .rrd hold the same samples per entity: {same}",
    ]
    return rep


def main() -> None:
    """CLI: print the report (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission-s", type=float, default=600.0, help="simulated mission length, s")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rep = bench_rerun_throughput(args.mission_s)
    if args.json:
        print(json.dumps({k: v for k, v in rep.items() if k != "lines"}, indent=2))
    else:
        print("\n".join(rep["lines"]))


if __name__ == "__main__":
    main()
