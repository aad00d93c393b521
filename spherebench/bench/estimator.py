"""``spherebench bench estimator``: the pendulum-angle filters against the twin's ground truth.

The twin flies a closed-loop scenario (default: the built-in ``estimator_mission``: a 4 deg
slope, starts, stops, turns both ways, reversing, a lossy NRF24 link) with the C firmware in
the loop. The downlink bytes that reach the ground station (after the modelled radio, frames
lost and all) are captured, decoded with protocol.codec.MavCodec, and every filter gets the
same decoded messages (the bench's ground station also reads the rover's stored accelerometer
calibration, PARAM_REQUEST_READ of ACC_OFF_* / ACC_SCL_*, as ``spherebench gcs`` does on
connect; the PARAM_VALUE answers go to the filters at their arrival time): the Kalman filter
(estimator.pendulum) and the Madgwick, Mahony and complementary baselines
(estimator.pendulum_baselines). The firmware's own estimate (SB_PENDULUM, 10 Hz, held between
frames) is reported alongside, not as a baseline. ``max_deg_outside_failsafe`` leaves out the
rows of a failsafe stop and FAILSAFE_SETTLE_S after it (``failsafe_braking_s`` in all).

Error metric: at every trace row (the twin's truth, ``[trace] period``, 100 Hz in the standard
mission) from ``EVAL_START_S`` = 1.5 s to the end, each filter's
estimate at that instant, given every message sampled at or before it (``time_boot_ms`` is the
sample time; the firmware's clock starts with the twin's, so sim time = time_boot_ms / 1000;
the radio's delivery delay is left out: this measures estimation, not latency), minus the
twin's truth (sim/twin.py ``assembly_angles``). RMS and max are over both angles together
(forward and lateral errors pooled), over all seeds; per-angle figures are in the JSON too.

The 1.5 s: the boot calibration takes the IMU samples of the first second and ends with the
first sample after it (later when that frame is lost); the mission's hand releases the shell at
1.5 s. A row without an estimate counts as 180 deg, so a filter cannot hide by staying silent.
``imu_frames_lost_fraction`` is 1 - SB_IMU_DIFFERENTIAL frames received / (25 Hz x duration).

Seeds: the filters' gains were chosen on ``TUNING_SEEDS`` (baselines: the best RMS of a small
grid each, Madgwick gain 0.0005-0.1, Mahony k_P 0.02-1 x k_I 0.001-0.1, complementary tau
1-100 s; Kalman: one-at-a-time changes of its noise parameters); the bench runs on the held-out
``HELD_OUT_SEEDS`` (or ``--seed N``). Targets (issue 5): Kalman RMS <= 0.5 deg, max <= 1.5 deg,
and RMS <= half the best baseline's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from estimator.pendulum import PendulumKalman
from estimator.pendulum_baselines import ComplementaryBaseline, MadgwickBaseline, MahonyBaseline
from estimator.pendulum_inputs import (
    ACCEL_CALIBRATION_PARAMS,
    PendulumEstimate,
    PendulumFilter,
    sample_time_s,
)
from groundstation.param_reader import ParamReader
from protocol.codec import FIRMWARE_MODES, GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec
from sim.runner import run_scenario
from sim.scenario import Scenario, load_scenario
from sim.sil import GroundLink

DEFAULT_SCENARIO = "estimator_mission"
FAILSAFE_MODE = FIRMWARE_MODES.index("failsafe")  # SB_FIRMWARE_MODE_FAILSAFE
FAILSAFE_SETTLE_S = 2.0  # a failsafe stop's swing counts this long after it ends, s
TUNING_SEEDS = (1, 2)
HELD_OUT_SEEDS = (11, 12, 13)
EVAL_START_S = 1.5
TARGET_RMS_DEG = 0.5
TARGET_MAX_DEG = 1.5
TARGET_BASELINE_RATIO = 0.5
FIRMWARE_TARGET_RMS_DEG = 1.5  # issue 13: the firmware's own forward estimate, worst RMS
BASELINES = ("madgwick", "mahony", "complementary")

FILTERS: dict[str, Callable[[], PendulumFilter]] = {
    "kalman": PendulumKalman,
    "madgwick": MadgwickBaseline,
    "mahony": MahonyBaseline,
    "complementary": ComplementaryBaseline,
}


class _GroundStationTap:
    """A GroundLink wrapper that is the bench's ground station: it decodes every downlink
    frame that reaches it (kept with its arrival time, s) and, as ``spherebench gcs`` does on
    connect, reads the rover's stored accelerometer calibration (PARAM_REQUEST_READ of
    ACCEL_CALIBRATION_PARAMS, paced and re-asked by groundstation.param_reader)."""

    def __init__(
        self, inner: GroundLink, request: tuple[str, ...] = ACCEL_CALIBRATION_PARAMS
    ) -> None:
        self.inner = inner
        self.messages: list[tuple[float, Any]] = []
        self._codec = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self._params = ParamReader(request)

    def to_rover(self, now: float) -> bytes:
        """The operator's frames, and the next parameter request due."""
        out = self.inner.to_rover(now)
        mav = getattr(self.inner, "mav", None)
        if mav is None:
            return out
        target = getattr(self.inner, "target", 1)
        for name in self._params.due(now):
            out += mav.param_request_read_encode(target, 1, name.encode(), -1).pack(mav)
        return out

    def from_rover(self, data: bytes, now: float) -> None:
        """Decode and keep the frames, then pass the bytes on."""
        for m in self._codec.feed(data):
            self.messages.append((now, m))
            if m.get_type() == "PARAM_VALUE":
                self._params.on_param_value(str(m.param_id), float(m.param_value))
        self.inner.from_rover(data, now)

    def summary(self) -> dict:
        """Pass-through."""
        return self.inner.summary()


