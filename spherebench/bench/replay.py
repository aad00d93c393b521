"""``spherebench bench replay``: how fast ``spherebench replay --fast`` plays a long mission.

    spherebench bench replay [--minutes M] [--log FILE.tlog] [--radio nrf24|ideal] [--repeats N]
                             [--baselines all|decode|none] [--json]

Issue 5's target: ``--fast`` processes a 60-minute mission in under 60 s, i.e. more than
TARGET_X times faster than real time. The mission log is made first (``--log`` takes one
instead): ``battery_mission_60min`` cut to M simulated minutes, recorded in lockstep as
``spherebench record-tlog`` records it, by default over the NRF24 radio model with LOSSY_RADIO's
losses, so the log has the gaps a real one has. Then the replay runs as the command itself
(``spherebench replay FILE --fast --save TMP.rrd --viewer none --json``, in this process: the
same parser, the same function, estimator, battery and Rerun saving to a temporary .rrd), and
same-run baselines on the same log say where the time goes: reading and indexing the log,
playing it through the replay endpoint and decoding the MAVLink frames with no station, and
the station with each part switched off in turn (no Rerun view, no pendulum estimator, no
battery estimator, none of them).

Exit 1 when the replay misses the target (for M minutes: it takes M s or more).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

TARGET_X = 60.0
"""Issue 5: 60 min of mission in under 60 s, so the replay must beat 60 x real time."""
MISSION_SCENARIO = "battery_mission_60min"
"""The built-in closed-loop mission cut to ``--minutes`` (60 min of a repeating 60-s mix)."""
LOSSY_RADIO = {"model": "nrf24", "loss": 0.05, "mean_burst": 2.0, "arc": 3}
"""The radio of a made log (``--radio nrf24``): 5 % of air packets lost in bursts of 2, 3
retries, so about 1 % of downlink packets never arrive (the default 15 retries lose none)."""
ABLATIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("no Rerun view", ("view",)),
    ("no pendulum estimator", ("pendulum",)),
    ("no battery estimator", ("battery",)),
    ("session + vehicle only", ("view", "pendulum", "battery")),
)
"""Station runs with these parts switched off (StationParts field names)."""
BASELINES = ("all", "decode", "none")


class BenchReplayError(ValueError):
    """A bad value or log for ``bench replay`` (one line naming the problem and the fix)."""


def mission_scenario(minutes: float, radio: str = "nrf24") -> Any:
    """MISSION_SCENARIO cut to ``minutes`` of simulated time over ``radio`` ("nrf24":
    LOSSY_RADIO, "ideal": a lossless pipe); a sim.scenario.Scenario."""
    from sim.scenario import load_scenario

    if not (minutes > 0 and minutes <= 60):
        raise BenchReplayError(f"--minutes must be > 0 and <= 60, got {minutes}")
    if radio not in ("nrf24", "ideal"):
        raise BenchReplayError(f"--radio must be nrf24 or ideal, got {radio!r}")
    sc = load_scenario(MISSION_SCENARIO)
    link = (
        replace(sc.radio, **LOSSY_RADIO) if radio == "nrf24" else replace(sc.radio, model="ideal")
    )
    return replace(sc, duration=60.0 * minutes, radio=link)


def make_mission_log(path: Path, minutes: float, radio: str = "nrf24") -> dict[str, Any]:
    """Record ``mission_scenario(minutes, radio)`` to the mission log ``path`` (+ sidecar);
    what record-tlog reports, plus ``wall_s`` (s) and the radio used."""
    from spherebench.commands.record_tlog import record_tlog_file

    sc = mission_scenario(minutes, radio)
    t0 = time.perf_counter()
    report = record_tlog_file(sc, path)
    link = report["link"].get("radio") or {}
    return {
        "path": str(path),
        "radio": dict(LOSSY_RADIO) if radio == "nrf24" else {"model": "ideal"},
        "sim_seconds": report["sim_seconds"],
        "records": report["records"],
        "bytes": report["bytes"],
        "downlink_packets_lost": (link.get("down") or {}).get("lost"),
        "wall_s": time.perf_counter() - t0,
    }


def log_downlink(path: Path) -> dict[str, Any]:
    """What the log holds, counted straight from its records (protocol.tlog, not the replay
    endpoint): records, downlink frames (every sender but the ground station), their span in
    s, and the sequence gaps of the rover's frames (frames lost on the way to the ground)."""
    from protocol.codec import GCS_SYSTEM_ID
    from protocol.tlog import read_tlog

    try:
        records, stats = read_tlog(path.read_bytes())
    except OSError as exc:
        raise BenchReplayError(
            f"{path}: cannot read ({exc.strerror or exc}) - give a .tlog, or leave --log out "
            "to make one"
        ) from None
    down = [r for r in records if r.sysid != GCS_SYSTEM_ID]
    # sequence numbers count per sender (system, component); a step back of more than 64 is
    # a repeat, not 192+ lost frames (the ground session's own rule)
    lost = 0
    last: dict[tuple[int, int], int] = {}
    for r in down:
        f = r.frame
        v1 = f[0] == 0xFE
        key, seq = (f[3], f[4]) if v1 else (f[5], f[6]), f[2] if v1 else f[4]
        if key in last:
            gap = (seq - last[key] - 1) % 256
            lost += gap if gap < 192 else 0
        last[key] = seq
    return {
        "records": len(records),
        "downlink_frames": len(down),
        "span_s": (down[-1].t_us - down[0].t_us) * 1e-6 if down else 0.0,
        "sequence_gaps": lost,
        "problem": stats.problem,
    }


