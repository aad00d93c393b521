"""``spherebench resim``: a mission log's recorded commands flown again in the twin; and
``spherebench mission random``: a generated closed-loop scenario (sim/mission_random.py) as TOML.

spherebench resim FILE.tlog [--json] [--firmware-param NAME=VALUE ...] [--threshold NAME=RMS ...]
spherebench mission random --seed N [--terrain flat|slope|ramp|grid] [--duration S] > m.toml

Exit 0 when the new telemetry stays within the thresholds of the recorded one, 1 when it
departs (a regression check for firmware changes), 2 with one line for a bad log or argument.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from protocol.mission_log import MissionLog, MissionLogError
from sim.resim import SIGNALS, ResimError, format_resim, parse_overrides, resim


def cmd_resim(args: argparse.Namespace) -> int:
    """``spherebench resim``: re-fly FILE.tlog, report the departure; exit 1 when it departs."""
    from sim.firmware import PARAM_NAMES, FirmwareError
    from sim.runner import SimulationError
    from sim.scenario import ScenarioError
    from spherebench.output import emit

    try:
        params = parse_overrides(
            args.firmware_param,
            "--firmware-param",
            PARAM_NAMES,
            "see sim/firmware.py",
        )
        limits = parse_overrides(args.threshold, "--threshold", SIGNALS)
        bad = [k for k, v in limits.items() if v < 0]
        if bad:
            raise ResimError(f"--threshold {bad[0]}: must be >= 0")
        report: dict[str, Any] = resim(MissionLog.open(Path(args.log)), params, limits)
    except (MissionLogError, ResimError, ScenarioError, FirmwareError) as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"spherebench: simulation failed: {exc}", file=sys.stderr)
        return 1
    emit(report, args.json, format_resim(report), drop=())
    return 0 if report["ok"] else 1


def cmd_mission_random(args: argparse.Namespace) -> int:
    """``spherebench mission random``: print a generated mission's TOML on stdout (load it with
    ``spherebench sim FILE``); exit 2 with one line for a bad seed or duration."""
    from sim.mission_random import mission_toml, random_mission

    try:
        mission = random_mission(args.seed, args.terrain, args.duration)
    except ValueError as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(mission_toml(mission))
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``resim`` and ``mission random`` on the ``spherebench`` subcommand parser."""
    from sim.mission_random import DURATION_S, TERRAIN_KINDS

    m = sub.add_parser("mission", help="mission tools")
    msub = m.add_subparsers(dest="mission", required=True)
    mr = msub.add_parser(
        "random", help="a random closed-loop mission (slopes, speeds, reversals, turns, stops)"
    )
    mr.add_argument("--seed", type=int, required=True, help="mission seed (>= 0)")
    mr.add_argument(
        "--terrain", choices=TERRAIN_KINDS, default=None, help="terrain (default: from the seed)"
    )
    mr.add_argument(
        "--duration",
        type=float,
        default=DURATION_S,
        help=f"mission length, s (default {DURATION_S:g})",
    )
    mr.set_defaults(func=cmd_mission_random)
    r = sub.add_parser(
        "resim", help="re-fly a mission log's recorded commands in the twin, report the departure"
    )
    r.add_argument("log", metavar="FILE.tlog", help="mission log (with its FILE.tlog.json)")
    r.add_argument("--json", action="store_true", help="print the report as JSON")
    r.add_argument(
        "--firmware-param", action="append", default=[], metavar="NAME=VALUE",
        help="override a firmware parameter (sim/firmware.py PARAM_NAMES), repeatable",
    )  # fmt: skip
    r.add_argument(
        "--threshold", action="append", default=[], metavar="SIGNAL=RMS",
        help=f"RMS departure allowed for a signal ({', '.join(SIGNALS)}), repeatable",
    )  # fmt: skip
    r.set_defaults(func=cmd_resim)


