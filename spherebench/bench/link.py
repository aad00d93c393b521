"""``spherebench bench link``: the default telemetry set against each NRF24 air rate.

For each air rate (250 kbps, 1 Mbps, 2 Mbps) the link model (protocol/nrf24.py) gives:

- the **ceiling**, closed form: 32 bytes per ``130 us + t_OA(32) + 130 us + t_OA(empty ack)``;
- the **measured ceiling**: the model run in lockstep with the rover's buffer kept full;
- the **default telemetry** (protocol/telemetry.py) run in lockstep, each stream written at its
  rate on the firmware's 10 ms tick, all streams in phase at t = 0 (the burstiest case), with no
  loss and with 10 % and 30 % Gilbert-Elliott bursts (lossless good state, total-loss bad
  state, mean burst 4 packets on air): delivered bytes/s each way, retransmissions, MAX_RT
  losses, dropped writes, frame latency (write -> last byte in) and the share of time the
  channel is busy.

The headroom is ``1 - busy share`` without loss: the air time the default set leaves free,
counting the partly filled packets and the uplink's ack payloads. A rate fits when that is
>= 30 % and nothing is lost or dropped.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from protocol.nrf24 import (
    AIR_RATES_BPS,
    MAX_PAYLOAD,
    End,
    GilbertElliott,
    LinkConfig,
    LossModel,
    Nrf24Link,
)
from protocol.telemetry import DEFAULT_STREAMS, DOWN, UP, Stream, frames_per_s, load_bytes_per_s
from sim.scenario import ScenarioError
from spherebench.output import emit

TICK_S = 0.01  # firmware control period: streams are written on this grid, s
MEAN_BURST = 4.0  # packets on air
LOSS_CASES: tuple[tuple[str, float], ...] = (("none", 0.0), ("10 %", 0.10), ("30 %", 0.30))
HEADROOM_NEEDED = 0.30
DRAIN_S = 1.0  # after the last write the link runs on this long so the queues empty, s


def _loss(rate: float) -> LossModel | None:
    return GilbertElliott.bursts(rate, MEAN_BURST) if rate > 0 else None


def measured_ceiling(cfg: LinkConfig, duration_s: float) -> float:
    """Delivered bytes/s of the rover's stream with its buffer kept full, no loss (B/s)."""
    link = Nrf24Link(cfg)
    chunk = bytes(range(MAX_PAYLOAD))
    step = 1e-3
    for k in range(round(duration_s / step)):
        while link.rover.write(chunk, k * step):
            pass
    link.poll(duration_s)
    return link.rover.stats.bytes_delivered / duration_s


def _latencies(
    frames: list[tuple[float, int, int]], sender: End, receiver: End, now: float
) -> np.ndarray:
    """Latency (s) of each frame ``(write time, offset, length)`` from ``sender`` that
    ``receiver`` had whole by ``now``: write to last byte in."""
    arrived = np.full(sender.stats.bytes_written, np.nan)
    for a in receiver.receive(now):
        arrived[a.offset : a.offset + len(a.data)] = a.time
    out = [arrived[o + n - 1] - t for t, o, n in frames if not np.isnan(arrived[o : o + n]).any()]
    return np.asarray(out)


def _direction(sender: End, receiver: End, frames: list, dur: float) -> dict:
    s = sender.stats
    lat = _latencies(frames, sender, receiver, dur + DRAIN_S)
    return {
        "offered_Bps": (s.bytes_written + s.bytes_dropped) / dur,
        "delivered_Bps": s.bytes_delivered / dur,
        "packets": s.packets,
        "retries": s.retried,
        "lost": s.lost,  # down: MAX_RT; up: ack payloads never received
        "dropped_writes": s.writes_dropped,
        "duplicates": s.duplicates,
        "frames": len(frames),
        "frames_whole": int(lat.size),
        "latency_p50_ms": float(np.percentile(lat, 50) * 1e3) if lat.size else math.nan,
        "latency_p99_ms": float(np.percentile(lat, 99) * 1e3) if lat.size else math.nan,
    }


