"""Pure figures of ``spherebench bench soak`` (spherebench/bench_soak.py): the frame ledger
that tells modelled radio loss from frames lost anywhere else, the stop after the link cut from
sampled truth and its closed-form bounds, and the memory growth after warm-up. Values in,
values out: no clock, no I/O.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.codec import split_frames
from protocol.nrf24 import Arrival

TARGET_SETTLE_S = 6.0
"""README target: 2 % settling of a 2.5 m/s speed step (the braking from cruise is one)."""


class FrameLedger:
    """Accounts for every rover frame between the rover's radio and the ground station.

    ``sent`` takes what the rover wrote (and where the link put it in its byte stream, or None
    when the write was dropped whole); ``arrived`` the link's arrivals (offsets into that
    stream); ``received`` the frames the ground decoded from those arrivals. A frame is lost to
    the model when its write was dropped or any of its bytes fell in a packet the link never
    delivered (MAX_RT); a frame delivered whole must be decoded from the same arrivals, byte
    for byte. Memory stays bounded: each batch is settled when the next one comes."""

    def __init__(self) -> None:
        self.frames_sent = 0
        self.lost_dropped_write = 0
        self.lost_max_rt = 0
        self.delivered_whole = 0
        self.frames_received = 0
        self.unmodelled = 0
        self.phantom = 0
        self._pending: deque[list[Any]] = deque()  # [start, end, frame, damaged]
        self._covered = 0  # stream offset up to which every byte arrived, or a gap was seen
        self._expected: Counter[bytes] = Counter()  # this batch's, until settled
        self._received: Counter[bytes] = Counter()

    def sent(self, data: bytes, offset: int | None) -> None:
        """The rover wrote ``data`` into the link at stream ``offset`` (None: dropped)."""
        frames = split_frames(data)
        self.frames_sent += len(frames)
        if offset is None:
            self.lost_dropped_write += len(frames)
            return
        for f in frames:
            self._pending.append([offset, offset + len(f), f, False])
            offset += len(f)

    def arrived(self, arrivals: Sequence[Arrival]) -> None:
        """Packets the ground end received, in stream order (settles the previous batch)."""
        self.settle()
        for a in arrivals:
            if a.offset > self._covered:  # a gap: the packets in it never came
                for p in self._pending:
                    if p[0] >= a.offset:
                        break
                    if p[1] > self._covered:
                        p[3] = True
            self._covered = max(self._covered, a.offset + len(a.data))
            while self._pending and self._pending[0][1] <= self._covered:
                _, _, frame, damaged = self._pending.popleft()
                if damaged:
                    self.lost_max_rt += 1
                else:
                    self.delivered_whole += 1
                    self._expected[frame] += 1

    def received(self, frames: Sequence[bytes]) -> None:
        """Frames the ground station decoded from the last arrivals."""
        self.frames_received += len(frames)
        self._received.update(frames)

    def settle(self) -> None:
        """Compare the batch's whole deliveries with its decoded frames, then forget both."""
        if self._expected or self._received:
            self.unmodelled += sum((self._expected - self._received).values())
            self.phantom += sum((self._received - self._expected).values())
            self._expected.clear()
            self._received.clear()

    def summary(self) -> dict[str, int]:
        """Counts; ``unmodelled`` = delivered whole but not decoded (must be 0),
        ``phantom`` = decoded but not delivered whole (must be 0)."""
        self.settle()
        return {
            "sent": self.frames_sent,
            "lost_to_modelled_radio": self.lost_dropped_write + self.lost_max_rt,
            "lost_dropped_write": self.lost_dropped_write,
            "lost_max_rt": self.lost_max_rt,
            "in_flight_at_end": len(self._pending),
            "delivered_whole": self.delivered_whole,
            "received": self.frames_received,
            "unmodelled": self.unmodelled,
            "phantom": self.phantom,
        }


@dataclass(frozen=True)
class StopFigures:
    """How the rover stopped after its link was cut at ``t_cut`` (s): times from the cut (s,
    None when it did not happen), path length from the cut to still (m)."""

    t_cut: float
    speed_at_cut: float
    failsafe_s: float | None
    still_s: float | None
    disarmed_s: float | None
    distance_m: float


def stop_after_cut(
    t: np.ndarray,
    speed: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    mode: np.ndarray,
    t_cut: float,
    still_mps: float,
) -> StopFigures:
    """Stop figures from sampled truth: ``speed`` (m/s), ``x``, ``y`` (m), firmware ``mode``
    (sim.firmware.MODES index) at times ``t`` (s). Still: |speed| < ``still_mps`` from then on."""
    after = t >= t_cut
    k0 = int(np.argmax(after))

    def first(cond: np.ndarray) -> float | None:
        hit = np.flatnonzero(cond & after)
        return float(t[hit[0]] - t_cut) if hit.size else None

    moving = np.flatnonzero((np.abs(speed) >= still_mps) & after)
    k_still = int(moving[-1]) + 1 if moving.size else k0
    still = float(t[k_still] - t_cut) if k_still < len(t) else None
    k_end = min(k_still, len(t) - 1)
    path = float(np.sum(np.hypot(np.diff(x[k0 : k_end + 1]), np.diff(y[k0 : k_end + 1]))))
    return StopFigures(
        t_cut=t_cut,
        speed_at_cut=float(speed[k0]),
        failsafe_s=first(mode == 3),
        still_s=still,
        disarmed_s=first(mode == 1),
        distance_m=path,
    )


def stop_bounds(
    v0: float, params: dict[str, float], command_period_s: float, sample_s: float = 0.0
) -> dict[str, float]:
    """Closed-form bounds on the stop from ``v0`` (m/s) with the core's ``params``
    (sim.firmware.default_params names): the last command is at most one command period old at
    the cut, so failsafe comes in [timeout - period, timeout + tick]; the speed reference then
    slews down at most at ``accel_max_mps2``, so the path is at least the coasting plus
    v0^2 / (2 a_max); disarmed at most the failsafe, the README's 2 % settling target of a
    2.5 m/s step and ``still_time_s`` later. ``sample_s``: how late the samples may see a
    change (their period), added to the upper bounds."""
    timeout, tick = params["failsafe_timeout_s"], params["tick_s"]
    a_max = params["accel_max_mps2"]
    return {
        "failsafe_min_s": timeout - command_period_s,
        "failsafe_max_s": timeout + tick + sample_s,
        "distance_min_m": abs(v0) * (timeout - command_period_s) + v0 * v0 / (2.0 * a_max),
        "disarmed_max_s": timeout + 2 * tick + TARGET_SETTLE_S + params["still_time_s"] + sample_s,
    }


def memory_growth_pct(samples: Sequence[tuple[float, int]], warmup_s: float) -> float | None:
    """Growth of the resident set after warm-up, %: median of the last three samples against
    the median of the first three at t >= ``warmup_s``; ``samples`` are (t s, bytes)."""
    rss = [r for t, r in samples if t >= warmup_s]
    if len(rss) < 2:
        return None
    base, last = float(np.median(rss[:3])), float(np.median(rss[-3:]))
    return 100.0 * (last - base) / base