def bench_writer(n_frames: int = 720_000) -> list[str]:
    """The mission-log writer's cost against a bare protocol.tlog.TlogWriter on a buffered
    file, same frames (the golden log's, repeated) stamped 5 ms apart (200 frames/s), same
    run; lines of frames/s and the ratio. 720 000 frames = 60 min of a live mission."""
    import tempfile
    import time

    from protocol.mission_log import MissionLogWriter, MissionMeta
    from protocol.tlog import TlogWriter, read_tlog
    from spherebench.provenance import software_versions

    golden = Path(__file__).resolve().parents[2] / "tests" / "data" / "demo_4s.tlog"
    frames = [r.frame for r in read_tlog(golden.read_bytes())[0]]
    t0_us = 1_767_225_600_000_000
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        with open(Path(tmp) / "base.tlog", "wb") as f:
            w = TlogWriter(f)
            for i in range(n_frames):
                w.write(t0_us + i * 5000, frames[i % len(frames)])
        base = time.perf_counter() - start
        lines = [
            f"{n_frames} frames ({n_frames / 12_000:.0f} min at 200/s): bare TlogWriter "
            f"{base:.2f} s ({n_frames / base:,.0f} frames/s)"
        ]
        for durable in (False, True):
            meta = MissionMeta("bench", "bench", 0.0)
            start = time.perf_counter()
            with MissionLogWriter(
                Path(tmp) / f"m{durable}.tlog", meta, durable=durable, versions=software_versions()
            ) as m:
                for i in range(n_frames):
                    m.write(t0_us + i * 5000, frames[i % len(frames)])
            s = time.perf_counter() - start
            lines.append(
                f"  MissionLogWriter durable={durable}: {s:.2f} s ({n_frames / s:,.0f} frames/s, "
                f"{m.flushes} flushes), {s / base:.2f}x the bare writer"
            )
    return lines


def record_live(out: Path, seconds: float = 26.0, rover: str = "resim-live") -> dict[str, Any]:
    """A live mission for resim to measure against: ``spherebench twin`` (demo, paced at 1x)
    and ``spherebench bridge`` as processes on loopback Zenoh, and here a ground station on
    the wall clock (the demo's scripted operator) publishing on gcs/tx and recording both
    ways with MissionLogWriter, as a live ground station does; returns the final sidecar."""
    import subprocess
    import threading
    import time

    from bus.session import Keys, ZenohOptions, free_loopback_ports, open_session
    from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec
    from protocol.mission_log import MissionLogWriter, MissionMeta
    from sim.firmware import default_params, steer_full_scale
    from sim.scenario import Schedule, load_scenario
    from sim.scenario_record import scenario_record
    from sim.sil import ScriptedOperator
    from spherebench.provenance import software_versions

    sc = load_scenario("demo")
    twin_port, bridge_port = free_loopback_ports(2)
    cli = [sys.executable, "-m", "spherebench.cli"]
    procs = [
        subprocess.Popen([*cli, "twin", "--rover", rover, "--scenario", "demo", "--listen",
                          f"tcp/127.0.0.1:{twin_port}"]),
        subprocess.Popen([*cli, "bridge", "--rover", rover, "--endpoint", "twin", "--listen",
                          f"tcp/127.0.0.1:{bridge_port}", "--connect",
                          f"tcp/127.0.0.1:{twin_port}"]),
    ]  # fmt: skip
    session = open_session(ZenohOptions(connect=(f"tcp/127.0.0.1:{bridge_port}",)))
    keys = Keys(rover)
    meta = MissionMeta(rover, "twin", time.time(), scenario_record(sc), sc.seed)
    writer = MissionLogWriter(out, meta, versions=software_versions())
    full_scale = steer_full_scale({**default_params(), **dict(sc.firmware.params)})
    op = ScriptedOperator(Schedule(sc.drive.reference), sc.drive.command_period, full_scale, 1)
    lock = threading.Lock()
    down, up = MavCodec(), MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    t0 = time.monotonic()

    def on_rx(sample: Any) -> None:
        data = sample.payload.to_bytes()
        with lock:
            now_us = time.time_ns() // 1000
            for msg in down.feed(data):
                writer.write(now_us, bytes(msg.get_msgbuf()))
            op.from_rover(data, time.monotonic() - t0)

    sub = session.declare_subscriber(keys.gcs_rx, on_rx)
    pub = session.declare_publisher(keys.gcs_tx)
    try:
        while time.monotonic() - t0 < seconds:
            with lock:
                data = op.to_rover(time.monotonic() - t0)
                now_us = time.time_ns() // 1000
                for msg in up.feed(data):
                    writer.write(now_us, bytes(msg.get_msgbuf()))
                writer.maybe_flush(now_us)
            if data:
                pub.put(data)
            time.sleep(0.005)
    finally:
        sub.undeclare()
        pub.undeclare()
        with lock:
            side = writer.close()
        session.close()
        for p in procs:
            p.terminate()
            p.wait(10)
    return side


if __name__ == "__main__":
    # uv run python -m spherebench.commands.resim bench-writer [N]
    # uv run python -m spherebench.commands.resim record-live FILE.tlog [SECONDS]
    if sys.argv[1:2] == ["bench-writer"]:
        print("\n".join(bench_writer(*(int(a) for a in sys.argv[2:3]))))
    elif sys.argv[1:2] == ["record-live"] and len(sys.argv) in (3, 4):
        print(record_live(Path(sys.argv[2]), *(float(a) for a in sys.argv[3:4]))["frames"])
    else:
        sys.exit(
            "usage: python -m spherebench.commands.resim bench-writer [N] | record-live FILE [S]"
        )
