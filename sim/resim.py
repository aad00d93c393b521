"""``spherebench resim``: fly a mission log's recorded commands again and measure the departure.

The log's sidecar gives the scenario and seed; the same twin and firmware-in-the-loop run is
built (``sim.runner.run_scenario``), but instead of the scenario's scripted operator the ground
side sends the RECORDED uplink frames (HEARTBEAT, MANUAL_CONTROL, COMMAND_LONG, ... byte for
byte) at their recorded times, through the scenario's radio model. The new downlink is then
compared with the recorded one signal by signal, aligned on the firmware's ``time_boot_ms``.

Clock mapping (tlog µs -> simulated s): the firmware's ``time_boot_ms`` is simulated time since
boot, so for each downlink frame that carries it, ``t_us - 1000 * time_boot_ms`` is the epoch
of sim t = 0 plus that frame's delivery delay. The smallest such value over the log is taken as
the epoch (``time_boot_ms`` unwrapped across the 32-bit µs wrap at 71.6 min); over 10 s and more
of log a rate other than 1 (a twin run at ``--rate X``) is fitted from the first and last
frames. The estimate is late by the fastest delivery seen (one 10 ms firmware tick through the
NRF24 model), so the recorded commands land up to a tick early. A log made in lockstep
(``spherebench record-tlog``) carries its exact epoch in the sidecar (``clock.time_base =
"sim"``), which is used instead.

What to expect: a lockstep log resims to zero departure, frame for frame (the twin, sensor
noise, radio losses and firmware are deterministic for a seed). A live log (paced twin, Zenoh)
does not: its commands reached the rover after wall-clock delays that are not in the log, so a
reference step lands a tick or so off and the radio model's losses fall on different packets.
Measured on four 30 s live demo missions (``python -m spherebench.commands.resim record-live``,
twin + bridge on loopback, then resim): speed RMS 0 - 0.008 m/s (max 0.04), forward angle
RMS <= 0.25 deg, lateral <= 0.08 deg, current setpoints RMS <= 0.1 A (single-tick peaks to
1.2 A), pack voltage <= 0.01 V, heading <= 0.4 deg, spin angle 0.06 - 0.09 rad (integrated:
grows with the mission, so reported without a limit). The thresholds (THRESHOLDS) sit 3 - 6x
above that and well below what a changed gain does (a 1 A current limit: speed RMS 0.2 m/s).
"""

from __future__ import annotations

import bisect
import itertools
import math
import statistics
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

from protocol.codec import MavCodec, Message
from protocol.mission_log import MissionLog, MissionLogError
from protocol.tlog import TlogRecord
from sim.scenario_record import scenario_from_record
from sim.sil import GroundLink

WRAP_MS = 4_294_967.296
"""The firmware's µs clock is 32 bits: time_boot_ms goes back to 0 after this many ms."""

THRESHOLDS: dict[str, float] = {
    "speed_mps": 0.05,
    "forward_rad": math.radians(1.0),
    "lateral_rad": math.radians(1.0),
    "setpoint1_a": 0.3,
    "setpoint2_a": 0.3,
    "current1_a": 0.3,
    "current2_a": 0.3,
    "pack_voltage_v": 0.1,
    "roll_rad": math.radians(2.0),
}
"""RMS departure allowed per signal (SI units, rad for angles) before resim flags it."""
INTEGRATED = ("pitch_rad", "yaw_rad")
"""ATTITUDE pitch (the shell's spin angle) and yaw (integrated heading) are integrals: their
departure grows with the mission's length on any log that is not exactly reproducible, so they
are reported without a limit unless one is given (``--threshold pitch_rad=...``)."""
SIGNALS = (*THRESHOLDS, *INTEGRATED)
"""Every signal compared."""
ANGLES = frozenset({"roll_rad", "pitch_rad", "yaw_rad"})
"""Signals compared modulo 2 pi."""
MIN_COVERAGE = 0.9
"""Share of the recorded samples of a signal the new run must also have."""
MODE_TIME_TOL_S = 0.25
"""How far a mode change may move (SB_MOTORS comes at 10 Hz)."""
LIVE_MODE_TIME_TOL_S = 0.4
"""The same for a live log (clock from time_boot_ms): when a command reached the rover is not in
the log, only when the ground sent it, and on a loaded machine the paced twin runs up to its lag
bound (sim.live.MAX_LAG_S, 0.25 s) behind before it resynchronises, so a command can land that
much later in rover time than its stretch's fastest delivery says; plus one SB_MOTORS period.
An arm retried (0.5 s later) is still told apart."""