def run_telemetry(
    cfg: LinkConfig,
    loss: LossModel | None,
    duration_s: float,
    seed: int,
    streams: tuple[Stream, ...] = DEFAULT_STREAMS,
) -> dict:
    """The telemetry set written into the link in lockstep for ``duration_s`` (s), then
    ``DRAIN_S`` more for the queues to empty. Per direction: offered and delivered bytes/s (of
    what was offered, per second of ``duration_s``), packets, retries, losses, drops, frame
    latency; the channel's busy share of ``duration_s``."""
    link = Nrf24Link(cfg, loss, seed)
    content = np.random.default_rng(seed + 1)  # frame bytes: real frames differ (seq, time)
    due = [0.0] * len(streams)
    frames: dict[str, list[tuple[float, int, int]]] = {DOWN: [], UP: []}
    for k in range(round(duration_s / TICK_S)):
        t = k * TICK_S
        for i, st in enumerate(streams):
            if st.rate_hz <= 0:
                continue
            while due[i] <= t + 1e-9:
                due[i] += 1.0 / st.rate_hz
                end = link.rover if st.direction == DOWN else link.ground
                frame = b"\xfd" + content.bytes(st.frame_bytes - 1)
                offset = end.stats.bytes_written
                if end.write(frame, t):
                    frames[st.direction].append((t, offset, len(frame)))
    link.poll(duration_s + DRAIN_S)
    return {
        "busy_pct": 100.0 * link.busy_s / duration_s,
        DOWN: _direction(link.rover, link.ground, frames[DOWN], duration_s),
        UP: _direction(link.ground, link.rover, frames[UP], duration_s),
        "radio_status": link.rover.radio_status().as_dict(),
    }


def bench_link(duration_s: float = 10.0, seed: int = 1) -> dict:
    """Every air rate: ceiling (closed form and measured), the default set's load, and the
    lockstep runs at each loss case; with a verdict per rate and the printable lines."""
    if not (math.isfinite(duration_s) and duration_s >= 1.0):
        raise ValueError(f"--duration must be >= 1 s, got {duration_s}")
    load = {d: load_bytes_per_s(direction=d) for d in (DOWN, UP)}
    load["total"] = load_bytes_per_s()
    rates = []
    for rate in AIR_RATES_BPS:
        cfg = LinkConfig(air_rate_bps=rate)
        ceiling = cfg.ceiling_bytes_per_s()
        runs = {name: run_telemetry(cfg, _loss(p), duration_s, seed) for name, p in LOSS_CASES}
        clean = runs["none"]
        clean_ok = all(
            clean[d]["lost"] == 0 and clean[d]["dropped_writes"] == 0 for d in (DOWN, UP)
        )
        headroom = 1.0 - clean["busy_pct"] / 100.0
        rates.append(
            {
                "air_rate_bps": rate,
                "ceiling_Bps": ceiling,
                "measured_ceiling_Bps": measured_ceiling(cfg, duration_s),
                "load_pct_of_ceiling": 100.0 * load["total"] / ceiling,
                "headroom_pct": 100.0 * headroom,
                "fits": bool(clean_ok and headroom >= HEADROOM_NEEDED),
                "runs": runs,
            }
        )
    cfg = LinkConfig()
    report = {
        "duration_s": duration_s,
        "seed": seed,
        "load_Bps": load,
        "frames_per_s": {d: frames_per_s(direction=d) for d in (DOWN, UP)},
        "config": {
            "arc": cfg.arc,
            "ard_us": round(cfg.ard_s * 1e6),
            "address_bytes": cfg.address_bytes,
            "crc_bytes": cfg.crc_bytes,
            "buffer_bytes": cfg.buffer_bytes,
            "mean_burst_packets": MEAN_BURST,
        },
        "rates": rates,
        "fits": [r["air_rate_bps"] for r in rates if r["fits"]],
    }
    report["lines"] = format_report(report)
    return report


