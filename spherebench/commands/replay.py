"""A recorded mission through the ground station, as if live: ``spherebench replay``.

The log is played by the bridge's replay endpoint (bridge.replay_endpoint: indexed by time,
seek by bisection, played once) and its frames go to a ``GroundStation`` exactly as the
bridge's gcs/rx would deliver them, so the estimators, the battery accounting and the Rerun
view run as they did live. The ground station's clock is the replay's recorded time, so link
timeouts and debounces behave as they did in the mission.

Paced: the endpoint's clock is the wall clock (x ``speed``). ``fast``: the clock is virtual
and moves FAST_STEP_S of recorded time per poll, as fast as the ground station keeps up.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

from bridge.endpoint import EndpointContext, parse_endpoint
from bridge.replay_endpoint import ReplayEndpoint
from groundstation.station import GroundStation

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