class ResimError(ValueError):
    """The log cannot be re-flown (one line: what is missing and how to get it)."""


LOCAL_WINDOW_S = 2.0
"""Length of the stretches of a live log over which the clock offset is estimated on its own
(s): a paced twin that fell behind and resynchronised (sim.live MAX_LAG_S) shifts the offset
mid-mission, and one offset for the whole log would misplace the commands after the shift."""


@dataclass(frozen=True)
class ClockMap:
    """tlog µs -> simulated µs: ``sim_us = rate * (t_us - epoch)``, where ``epoch`` is
    ``epoch_us`` or, for a live log, that of the LOCAL_WINDOW_S stretch ``t_us`` falls in."""

    epoch_us: float
    rate: float
    source: str
    """"sidecar" (exact, lockstep log) or "time_boot_ms" (estimated from the downlink)."""
    local: tuple[tuple[int, float], ...] = ()
    """(first t_us of a stretch, its epoch µs), ascending; empty: ``epoch_us`` throughout."""

    def sim_us(self, t_us: int) -> int:
        """Simulated time of a record stamped ``t_us``, µs."""
        epoch = self.epoch_us
        if self.local:
            i = bisect.bisect_right([start for start, _ in self.local], t_us) - 1
            epoch = self.local[max(i, 0)][1]
        return round(self.rate * (t_us - epoch))


def unwrap_ms(values: Iterable[int]) -> list[float]:
    """time_boot_ms in arrival order, unwrapped across the firmware clock's wrap (ms)."""
    out: list[float] = []
    wraps = 0
    prev: int | None = None
    for v in values:
        if prev is not None and v < prev - WRAP_MS / 2:
            wraps += 1
        prev = v
        out.append(v + wraps * WRAP_MS)
    return out


def clock_from_downlink(samples: list[tuple[int, int]]) -> ClockMap:
    """The clock map from (t_us, time_boot_ms) of downlink frames in arrival order (pure).

    The log is cut into LOCAL_WINDOW_S stretches; each stretch's anchor is its fastest
    delivery (the frame with the smallest t_us - time_boot_ms: it waited least between the
    rover's tick and the ground's clock). The rate (a twin paced at --rate X) is the median
    slope between successive anchors, so one resynchronisation does not pass for a rate; each
    stretch keeps its own epoch."""
    if not samples:
        raise ResimError("no downlink frame with time_boot_ms in the log: cannot map its clock")
    t = [s[0] for s in samples]
    ms = unwrap_ms(s[1] for s in samples)
    window_us = LOCAL_WINDOW_S * 1e6
    groups: list[list[int]] = []
    for i, ti in enumerate(t):
        if not groups or ti - t[groups[-1][0]] >= window_us:
            groups.append([i])
        else:
            groups[-1].append(i)
    rate = 1.0
    anchors = [min(g, key=lambda i: t[i] - 1000.0 * ms[i]) for g in groups]
    slopes = [
        (ms[b] - ms[a]) * 1000.0 / (t[b] - t[a])
        for a, b in itertools.pairwise(anchors)
        if t[b] > t[a]
    ]
    if len(slopes) >= 2:
        fitted = statistics.median(slopes)
        if abs(fitted - 1.0) > 0.01:  # below that it is wall-clock jitter, not a rate
            rate = fitted
    local = tuple((t[g[0]], min(t[i] - 1000.0 * ms[i] / rate for i in g)) for g in groups)
    return ClockMap(min(e for _, e in local), rate, "time_boot_ms", local)


def _decode(records: Iterable[TlogRecord]) -> list[tuple[int, Message]]:
    codec = MavCodec()
    out = []
    for r in records:
        for msg in codec.feed(r.frame):
            out.append((r.t_us, msg))
    return out


def clock_for(log: MissionLog, downlink: list[tuple[int, Message]]) -> ClockMap:
    """The exact clock of a lockstep log (sidecar), else the estimate from time_boot_ms."""
    clock = (log.meta or {}).get("clock") or {}
    if clock.get("time_base") == "sim" and isinstance(clock.get("t0_unix_us"), int):
        return ClockMap(float(clock["t0_unix_us"]), 1.0, "sidecar")
    return clock_from_downlink(
        [(t, int(m.time_boot_ms)) for t, m in downlink if hasattr(m, "time_boot_ms")]
    )


@dataclass
class Telemetry:
    """Signals keyed by unwrapped time_boot_ms (ms), and the firmware's mode changes."""

    signals: dict[str, dict[float, float]]
    modes: list[tuple[float, int]]