def _stage(name: str, wall_s: float, frames: int, length_s: float) -> dict[str, Any]:
    return {
        "name": name,
        "wall_s": wall_s,
        "frames": frames,
        "frames_per_s": frames / wall_s if wall_s > 0 else None,
        "x_realtime": length_s / wall_s if wall_s > 0 else None,
    }


def time_read(path: Path) -> dict[str, Any]:
    """Read and index the log as the replay endpoint opens it (spherebench.commands.replay
    open_replay); wall s, frames indexed, recorded length s."""
    from spherebench.commands.replay import open_replay

    t0 = time.perf_counter()
    ep = open_replay(path, 1.0, 0.0, clock=lambda: 0.0)
    wall = time.perf_counter() - t0
    st = ep.status()
    ep.close()
    return _stage("read + index the log", wall, st["frames"], st["length_s"])


def time_decode(path: Path) -> dict[str, Any]:
    """Play the log through the replay endpoint on a virtual clock, as ``replay --fast``
    does, and decode the frames with a bare MavCodec: no ground station at all."""
    from protocol.codec import MavCodec
    from spherebench.commands.replay import FAST_STEP_S, open_replay

    t0 = time.perf_counter()
    clock = [0.0]
    ep = open_replay(path, 1.0, 0.0, clock=lambda: clock[0])
    length = ep.status()["length_s"]
    codec, frames = MavCodec(), 0
    while not ep.finished:
        clock[0] += FAST_STEP_S
        data = ep.poll()
        if data:
            frames += len(codec.feed(data))
    ep.close()
    return _stage("endpoint + MAVLink decode, no station", time.perf_counter() - t0, frames, length)


def time_station(path: Path, off: tuple[str, ...], rrd: Path, name: str) -> dict[str, Any]:
    """The replay as ``spherebench replay --fast --save rrd --viewer none`` builds it, with
    the StationParts named in ``off`` switched off; wall s from opening the station to the
    closed .rrd, frames the station took."""
    from spherebench.commands.gcs import close_station, open_station
    from spherebench.commands.replay import Replay, replay_into

    t0 = time.perf_counter()
    replay = Replay(path, fast=True)  # as cmd_replay: the log is opened before the view
    args = argparse.Namespace(viewer="none", save=str(rrd), mavlink_out=None)
    with contextlib.redirect_stderr(io.StringIO()):
        station = open_station(args, "replay", time.time(), with_session=True)
        for part in off:
            obj = getattr(station.parts, part)
            if obj is not None and hasattr(obj, "close"):
                obj.close()
            setattr(station.parts, part, None)
        try:
            status = replay_into(station, replay, threading.Event(), None)
        finally:
            close_station(station)
    wall = time.perf_counter() - t0
    return {**_stage(name, wall, station.frames_down, status["length_s"]), "off": list(off)}