def _rate_name(bps: int) -> str:
    return f"{bps // 1000} kbps" if bps < 1_000_000 else f"{bps // 1_000_000} Mbps"


def format_report(r: dict) -> list[str]:
    """The human-readable table of a ``bench_link`` report."""
    c, ld, fps = r["config"], r["load_Bps"], r["frames_per_s"]
    lines = [
        f"default telemetry: down {ld[DOWN]:.0f} B/s ({fps[DOWN]:.0f} frames/s), up "
        f"{ld[UP]:.0f} B/s ({fps[UP]:.0f} frames/s), total {ld['total']:.0f} B/s",
        f"link: ARC {c['arc']}, ARD {c['ard_us']} us, {c['address_bytes']}-byte address, "
        f"CRC{8 * c['crc_bytes']}, {c['buffer_bytes']} B buffer + 3 x 32 B FIFO per end; "
        f"loss in Gilbert-Elliott bursts of {c['mean_burst_packets']:g} packets; "
        f"{r['duration_s']:g} s simulated, seed {r['seed']}",
        "",
        f"{'':9s}{'ceiling':>7s}{'measured':>10s}{'load':>8s} | {'':5s}{'air':>7s}"
        f"{'delivered B/s':>17s}{'':23s}{'p99 ms':>13s}",
        f"{'rate':9s}{'kB/s':>7s}{'kB/s':>10s}{'/ceil':>8s} | {'loss':5s}{'busy':>7s}{'down':>10s}"
        f"{'up':>7s}{'retries':>9s}{'lost':>6s}{'dropped':>8s}{'down':>7s}{'up':>6s}",
    ]
    for rate in r["rates"]:
        head = (
            f"{_rate_name(rate['air_rate_bps']):9s}{rate['ceiling_Bps'] / 1e3:7.1f}"
            f"{rate['measured_ceiling_Bps'] / 1e3:10.1f}{rate['load_pct_of_ceiling']:6.1f} %"
        )
        for name, run in rate["runs"].items():
            dn, up = run[DOWN], run[UP]
            lines.append(
                f"{head:34s} | {name:5s}{run['busy_pct']:5.0f} %{dn['delivered_Bps']:10.0f}"
                f"{up['delivered_Bps']:7.0f}{dn['retries'] + up['retries']:9d}"
                f"{dn['lost'] + up['lost']:6d}{dn['dropped_writes'] + up['dropped_writes']:8d}"
                f"{dn['latency_p99_ms']:7.1f}{up['latency_p99_ms']:6.1f}"
            )
            head = ""
    lines.append("")
    for rate in r["rates"]:
        verdict = "fits" if rate["fits"] else "does NOT fit"
        lines.append(
            f"{_rate_name(rate['air_rate_bps'])}: {verdict}, headroom {rate['headroom_pct']:.0f} % "
            f"of air time (>= {100 * HEADROOM_NEEDED:.0f} % needed)"
        )
    return lines


def cmd_bench_link(args: argparse.Namespace) -> int:
    """``spherebench bench link``: the default telemetry set against each NRF24 air rate; exit 1
    when it does not fit 250 kbps with the headroom it needs."""
    try:
        report = bench_link(duration_s=args.duration, seed=args.seed)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    emit(report, args.json)
    return 0 if 250_000 in report["fits"] else 1


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Add ``link`` to the ``bench`` subparsers."""
    bl = bsub.add_parser("link", help="default telemetry against each NRF24 air rate")
    bl.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    bl.add_argument("--seed", type=int, default=1, help="loss seed (default 1)")
    bl.add_argument("--json", action="store_true", help="print the report as JSON")
    bl.set_defaults(func=cmd_bench_link)