def extract_telemetry(msgs: Iterable[Message]) -> Telemetry:
    """SB_PENDULUM speed / forward / lateral, SB_MOTORS current setpoints, measured currents
    (when the drivers report them), pack voltage and mode, and
    ATTITUDE from downlink messages in arrival order (pure; SI units, rad)."""
    sig: dict[str, dict[float, float]] = {k: {} for k in SIGNALS}
    modes: list[tuple[float, int]] = []
    wraps, prev = 0, None
    for m in msgs:
        tb = getattr(m, "time_boot_ms", None)
        if tb is None:
            continue
        if prev is not None and tb < prev - WRAP_MS / 2:
            wraps += 1
        prev = tb
        key = tb + wraps * WRAP_MS
        name = m.get_type()
        if name == "SB_PENDULUM":
            sig["speed_mps"][key] = m.speed
            sig["forward_rad"][key] = m.forward
            sig["lateral_rad"][key] = m.lateral
        elif name == "SB_MOTORS":
            sig["setpoint1_a"][key] = m.setpoint1 / 100.0
            sig["setpoint2_a"][key] = m.setpoint2 / 100.0
            for i, field_ in ((1, m.current1), (2, m.current2)):
                if field_ != 0x7FFF:  # INT16_MAX: not measured
                    sig[f"current{i}_a"][key] = field_ / 100.0
            sig["pack_voltage_v"][key] = m.pack_voltage / 1000.0
            if not modes or modes[-1][1] != m.mode:
                modes.append((key, int(m.mode)))
        elif name == "ATTITUDE":
            sig["roll_rad"][key] = m.roll
            sig["pitch_rad"][key] = m.pitch
            sig["yaw_rad"][key] = m.yaw
    return Telemetry(sig, modes)


def _in_window(modes: list[tuple[float, int]], recorded: Telemetry) -> list[tuple[float, int]]:
    """``modes`` cut to the time the recording covers (a log may start after boot and end
    before the run): the mode in force at its first sample, then the changes up to its last."""
    if not recorded.modes:
        return modes
    keys = [k for sig in recorded.signals.values() for k in sig] + [t for t, _ in recorded.modes]
    start, end = recorded.modes[0][0], max(keys)
    before = [(t, m) for t, m in modes if t <= start]
    head = [(start, before[-1][1])] if before else []
    return head + [(t, m) for t, m in modes if start < t <= end]


def compare(
    recorded: Telemetry,
    new: Telemetry,
    thresholds: dict[str, float] | None = None,
    mode_tol_s: float = MODE_TIME_TOL_S,
) -> dict[str, Any]:
    """RMS and max difference per signal on the samples both runs have, coverage, mode
    changes (each within ``mode_tol_s``), and the verdict (pure)."""
    th = {**THRESHOLDS, **(thresholds or {})}
    out: dict[str, Any] = {"signals": {}, "ok": True}
    for name, rec in recorded.signals.items():
        cur = new.signals.get(name, {})
        common = sorted(rec.keys() & cur.keys())
        diffs = []
        for k in common:
            d = cur[k] - rec[k]
            if name in ANGLES:
                d = math.remainder(d, math.tau)
            diffs.append(d)
        rms = math.sqrt(sum(d * d for d in diffs) / len(diffs)) if diffs else None
        peak = max((abs(d) for d in diffs), default=None)
        coverage = len(common) / len(rec) if rec else None
        limit = th.get(name)
        covered = coverage is not None and coverage >= MIN_COVERAGE and rms is not None
        first = None
        if limit is not None:
            first = next(
                (k / 1000.0 for k, d in zip(common, diffs, strict=True) if abs(d) > limit), None
            )
        if not rec:
            status = "not in the log"
        elif not covered:
            status = "not covered"  # the new run does not have enough of its samples to judge
        elif limit is None:
            status = "integrated"
        else:
            status = "ok" if rms <= limit else "departs"  # type: ignore[operator]
        ok: bool | None = {"not in the log": True, "ok": True, "integrated": None}.get(
            status, False
        )
        out["signals"][name] = {
            "n_recorded": len(rec), "n_new": len(cur), "n_common": len(common),
            "coverage": coverage, "rms": rms, "max": peak, "threshold_rms": limit, "ok": ok,
            "status": status, "first_exceeds_s": first,
        }  # fmt: skip
        out["ok"] = out["ok"] and ok is not False
    rec_modes, new_modes = recorded.modes, _in_window(new.modes, recorded)
    rec_seq = [m for _, m in rec_modes]
    new_seq = [m for _, m in new_modes]
    shift = (
        max((abs(a[0] - b[0]) / 1000.0 for a, b in zip(rec_modes, new_modes, strict=True)),
            default=0.0)
        if rec_seq == new_seq else None
    )  # fmt: skip
    modes_ok = bool(shift is not None and shift <= mode_tol_s)
    out["modes"] = {
        "recorded": [{"t_s": t / 1000.0, "mode": m} for t, m in recorded.modes],
        "new": [{"t_s": t / 1000.0, "mode": m} for t, m in new_modes],
        "max_shift_s": shift,
        "tolerance_s": mode_tol_s,
        "ok": modes_ok,
    }
    out["ok"] = out["ok"] and modes_ok
    out["verdict"] = _verdict(out)
    return out


