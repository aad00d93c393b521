"""``replay:FILE.tlog[@SPEED]``: a recorded mission stands in for the rover.

The log (protocol.tlog: 8-byte big-endian µs timestamp + one MAVLink frame per record) is read
once at ``open``; ``poll`` hands out the frames whose time has come on the endpoint's own clock
(injectable, monotonic seconds), at SPEED x the recorded pace. What the ground station sends
goes nowhere (counted). At the end the replay loops (the default) or stops; ``status`` says
which, and which pass it is on.

Frames the ground station itself sent (system id 255, the GCS convention: QGroundControl and
MAVProxy log both directions) are not played back to it. A damaged log is reported in one line
(``status()["problem"]``, also logged as a warning) and its good records still play. A time
step backwards in the log plays at once; a gap longer than MAX_GAP_S (a paused recording, or a
damaged timestamp) is shortened to one GAP_AFTER_S, so the replay never stalls for hours.

Seeking (``from_s``) is by time: the index holds each frame's recorded offset, and the first
frame played is found by bisection on it, never by a byte offset into the file.
"""

from __future__ import annotations

import bisect
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bridge.endpoint import Endpoint, EndpointContext, EndpointError, EndpointSpec
from protocol.codec import GCS_SYSTEM_ID
from protocol.tlog import TlogRecord, read_tlog

log = logging.getLogger(__name__)

ALIVE_S = 1.0
"""The replay counts as alive while a frame came out within this (replay clock), s."""
MAX_GAP_S = 10.0
"""Longest recorded gap kept as it is, s (recorded time)."""
GAP_AFTER_S = 1.0
"""What a longer gap, or the loop back to the start, becomes, s (recorded time)."""


