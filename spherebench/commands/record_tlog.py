"""``spherebench record-tlog``: a mission log of a closed-loop scenario, made in lockstep.

The scenario runs as ``spherebench sim`` runs it (the C firmware flies the twin; the scripted
ground station drives it over the modelled NRF24 link when the scenario has one), with the
ground station's end teed: every MAVLink frame the ground station sends and every one that
reaches it is written as a .tlog record stamped with the simulated time (from a fixed start,
so the same scenario gives the same file), through ``protocol.mission_log``: the sidecar
``FILE.tlog.json`` carries the scenario, its seed and the exact clock (``time_base`` "sim"),
so ``spherebench resim`` can fly the recorded commands again. The log is what a ground station
would have recorded, losses included, and what ``replay:FILE.tlog`` plays back.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec
from protocol.mission_log import (
    MissionLogError,
    MissionLogWriter,
    MissionMeta,
    sidecar_path,
)
from sim.runner import run_scenario
from sim.scenario import Scenario, ScenarioError
from sim.scenario_record import scenario_record
from sim.sil import GroundLink
from spherebench.provenance import software_versions

DEFAULT_START_UNIX_S = 1_767_225_600
"""Timestamp of simulated t = 0 in the log: 2026-01-01T00:00:00Z, s since the Unix epoch."""


class RecordSink(Protocol):
    """Where a TlogTee puts records (MissionLogWriter, protocol.tlog.TlogWriter)."""

    def write(self, t_us: int, frame: bytes) -> None:
        """One record: ``frame`` at ``t_us`` µs."""
        ...


class TlogTee:
    """A GroundLink that records what the ground station sends and what reaches it, then
    passes both on unchanged."""

    def __init__(self, inner: GroundLink, writer: RecordSink, start_us: int) -> None:
        self.inner = inner
        self.writer = writer
        self.start_us = start_us
        self.codec = MavCodec()
        self.up_codec = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.by_type: Counter[str] = Counter()
        self.up_by_type: Counter[str] = Counter()

    def to_rover(self, now: float) -> bytes:
        """What the ground station sends at ``now`` (s): one record per frame."""
        data = self.inner.to_rover(now)
        if data:
            t_us = self.start_us + round(now * 1e6)
            for msg in self.up_codec.feed(data):
                self.writer.write(t_us, bytes(msg.get_msgbuf()))
                self.up_by_type[msg.get_type()] += 1
        return data

    def from_rover(self, data: bytes, now: float) -> None:
        """Frames that reached the ground at ``now`` (s): one record each (valid frames only,
        as a ground station logs them), then handed on."""
        if data:
            t_us = self.start_us + round(now * 1e6)
            for msg in self.codec.feed(data):
                self.writer.write(t_us, bytes(msg.get_msgbuf()))
                self.by_type[msg.get_type()] += 1
        self.inner.from_rover(data, now)

    def summary(self) -> dict:
        """The inner link's summary."""
        return self.inner.summary()


def _check(scenario: Scenario, start_unix_s: float) -> None:
    if scenario.drive.mode != "closed-loop":
        raise ScenarioError(
            f"{scenario.name}: record-tlog needs a closed-loop scenario ([drive] mode = "
            f'"closed-loop"), this one is {scenario.drive.mode!r}'
        )
    if not (math.isfinite(start_unix_s) and start_unix_s >= 0):
        raise ScenarioError(f"--start-unix must be a time >= 0 s, got {start_unix_s}")


def record_tlog(
    scenario: Scenario, writer: RecordSink, start_unix_s: float = DEFAULT_START_UNIX_S
) -> dict[str, Any]:
    """Run a closed-loop ``scenario`` to its end, writing both directions of the ground's link
    to ``writer``; returns what was written (frames by type each way, sim seconds)."""
    _check(scenario, start_unix_s)
    start_us = round(start_unix_s * 1e6)
    tees: list[TlogTee] = []

    def tee(op: GroundLink) -> GroundLink:
        tees.append(TlogTee(op, writer, start_us))
        return tees[-1]

    result = run_scenario(scenario, wrap_operator=tee)
    return {
        "scenario": scenario.name,
        "sim_seconds": result.summary["sim_seconds"],
        "start_unix_s": start_unix_s,
        "frames_by_type": dict(sorted(tees[0].by_type.items())),
        "uplink_by_type": dict(sorted(tees[0].up_by_type.items())),
        "link": result.summary["link"],
    }


def record_tlog_file(
    scenario: Scenario,
    path: Path,
    start_unix_s: float = DEFAULT_START_UNIX_S,
    toml_path: Path | None = None,
) -> dict[str, Any]:
    """record_tlog into the mission log ``path`` (+ its sidecar, the scenario, seed and sim
    clock in it); nothing is left behind when the run fails."""
    _check(scenario, start_unix_s)
    start_us = round(start_unix_s * 1e6)
    meta = MissionMeta(
        rover="sil",
        endpoint="lockstep",
        started_unix=start_unix_s,
        scenario=scenario_record(scenario, toml_path),
        seed=scenario.seed,
        clock={"time_base": "sim", "t0_unix_us": start_us},
    )
    try:
        # durable=False: a lockstep log can be made again; written out every 0.5 s of sim
        # time all the same, fsynced once at close
        writer = MissionLogWriter(path, meta, durable=False, versions=software_versions())
    except MissionLogError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        report = record_tlog(scenario, writer, start_unix_s)
        side = writer.close()
    except BaseException:
        writer.abort()
        path.unlink(missing_ok=True)
        sidecar_path(path).unlink(missing_ok=True)
        raise
    return {
        **report,
        "records": writer.records,
        "bytes": writer.bytes_written,
        "frames": side["frames"],
        "path": str(path),
        "sidecar": str(sidecar_path(path)),
    }


def cmd_record_tlog(args: argparse.Namespace) -> int:
    """``spherebench record-tlog``: a closed-loop scenario's mission log (what the ground
    station sent and received) as a .tlog, in lockstep."""
    from sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    if args.duration is not None:
        if args.duration <= 0:
            raise ScenarioError(f"--duration must be > 0 s, got {args.duration}")
        sc = replace(sc, duration=args.duration)
    start = DEFAULT_START_UNIX_S if args.start_unix is None else args.start_unix
    report = record_tlog_file(sc, Path(args.out), start)
    types = ", ".join(f"{k} {v}" for k, v in report["frames_by_type"].items())
    print(
        f"wrote {report['path']}: {report['records']} records, {report['bytes']} bytes, "
        f"{report['sim_seconds']:.1f} s of {report['scenario']} ({types})"
    )
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``record-tlog`` to the top-level subparsers."""
    r = sub.add_parser(
        "record-tlog", help="record a closed-loop scenario's mission log (both ways) as .tlog"
    )
    r.add_argument("--scenario", required=True, help="scenario TOML file or built-in name")
    r.add_argument("--out", required=True, metavar="FILE.tlog", help="the log to write")
    r.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    r.add_argument(
        "--start-unix", type=float, help="timestamp of t = 0, s since 1970 (default 2026-01-01)"
    )
    r.set_defaults(func=cmd_record_tlog)