def _verdict(report: dict[str, Any]) -> str:
    """One line: "same flight", or what departed (each signal with its RMS, max and the first
    time it left its limit), what the re-fly did not cover, and a different mode sequence."""
    why = []
    for name, s in report["signals"].items():
        if s["status"] == "departs":
            at = "" if s["first_exceeds_s"] is None else f", first past {s['threshold_rms']:.3g} "
            at += "" if s["first_exceeds_s"] is None else f"at {s['first_exceeds_s']:.2f} s"
            why.append(f"{name} departs (rms {s['rms']:.3g}, max {s['max']:.3g}{at})")
        elif s["status"] == "not covered":
            why.append(f"{name}: only {100 * (s['coverage'] or 0.0):.0f} % of its samples re-flown")
    m = report["modes"]
    if not m["ok"]:
        why.append(
            "mode changes differ"
            if m["max_shift_s"] is None
            else f"mode changes moved by {m['max_shift_s']:.2f} s "
            f"(tolerance {m['tolerance_s']:g} s)"
        )
    if not why:
        return "same flight"
    return "DEPARTS from the recording: " + "; ".join(why)


class RecordedGround:
    """A GroundLink that sends recorded uplink frames at their simulated times and collects
    what reaches the ground."""

    def __init__(self, uplink: list[tuple[int, bytes]]) -> None:
        """``uplink``: (sim µs, frame) in the order they were sent."""
        self.uplink = sorted(uplink, key=lambda u: u[0])
        self._next = 0
        self.codec = MavCodec()
        self.received: list[Message] = []
        self.frames_down: list[bytes] = []

    def to_rover(self, now: float) -> bytes:
        """The recorded frames due by ``now`` (s), concatenated."""
        now_us = round(now * 1e6)
        i = self._next
        while i < len(self.uplink) and self.uplink[i][0] <= now_us:
            i += 1
        out = b"".join(f for _, f in self.uplink[self._next : i])
        self._next = i
        return out

    def from_rover(self, data: bytes, now: float) -> None:
        """Telemetry that reached the ground at ``now`` (s): decoded and kept."""
        for msg in self.codec.feed(data):
            self.received.append(msg)
            self.frames_down.append(bytes(msg.get_msgbuf()))

    def summary(self) -> dict:
        """Frames sent and received."""
        return {"frames_up_fed": self._next, "frames_down": len(self.received)}


def parse_overrides(
    items: Iterable[str], what: str, allowed: Iterable[str], where: str | None = None
) -> dict[str, float]:
    """NAME=VALUE strings -> {name: float} (ResimError naming the bad item; ``where`` says
    where the names are listed, else they are listed)."""
    names = set(allowed)
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ResimError(f"{what} {item!r}: write NAME=VALUE")
        if name not in names:
            known = where or f"one of: {', '.join(sorted(names))}"
            raise ResimError(f"{what} {name!r}: unknown ({known})")
        try:
            v = float(value)
        except ValueError:
            raise ResimError(f"{what} {name}={value!r}: not a number") from None
        if not math.isfinite(v):
            raise ResimError(f"{what} {name}={value}: must be finite")
        out[name] = v
    return out