class ReplayEndpoint(Endpoint):
    """Plays a .tlog at SPEED x recorded time."""

    calls_wakeup = False  # the core polls it on its own period

    def __init__(
        self,
        spec: EndpointSpec,
        context: EndpointContext,
        *,
        clock: Callable[[], float] = time.monotonic,
        loop: bool = True,
        skip_system_id: int | None = GCS_SYSTEM_ID,
        from_s: float = 0.0,
    ) -> None:
        """``clock``: seconds, monotonic (paces the replay); ``loop``: start again at the end
        (else stop); ``skip_system_id``: frames of this sender are not played (None: all);
        ``from_s``: start this many recorded seconds into the log (after the first frame)."""
        super().__init__(spec, context)
        self.path = Path(str(spec.args["path"]))
        self.speed = float(spec.args.get("speed", 1.0))
        if not self.speed > 0:
            raise ValueError(f"replay speed must be > 0, got {self.speed}")
        self.loop = loop
        if not from_s >= 0:
            raise ValueError(f"replay start must be >= 0 s, got {from_s}")
        self.from_us = round(from_s * 1e6)
        self._clock = clock
        self._skip = skip_system_id
        self._times: list[int] = []  # recorded offset of each frame, µs (gaps capped)
        self._frames: list[bytes] = []
        self._pass_us = 0  # recorded length of one pass (+ the gap before the next), µs
        self._start: float | None = None
        self._next = 0  # index of the next frame to play
        self._pass = 0  # passes completed
        self._last_out: float | None = None
        self.problem: str | None = None
        self.records = 0
        self.skipped_gcs = 0
        self.gaps_shortened = 0
        self.played = 0
        self.ignored_sends = 0
        self.ignored_bytes = 0
        self._open = False

    def open(self) -> None:
        """Read and index the log; EndpointError (one line) when there is nothing to play."""
        try:
            data = self.path.read_bytes()
        except OSError as exc:
            raise EndpointError(
                f"replay:{self.path}: cannot read ({exc.strerror or exc}) - give a .tlog "
                "(spherebench record-tlog --scenario NAME --out FILE.tlog makes one)"
            ) from None
        records, stats = read_tlog(data)
        self.records = len(records)
        if stats.problem:
            self.problem = f"replay:{self.path}: {stats.problem}"
            log.warning("%s", self.problem)
        self._index(records)
        if not self._frames:
            raise EndpointError(
                f"replay:{self.path}: no MAVLink records to play "
                f"({len(data)} bytes{'; ' + stats.problem if stats.problem else ''})"
            )
        if self.from_us > self._times[-1]:
            raise EndpointError(
                f"replay:{self.path}: cannot start at {self.from_us * 1e-6:.1f} s, the log is "
                f"{self._times[-1] * 1e-6:.1f} s long - give a smaller --from"
            )
        self._start = self._clock()
        self._next = bisect.bisect_left(self._times, self.from_us)
        self._pass = 0
        self._last_out = self._start
        self._open = True

    def _index(self, records: list[TlogRecord]) -> None:
        """Offsets in integer µs from the first frame (exact, however long the log)."""
        t_prev: int | None = None
        offset = 0
        for rec in records:
            if self._skip is not None and rec.sysid == self._skip:
                self.skipped_gcs += 1
                continue
            if t_prev is not None:
                step = max(0, rec.t_us - t_prev)
                if step > MAX_GAP_S * 1e6:
                    step = round(GAP_AFTER_S * 1e6)
                    self.gaps_shortened += 1
                offset += step
            t_prev = rec.t_us
            self._times.append(offset)
            self._frames.append(rec.frame)
        if self._times:
            n = len(self._times)
            mean_step = self._times[-1] / (n - 1) if n > 1 else GAP_AFTER_S * 1e6
            self._pass_us = self._times[-1] + round(min(GAP_AFTER_S * 1e6, max(mean_step, 1e3)))

    def send(self, data: bytes) -> None:
        """A recording cannot listen: counted and dropped."""
        self.ignored_sends += 1
        self.ignored_bytes += len(data)

    def poll(self) -> bytes:
        """The frames due since the last poll, in recorded order."""
        if not self._open or self._start is None or self.finished:
            return b""
        elapsed_us = self.elapsed_s * 1e6 + 1e-3
        out = bytearray()
        n = len(self._frames)
        while True:
            t = self._pass * self._pass_us + self._times[self._next]
            if t > elapsed_us:
                break
            out += self._frames[self._next]
            self.played += 1
            self._next += 1
            if self._next == n:
                self._pass += 1
                self._next = 0
                if not self.loop:
                    break
        if out:
            self._last_out = self._clock()
        return bytes(out)

    @property
    def elapsed_s(self) -> float:
        """Recorded seconds since the log's first frame that the replay has reached (the
        passes before this one included), by its clock."""
        if self._start is None:
            return self.from_us * 1e-6
        return (self._clock() - self._start) * self.speed + self.from_us * 1e-6

    @property
    def finished(self) -> bool:
        """A replay that does not loop has played its last frame."""
        return not self.loop and self._pass >= 1

    @property
    def state(self) -> str:
        """One of "closed", "playing", "looping" (on a later pass) or "ended"."""
        if not self._open:
            return "closed"
        if self.finished:
            return "ended"
        return "looping" if self._pass else "playing"

    def alive(self) -> bool:
        """Playing, and a frame came out within ALIVE_S (within ALIVE_S of recorded time when
        slower than 1x); a recorded silence longer than that reads as a dead peer."""
        if not self._open or self.finished or self._last_out is None:
            return False
        return self._clock() - self._last_out <= ALIVE_S / min(1.0, self.speed)

    def status(self) -> dict[str, Any]:
        """Where the replay is, and what it made of the log."""
        pos = None
        if self._open and self._frames and not self.finished:
            pos = self._times[self._next] * 1e-6
        return {
            "kind": "replay",
            "alive": self.alive(),
            "path": str(self.path),
            "speed": self.speed,
            "state": self.state,
            "loop": self.loop,
            "pass": self._pass + (0 if self.finished else 1),
            "position_s": pos,
            "length_s": self._times[-1] * 1e-6 if self._times else 0.0,
            "records": self.records,
            "frames": len(self._frames),
            "played": self.played,
            "skipped_gcs_frames": self.skipped_gcs,
            "gaps_shortened": self.gaps_shortened,
            "ignored_sends": self.ignored_sends,
            "ignored_bytes": self.ignored_bytes,
            "problem": self.problem,
        }

    def close(self) -> None:
        """Stop playing; idempotent."""
        self._open = False
