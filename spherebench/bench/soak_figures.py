"""Pure figures of ``spherebench bench soak`` (spherebench/bench/soak.py): the frame ledger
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
"""docs/firmware.md target: 2 % settling of a 2.5 m/s speed step (braking from cruise is one)."""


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
    first_still_s: float | None  # the first instant |speed| < still after the cut
    first_still_m: float  # path from the cut to that instant, m
    still_s: float | None  # still from then on
    disarmed_s: float | None
    distance_m: float  # path from the cut to still from then on, m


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
    steps = np.hypot(np.diff(x), np.diff(y))

    def path_to(k: int) -> float:
        return float(np.sum(steps[k0 : min(k, len(t) - 1)]))

    slow = np.flatnonzero((np.abs(speed) < still_mps) & after)
    k_first = int(slow[0]) if slow.size else len(t)
    return StopFigures(
        t_cut=t_cut,
        speed_at_cut=float(speed[k0]),
        failsafe_s=first(mode == 3),
        first_still_s=float(t[k_first] - t_cut) if slow.size else None,
        first_still_m=path_to(k_first),
        still_s=still,
        disarmed_s=first(mode == 1),
        distance_m=path_to(k_still),
    )


ESCON_PEAK_A = 15.0
"""ESCON 50/5 peak current (4 s), A: what the drives could give at the most."""


def braking_limit_mps2(params: dict[str, float], rolling_mass_kg: float) -> float:
    """The hardest steady deceleration the drives could give, m/s^2, whatever the firmware's
    own limit: the joint torque that brakes the shell is at most the pendulum's weight torque
    m g l (held at 90 deg; more would swing it over) and at most both motors at the ESCON's
    15 A peak (2 k I), over the shell radius and the rolling mass (M + I_shell / R^2). At
    15 A the weight torque is the smaller, so this is the pendulum's limit."""
    torque = min(params["pendulum_weight_nm"], 2.0 * params["torque_per_amp"] * ESCON_PEAK_A)
    return torque / (params["shell_radius_m"] * rolling_mass_kg)


def stop_bounds(
    v0: float,
    params: dict[str, float],
    command_period_s: float,
    sample_s: float = 0.0,
    rolling_mass_kg: float | None = None,
) -> dict[str, float]:
    """Closed-form bounds on the stop from ``v0`` (m/s) with the core's ``params``
    (sim.firmware.default_params names): the last command is at most one command period old at
    the cut, so failsafe comes in [timeout - period, timeout + tick]; the speed reference then
    slews down at most at ``brake_decel_mps2``, so the path is at least the coasting plus
    v0^2 / (2 a_slew); disarmed at most the failsafe, docs/firmware.md's 2 % settling target of a
    2.5 m/s step and ``still_time_s`` later. With ``rolling_mass_kg`` also the physics' own
    bound, whatever the controller: braking at ``braking_limit_mps2`` from the earliest
    failsafe, time >= coasting + v0 / a and path >= coasting + v0^2 / (2 a). ``sample_s``:
    how late the samples may see a change (their period), added to the upper bounds."""
    timeout, tick = params["failsafe_timeout_s"], params["tick_s"]
    a_slew = params["brake_decel_mps2"]
    coast = timeout - command_period_s
    out = {
        "failsafe_min_s": coast,
        "failsafe_max_s": timeout + tick + sample_s,
        "distance_min_m": abs(v0) * coast + v0 * v0 / (2.0 * a_slew),
        "disarmed_max_s": timeout + 2 * tick + TARGET_SETTLE_S + params["still_time_s"] + sample_s,
    }
    if rolling_mass_kg is not None:
        a = braking_limit_mps2(params, rolling_mass_kg)
        out["braking_limit_mps2"] = a
        out["physics_stop_min_s"] = coast + abs(v0) / a
        out["physics_stop_min_m"] = abs(v0) * coast + v0 * v0 / (2.0 * a)
    return out


def memory_growth_pct(samples: Sequence[tuple[float, int]], warmup_s: float) -> float | None:
    """Growth of the resident set after warm-up, %: median of the last three samples against
    the median of the first three at t >= ``warmup_s``; ``samples`` are (t s, bytes)."""
    rss = [r for t, r in samples if t >= warmup_s]
    if len(rss) < 2:
        return None
    base, last = float(np.median(rss[:3])), float(np.median(rss[-3:]))
    return 100.0 * (last - base) / base