def resim(
    log: MissionLog,
    firmware_params: dict[str, float] | None = None,
    thresholds: dict[str, float] | None = None,
) -> dict[str, Any]:
    """Re-fly ``log``'s recorded uplink in the twin of its sidecar (scenario, seed), the
    firmware parameters overridden by ``firmware_params``; the departure report."""
    from sim.runner import run_scenario

    meta = log.meta or {}
    if not meta.get("scenario"):
        raise ResimError(
            f"{log.path}: the sidecar names no scenario, so there is no twin to re-fly it in "
            "(resim needs a log recorded against the twin)"
        )
    sc = scenario_from_record(meta["scenario"], str(log.path))
    if sc.drive.mode != "closed-loop":
        raise ResimError(f"{log.path}: scenario {sc.name!r} is not closed-loop; nothing to re-fly")
    if isinstance(meta.get("seed"), int):
        sc = replace(sc, seed=meta["seed"])
    if firmware_params:
        merged = {**dict(sc.firmware.params), **firmware_params}
        sc = replace(sc, firmware=replace(sc.firmware, params=tuple(sorted(merged.items()))))
    down = _decode(log.downlink)
    clock = clock_for(log, down)
    uplink = [(clock.sim_us(r.t_us), r.frame) for r in log.uplink]
    if not uplink:
        raise ResimError(f"{log.path}: no ground-station frames in the log: nothing to re-fly")
    if clock.source != "sidecar":
        # a live twin runs until it is stopped, whatever its scenario's duration: re-fly the
        # whole log
        span_s = clock.sim_us(log.end_us) / 1e6 + sc.firmware.tick
        sc = replace(sc, duration=max(sc.firmware.tick, span_s))
    ground = RecordedGround(uplink)

    def use_recording(_scripted: GroundLink) -> GroundLink:
        return ground

    result = run_scenario(sc, wrap_operator=use_recording)
    recorded = extract_telemetry(m for _, m in down)
    new = extract_telemetry(ground.received)
    tol = MODE_TIME_TOL_S if clock.source == "sidecar" else LIVE_MODE_TIME_TOL_S
    report = compare(recorded, new, thresholds, tol)
    rec_frames = [r.frame for r in log.downlink]
    same = sum(a == b for a, b in zip(rec_frames, ground.frames_down, strict=False))
    return {
        "log": str(log.path),
        "scenario": sc.name,
        "seed": sc.seed,
        "firmware_params": dict(firmware_params or {}),
        "clock": {"source": clock.source, "epoch_us": clock.epoch_us, "rate": clock.rate},
        "sim_seconds": result.summary["sim_seconds"],
        "uplink_frames_fed": ground.summary()["frames_up_fed"],
        "downlink_frames": {"recorded": len(rec_frames), "new": len(ground.frames_down)},
        "identical_frames": same,
        **report,
    }


def format_resim(report: dict[str, Any]) -> list[str]:
    """The report as lines for a terminal."""
    lines = [
        f"resim {report['log']}: {report['scenario']} seed {report['seed']}, "
        f"{report['sim_seconds']:.1f} s, {report['uplink_frames_fed']} recorded commands fed "
        f"(clock: {report['clock']['source']})",
        f"  downlink frames: {report['downlink_frames']['recorded']} recorded, "
        f"{report['downlink_frames']['new']} new, {report['identical_frames']} identical",
        f"  {'signal':16s} {'n':>6s} {'cover':>6s} {'rms':>10s} {'max':>10s} {'limit':>10s}",
    ]
    for name, s in report["signals"].items():
        if not s["n_recorded"]:
            lines.append(f"  {name:16s} (not in the log)")
            continue
        rms = "-" if s["rms"] is None else f"{s['rms']:.4g}"
        peak = "-" if s["max"] is None else f"{s['max']:.4g}"
        limit = "-" if s["threshold_rms"] is None else f"{s['threshold_rms']:.4g}"
        verdict = {
            "ok": "ok", "departs": "DEPARTS", "not covered": "NOT COVERED",
            "integrated": "(integrated: no limit)",
        }[s["status"]]  # fmt: skip
        lines.append(
            f"  {name:16s} {s['n_common']:6d} {s['coverage']:6.0%} {rms:>10s} {peak:>10s} "
            f"{limit:>10s} {verdict}"
        )
    m = report["modes"]
    shift = (
        "different sequence" if m["max_shift_s"] is None else f"max shift {m['max_shift_s']:.2f} s"
    )
    lines.append(f"  mode changes: {len(m['recorded'])} recorded, {len(m['new'])} new, {shift}")
    lines.append("  verdict: " + report["verdict"])
    return lines


__all__ = [
    "INTEGRATED",
    "SIGNALS",
    "THRESHOLDS",
    "ClockMap",
    "MissionLogError",
    "RecordedGround",
    "ResimError",
    "Telemetry",
    "clock_from_downlink",
    "compare",
    "extract_telemetry",
    "format_resim",
    "parse_overrides",
    "resim",
    "unwrap_ms",
]