def time_command(path: Path, rrd: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``spherebench replay PATH --fast --save rrd --viewer none --json`` in this process
    (the command's own parser and function); its stage (wall s around the command) and
    summary. BenchReplayError with the command's own line when it fails."""
    from spherebench.commands import replay as replay_command

    parser = argparse.ArgumentParser(prog="spherebench")
    replay_command.add_parsers(parser.add_subparsers(dest="command", required=True))
    argv = ["replay", str(path), "--fast", "--save", str(rrd), "--viewer", "none", "--json"]
    args = parser.parse_args(argv)
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = args.func(args)
    wall = time.perf_counter() - t0
    if code != 0:
        lines = err.getvalue().strip().splitlines() or [f"spherebench replay exited {code}"]
        raise BenchReplayError(lines[-1])
    summary = json.loads(out.getvalue())
    rep = summary["replay"]
    stage = _stage("spherebench replay --fast (all parts)", wall, rep["played_frames"],
                   rep["length_s"])  # fmt: skip
    return stage, summary


def _shorter(a: dict[str, Any] | None, b: dict[str, Any]) -> dict[str, Any]:
    return b if a is None or b["wall_s"] < a["wall_s"] else a


def bench_replay(
    minutes: float = 60.0,
    log: str | Path | None = None,
    radio: str = "nrf24",
    baselines: str = "all",
    workdir: str | Path | None = None,
    repeats: int = 1,
) -> dict[str, Any]:
    """Make (or take ``log``) a mission log of ``minutes`` simulated minutes, replay it as
    ``spherebench replay --fast`` does, and time the baselines (``baselines``: "all", "decode"
    (read + decode only) or "none"). Temporary files (log, .rrd) go in ``workdir`` (default: a
    temporary folder, removed after). Each stage runs ``repeats`` times in turn and its
    shortest run is kept (the machine is shared: the least disturbed run is the closest to the
    cost). The report: the log, each stage (wall s, frames, frames/s, x real time), each
    baseline's share of the replay's time, each part's cost, the target and whether it is
    met."""
    if baselines not in BASELINES:
        raise BenchReplayError(
            f"--baselines must be one of {', '.join(BASELINES)}, got {baselines!r}"
        )
    if repeats < 1:
        raise BenchReplayError(f"--repeats must be >= 1, got {repeats}")
    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="bench-replay-"))
        work = Path(workdir)
        made = None
        if log is None:
            mission_scenario(minutes, radio)  # a bad value is refused before the long part
            path = work / "mission.tlog"
            made = make_mission_log(path, minutes, radio)
        else:
            path = Path(log)
        counted = log_downlink(path)
        runs: list[Callable[[], dict[str, Any]]] = []
        if baselines in ("all", "decode"):
            runs += [lambda: time_read(path), lambda: time_decode(path)]
        if baselines == "all":
            for i, (name, off) in enumerate(ABLATIONS):
                rrd = work / f"ablation{i}.rrd"
                runs.append(lambda off=off, rrd=rrd, name=name: time_station(path, off, rrd, name))
        best: list[dict[str, Any] | None] = [None] * (len(runs) + 1)
        summary: dict[str, Any] = {}
        for _ in range(repeats):
            stage, summary = time_command(path, work / "replay.rrd")
            best[0] = _shorter(best[0], stage)
            for k, run in enumerate(runs, 1):
                best[k] = _shorter(best[k], run())
        full, stages = best[0], best[1:]
    for s in stages:
        s["share_of_replay"] = s["wall_s"] / full["wall_s"]
    # what one part costs: the replay's time less the same replay without that part
    costs = {
        s["off"][0]: full["wall_s"] - s["wall_s"] for s in stages if len(s.get("off", ())) == 1
    }
    length = summary["replay"]["length_s"]
    budget = length / TARGET_X
    return {
        "log": {
            **counted,
            "path": None if made else str(path),
            "length_s": length,
            "made": made,
        },
        "repeats": repeats,
        "replay": full,
        "baselines": stages,
        "part_cost_s": costs,
        "outputs": {
            "frames_down": summary["frames"]["down"],
            "battery": summary["battery"],
            "mode": summary["mode"],
            "distance_m": summary["distance_m"],
            "link": summary["link"],
            "failed_parts": summary["failed_parts"],
        },
        "target": {
            "x_realtime": TARGET_X,
            "budget_s": budget,
            "met": full["wall_s"] < budget,
        },
    }