@dataclass(frozen=True)
class Capture:
    """One run's ground-station view and truth: decoded messages sorted by sample time (stable:
    arrival order within a time), truth times (s) and angles (rad), frames by type."""

    scenario: Scenario
    messages: list[tuple[float, Any]]
    t_s: np.ndarray
    forward_rad: np.ndarray
    lateral_rad: np.ndarray
    frames: dict[str, int]
    fw_forward_rad: np.ndarray | None = None
    calibrated_s: float = 0.0  # when the firmware finished its boot calibration, s
    braking: np.ndarray | None = None  # per truth row: a failsafe stop or FAILSAFE_SETTLE_S after


class _FirmwareEcho:
    """The firmware's own SB_PENDULUM estimate, held between frames (for reference)."""

    def __init__(self) -> None:
        self.last: tuple[float, float] | None = None

    def on_message(self, msg: Any) -> None:
        if msg.get_type() == "SB_PENDULUM":
            self.last = (msg.forward, msg.lateral)

    def estimate(self, t_s: float) -> tuple[float, float] | None:
        return self.last


def capture(scenario: Scenario, progress: Callable[[float], None] | None = None) -> Capture:
    """Run ``scenario`` (closed loop) and return what the ground station received + truth."""
    if scenario.drive.mode != "closed-loop":
        raise ValueError(
            f"bench estimator: scenario {scenario.name!r} is {scenario.drive.mode!r}; it needs "
            '[drive] mode = "closed-loop" (the filters run on the firmware\'s telemetry)'
        )
    taps: list[_GroundStationTap] = []

    def wrap(g: GroundLink) -> GroundLink:
        taps.append(_GroundStationTap(g))
        return taps[-1]

    res = run_scenario(scenario, progress=progress, wrap_operator=wrap)
    msgs: list[tuple[float, int, Any]] = []
    frames: dict[str, int] = {}
    for arrived, m in taps[0].messages:
        kind = m.get_type()
        frames[kind] = frames.get(kind, 0) + 1
        if hasattr(m, "time_boot_ms"):
            msgs.append((sample_time_s(m.time_boot_ms), len(msgs), m))
        elif kind == "PARAM_VALUE":  # no sample time: a parameter holds from its arrival
            msgs.append((arrived, len(msgs), m))
    msgs.sort(key=lambda r: (r[0], r[1]))
    tr = res.trace
    return Capture(
        scenario,
        [(t, m) for t, _, m in msgs],
        np.asarray(tr["t"]),
        np.radians(tr["forward_deg"]),
        np.radians(tr["lateral_deg"]),
        dict(sorted(frames.items())),
        np.radians(tr["fw_forward_deg"]) if "fw_forward_deg" in tr else None,
        next((m["t"] for m in res.summary.get("firmware", {}).get("modes", [])
              if m["mode"] != "calibrating"), 0.0),
        _braking_rows(np.asarray(tr["t"]), tr.get("fw_mode")),
    )  # fmt: skip


def _braking_rows(t_s: np.ndarray, fw_mode: Any) -> np.ndarray | None:
    """Rows (bool per trace row) within a failsafe stop or FAILSAFE_SETTLE_S after one."""
    if fw_mode is None:
        return None
    fs = np.asarray(fw_mode) == FAILSAFE_MODE
    out = fs.copy()
    last = -np.inf
    for k in range(len(t_s)):
        if fs[k]:
            last = t_s[k]
        elif t_s[k] - last <= FAILSAFE_SETTLE_S:
            out[k] = True
    return out


