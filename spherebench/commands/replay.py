"""``spherebench replay``: a recorded mission through the ground station, as if live.

    spherebench replay FILE.tlog [--speed X] [--from S] [--fast] [--save FILE.rrd]
                    [--viewer ...] [--json]

The log is played by the bridge's replay endpoint (bridge.replay_endpoint: indexed by time,
seek by bisection, played once) and its frames go to a ``GroundStation`` exactly as the
bridge's gcs/rx would deliver them, so the estimators, the battery accounting and the Rerun
view run as they did live. The ground station's clock is the replay's recorded time, so link
timeouts and debounces behave as they did in the mission.

Paced: the endpoint's clock is the wall clock (x ``speed``). ``fast``: the clock is virtual
and moves FAST_STEP_S of recorded time per poll, as fast as the ground station keeps up.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bridge.endpoint import EndpointContext, parse_endpoint
from bridge.replay_endpoint import ReplayEndpoint
from groundstation.station import GroundStation
from spherebench.commands.gcs import (
    add_view_arguments,
    close_station,
    one_line_errors,
    open_station,
    report_summary,
)

FAST_STEP_S = 0.2
"""Recorded seconds handed over per poll in a fast replay (about 40 frames)."""
PACED_POLL_S = 0.02
"""Wall seconds between polls of a paced replay."""


class _VirtualClock:
    """Seconds that move only when told."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def open_replay(
    path: str | Path,
    speed: float = 1.0,
    from_s: float = 0.0,
    clock: Callable[[], float] = time.monotonic,
) -> ReplayEndpoint:
    """The replay endpoint of ``path`` opened at ``from_s`` recorded seconds, playing once at
    ``speed`` x on ``clock``; EndpointError / ValueError (one line) for a bad log or value."""
    spec = parse_endpoint(f"replay:{path}@{speed}")
    ep = ReplayEndpoint(spec, EndpointContext("replay"), clock=clock, loop=False, from_s=from_s)
    ep.open()
    return ep


class Replay:
    """A log opened for ``replay_into``: its replay endpoint and, for a fast replay, the
    virtual clock the endpoint runs on (None: the wall clock)."""

    def __init__(
        self, path: str | Path, speed: float = 1.0, from_s: float = 0.0, fast: bool = False
    ) -> None:
        """Open ``path`` (EndpointError / ValueError, one line, for a bad log or value)."""
        self.clock = _VirtualClock() if fast else None
        if self.clock is not None:
            self.endpoint = open_replay(path, 1.0, from_s, self.clock)
        else:
            self.endpoint = open_replay(path, speed, from_s)

    def close(self) -> None:
        """Close the endpoint (idempotent)."""
        self.endpoint.close()


def replay_into(
    station: GroundStation,
    replay: Replay,
    stop: threading.Event | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> dict:
    """Play ``replay`` into ``station`` until the log ends or ``stop`` is set (then close it);
    ``progress(pos_s, length_s)`` after each poll. Returns the endpoint's final status."""
    stop = stop or threading.Event()
    ep, vclock = replay.endpoint, replay.clock
    length = ep.status()["length_s"]
    try:
        while not ep.finished and not stop.is_set():
            if vclock is not None:
                vclock.t += FAST_STEP_S
            data = ep.poll()
            if data:
                station.on_downlink(data, ep.elapsed_s)
            if progress is not None:
                progress(min(ep.elapsed_s, length), length)
            if vclock is None:
                stop.wait(PACED_POLL_S)
        return ep.status()
    finally:
        replay.close()


def cmd_replay(args: argparse.Namespace) -> int:
    """``spherebench replay``: a mission log through the ground station as if live."""
    from spherebench.commands.zenoh_args import stop_on_signals

    path = Path(args.tlog)
    replay = Replay(path, args.speed, args.from_s, args.fast)  # a bad log: refused before the view
    if args.fast and args.viewer in ("auto", "web"):
        # --fast is over in moments: a web server would be gone before anyone opened it
        where = f"; open {args.save} with: rerun {args.save}" if args.save else ""
        print(f"replay: --fast: no live viewer (it would quit at once){where}", file=sys.stderr)
        args.viewer = "none"
    started = time.time()
    station = open_station(args, "replay", started, with_session=True)
    progress = _replay_progress(not args.json)
    stop = threading.Event()
    wall0 = time.monotonic()
    try:
        with stop_on_signals(stop):
            status = replay_into(station, replay, stop, progress.update)
    finally:
        progress.close()
        close_station(station)
    summary = station.summary()
    summary["replay"] = {
        "path": str(path),
        "played_frames": status["played"],
        "length_s": status["length_s"],
        "wall_s": time.monotonic() - wall0,
        "problem": status["problem"],
    }
    report_summary(summary, args.json)
    return 0


class _replay_progress:  # noqa: N801 - used like a function
    """A tqdm bar over the log's recorded seconds (stderr, only on a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.bar: Any = None
        self.enabled = enabled and sys.stderr.isatty()
        self.done = 0

    def update(self, pos_s: float, length_s: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=round(length_s), unit="log s", file=sys.stderr, leave=False)
        n = int(pos_s) - self.done
        if n > 0:
            self.bar.update(n)
            self.done += n

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``replay`` to the top-level subparsers."""
    from groundstation.mavlink_out import add_mavlink_out_argument

    r = sub.add_parser("replay", help="a mission log through the ground station, as live")
    r.add_argument("tlog", metavar="FILE.tlog", help="the mission log")
    r.add_argument("--speed", type=float, default=1.0, help="x recorded pace (default 1)")
    r.add_argument("--from", dest="from_s", type=float, default=0.0, help="start at S s")
    r.add_argument("--fast", action="store_true", help="as fast as possible, unpaced")
    add_view_arguments(r)
    add_mavlink_out_argument(r)
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.set_defaults(func=one_line_errors("replay", cmd_replay))