def format_bench_replay(r: dict[str, Any]) -> list[str]:
    """The report as lines for a person."""
    lg, full, tg = r["log"], r["replay"], r["target"]
    made = lg["made"]
    if made:
        radio = made["radio"]
        src = f"made in {made['wall_s']:.1f} s, radio " + (
            f"nrf24 (loss {radio['loss']:g}, bursts {radio['mean_burst']:g}, arc {radio['arc']})"
            if radio["model"] == "nrf24"
            else "ideal"
        )
    else:
        src = lg["path"]
    lines = [
        f"mission log: {lg['length_s'] / 60:.1f} min ({lg['length_s']:.1f} s), "
        f"{lg['records']} records, {lg['downlink_frames']} downlink frames, "
        f"{lg['sequence_gaps']} rover frames missing; {src}",
        f"replay --fast: {full['wall_s']:.2f} s wall, {full['x_realtime']:.0f}x real time, "
        f"{full['frames_per_s']:.0f} frames/s ({full['frames']} frames); target "
        f"< {tg['budget_s']:.1f} s ({tg['x_realtime']:g}x): {'met' if tg['met'] else 'MISSED'}",
    ]
    if r["baselines"]:
        lines.append("  same log, same run:")
        for s in r["baselines"]:
            lines.append(
                f"  {s['name']:40s} {s['wall_s']:7.2f} s  {100 * s['share_of_replay']:5.1f} % "
                f"of the replay  {s['x_realtime']:6.0f}x  {s['frames_per_s']:8.0f} frames/s"
            )
    if r["part_cost_s"]:
        lines.append(
            "  cost of each part (replay less replay without it): "
            + ", ".join(f"{k} {v:.2f} s" for k, v in r["part_cost_s"].items())
        )
    o = r["outputs"]
    bat = o["battery"] or {}
    soc = bat.get("soc_pct")
    lines.append(
        f"  outputs: {o['frames_down']} frames, mode {o['mode']}, "
        f"{o['distance_m']:.0f} m dead-reckoned, battery SoC "
        + ("n/a" if soc is None else f"{soc:.1f} %")
        + (f", failed parts {o['failed_parts']}" if o["failed_parts"] else "")
    )
    return lines


def cmd_bench_replay(args: argparse.Namespace) -> int:
    """``spherebench bench replay``: exit 0 when the target is met, 1 when missed, 2 on a bad
    value or log (one line)."""
    import sys

    from bridge.endpoint import EndpointError
    from spherebench.output import emit

    try:
        report = bench_replay(
            args.minutes, args.log, args.radio, args.baselines, repeats=args.repeats
        )
    except (BenchReplayError, EndpointError, OSError) as exc:
        print(f"spherebench bench replay: {exc}", file=sys.stderr)
        return 2
    emit(report, args.json, format_bench_replay(report), drop=())
    return 0 if report["target"]["met"] else 1


def add_parsers(bsub: Any) -> None:
    """The ``replay`` benchmark, added to ``spherebench bench``'s subparsers."""
    p = bsub.add_parser("replay", help="replay --fast of a long mission against real time")
    p.add_argument("--minutes", type=float, default=60.0, help="mission length (default 60)")
    p.add_argument("--log", metavar="FILE.tlog", help="replay this log instead of making one")
    p.add_argument(
        "--radio", choices=("nrf24", "ideal"), default="nrf24",
        help="radio of the made log (default nrf24, lossy)",
    )  # fmt: skip
    p.add_argument(
        "--baselines", choices=BASELINES, default="all",
        help="all: read, decode and the station without each part; decode: read and decode",
    )  # fmt: skip
    p.add_argument("--repeats", type=int, default=1, help="runs per stage, shortest kept")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_bench_replay)