def _wrap(a: float) -> float:
    """An angle difference (rad) wrapped into [-pi, pi) (a tumbling rover's angles wrap)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def errors(
    filt: PendulumFilter | _FirmwareEcho, cap: Capture, start_s: float = EVAL_START_S
) -> tuple[np.ndarray, np.ndarray]:
    """(forward, lateral) errors (rad) of ``filt`` at every truth row from ``start_s`` (see the
    module docstring). A row without an estimate yet counts as an error of pi (180 deg: never
    hidden)."""
    ef: list[float] = []
    el: list[float] = []
    j, msgs = 0, cap.messages
    for k, t in enumerate(cap.t_s):
        while j < len(msgs) and msgs[j][0] <= t + 1e-9:
            filt.on_message(msgs[j][1])
            j += 1
        if t < start_s - 1e-9:
            continue
        e = filt.estimate(float(t))
        if e is None:
            ef.append(math.pi)
            el.append(math.pi)
            continue
        fwd, lat = (e.forward_rad, e.lateral_rad) if isinstance(e, PendulumEstimate) else e
        ef.append(_wrap(fwd - cap.forward_rad[k]))
        el.append(_wrap(lat - cap.lateral_rad[k]))
    return np.asarray(ef), np.asarray(el)


def _stats(ef: np.ndarray, el: np.ndarray, braking: np.ndarray | None = None) -> dict[str, float]:
    both = np.degrees(np.concatenate([ef, el]))
    f, lat = np.degrees(ef), np.degrees(el)
    calm = np.ones(len(ef), bool) if braking is None else ~braking
    calm_both = np.abs(np.concatenate([f[calm], lat[calm]]))
    return {
        # the max away from failsafe stops (the hardest braking the drivers allow swings the
        # pendulum past 50 deg: docs/firmware.md, "Stops")
        "max_deg_outside_failsafe": float(np.max(calm_both)) if calm_both.size else 0.0,
        "rms_deg": float(np.sqrt(np.mean(both**2))),
        "max_deg": float(np.max(np.abs(both))),
        "forward_rms_deg": float(np.sqrt(np.mean(f**2))),
        "forward_max_deg": float(np.max(np.abs(f))),
        "lateral_rms_deg": float(np.sqrt(np.mean(lat**2))),
        "lateral_max_deg": float(np.max(np.abs(lat))),
    }


def bench_estimator(
    scenario: Scenario | str = DEFAULT_SCENARIO,
    seeds: Iterable[int] = HELD_OUT_SEEDS,
    filters: dict[str, Callable[[], PendulumFilter]] | None = None,
    show_progress: bool = False,
) -> dict[str, Any]:
    """Run the scenario once per seed, every filter on the same messages; the report (see the
    module docstring; ``filters`` -> name -> rms_deg, max_deg and per-angle figures)."""
    base = load_scenario(scenario) if isinstance(scenario, str) else scenario
    filters = filters or FILTERS
    seeds = list(seeds)
    errs: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {n: [] for n in filters}
    errs["firmware_onboard"] = []
    braking: list[np.ndarray] = []
    frames: dict[str, int] = {}
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=base.duration * len(seeds), unit="sim s", file=sys.stderr, leave=False)
    for i, seed in enumerate(seeds):
        sc = dataclasses.replace(base, seed=seed)
        done = i * base.duration

        def tick(t: float, done: float = done) -> None:
            if bar is not None:
                bar.n = done + t
                bar.refresh()

        cap = capture(sc, tick)
        for k, v in cap.frames.items():
            frames[k] = frames.get(k, 0) + v
        for name, make in filters.items():
            errs[name].append(errors(make(), cap))
        errs["firmware_onboard"].append(errors(_FirmwareEcho(), cap))
        rows = cap.t_s >= EVAL_START_S - 1e-9
        braking.append(
            np.zeros(int(rows.sum()), bool) if cap.braking is None else cap.braking[rows]
        )
    if bar is not None:
        bar.close()
    brk = np.concatenate(braking)
    stats = {
        n: _stats(np.concatenate([a for a, _ in v]), np.concatenate([b for _, b in v]), brk)
        for n, v in errs.items()
    }
    onboard = stats.pop("firmware_onboard")
    per_stream_hz = 25.0
    expected = (base.duration - 0.0) * per_stream_hz * len(seeds)
    report: dict[str, Any] = {
        "scenario": base.name,
        "seeds": seeds,
        "tuning_seeds": list(TUNING_SEEDS),
        "eval_start_s": EVAL_START_S,
        "filters": stats,
        "firmware_onboard": onboard,
        "frames_received": frames,
        "imu_frames_lost_fraction": max(0.0, 1.0 - frames.get("SB_IMU_DIFFERENTIAL", 0) / expected),
        "failsafe_braking_s": float(brk.sum()) * float(np.median(np.diff(cap.t_s))),
        "targets": {
            "rms_deg": TARGET_RMS_DEG,
            "max_deg": TARGET_MAX_DEG,
            "rms_vs_best_baseline": TARGET_BASELINE_RATIO,
        },
    }
    report["checks"] = checks(stats)
    return report


def checks(stats: dict[str, dict[str, float]]) -> dict[str, Any]:
    """The Kalman filter against the three targets."""
    k = stats["kalman"]
    present = [b for b in BASELINES if b in stats]
    best = min((stats[b]["rms_deg"] for b in present), default=math.inf)
    ratio = k["rms_deg"] / best if best > 0 else math.inf
    out = {
        "rms_ok": k["rms_deg"] <= TARGET_RMS_DEG,
        "max_ok": k["max_deg"] <= TARGET_MAX_DEG,
        "best_baseline_rms_deg": best,
        "rms_ratio_to_best_baseline": ratio,
        "ratio_ok": ratio <= TARGET_BASELINE_RATIO,
    }
    out["pass"] = bool(out["rms_ok"] and out["max_ok"] and out["ratio_ok"])
    return out


def format_table(report: dict[str, Any]) -> str:
    """The human table: filter, RMS and max error (deg), target."""
    lines = [
        f"bench estimator: {report['scenario']}, held-out seeds {report['seeds']} "
        f"(tuned on {report['tuning_seeds']}), IMU frames lost "
        f"{100 * report['imu_frames_lost_fraction']:.1f} %",
        f"{'filter':<18}{'RMS deg':>9}{'max deg':>9}  target",
    ]
    c = report["checks"]
    for name, s in report["filters"].items():
        tgt = ""
        if name == "kalman":
            tgt = (
                f"RMS <= {TARGET_RMS_DEG} {'ok' if c['rms_ok'] else 'MISSED'}, "
                f"max <= {TARGET_MAX_DEG} {'ok' if c['max_ok'] else 'MISSED'}, "
                f"RMS / best baseline {c['rms_ratio_to_best_baseline']:.2f} <= "
                f"{TARGET_BASELINE_RATIO} {'ok' if c['ratio_ok'] else 'MISSED'}"
            )
        lines.append(f"{name:<18}{s['rms_deg']:>9.3f}{s['max_deg']:>9.3f}  {tgt}")
    o = report["firmware_onboard"]
    lines.append(f"{'(firmware, 10 Hz)':<18}{o['rms_deg']:>9.3f}{o['max_deg']:>9.3f}  reference")
    lines.append("PASS" if c["pass"] else "FAIL")
    return "\n".join(lines)


def cmd_bench_estimator(args: argparse.Namespace) -> int:
    """``spherebench bench estimator``; exit 1 when the Kalman filter misses a target, 2 on
    bad input."""
    if args.random is not None:
        if args.random < 1 or args.first_seed < 0:
            print("spherebench: error: --random N needs N >= 1, --first-seed >= 0", file=sys.stderr)
            return 2
        from spherebench.bench.estimator_random import bench_random, format_random

        report = bench_random(args.random, args.first_seed, args.terrain, args.workers, True)
        print(json.dumps(report, indent=2) if args.json else format_random(report))
        return 0 if report["checks"]["pass"] else 1
    seeds = [args.seed] if args.seed is not None else list(HELD_OUT_SEEDS)
    try:
        report = bench_estimator(args.scenario, seeds, show_progress=sys.stderr.isatty())
    except ValueError as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2) if args.json else format_table(report))
    return 0 if report["checks"]["pass"] else 1


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Register ``bench estimator`` under the ``bench`` subcommands."""
    p = bsub.add_parser("estimator", help="pendulum-angle filters against the twin's truth")
    p.add_argument(
        "--scenario", default=DEFAULT_SCENARIO, help="closed-loop scenario file or built-in name"
    )
    p.add_argument(
        "--seed", type=int, default=None, help=f"one seed (default: {list(HELD_OUT_SEEDS)})"
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--random", type=int, default=None, metavar="N",
        help="instead: N generated missions (sim/mission_random.py) from seed --first-seed on; "
        "worst, median and p95 per filter and for the firmware's own estimate",
    )  # fmt: skip
    p.add_argument(
        "--first-seed", type=int, default=1000,
        help="first mission seed of --random (default 1000: seeds >= 1000 are never tuned on)",
    )  # fmt: skip
    p.add_argument(
        "--terrain", default=None, choices=("flat", "slope", "ramp", "grid"),
        help="--random: one terrain for every mission (default: each seed picks one)",
    )  # fmt: skip
    p.add_argument(
        "--workers", type=int, default=2, help="--random: worker processes (1..2, default 2)"
    )
    p.set_defaults(func=cmd_bench_estimator)
