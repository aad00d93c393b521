"""``spherebench bench bridge``: the bridge's own cost on loopback, with real Zenoh sessions.

Three peer sessions on tcp/127.0.0.1 (multicast scouting off), two processes:

    bench process:  ground station (gcs/tx, gcs/rx)          twin peer (twin/up, twin/down,
                                  │                                     twin/alive token)
                                  └──── tcp ────► bridge process ◄──── tcp ────┘
                                                  (bridge.core.Bridge, endpoint "twin")

The twin peer is the firmware core (sim.firmware.FirmwareCore, the C source of the rover) on
synthetic sensors, ticking at its period and publishing its telemetry, and answering the
ground's bytes the moment they arrive (parse, then send what is due, the ack included): so
the measured round trip is Zenoh + bridge + endpoint + the firmware's parser, four loopback
hops, with no tick to wait for and no modelled radio in the loop. The NRF24 air time of the
same bytes (the command in ACK payloads, the COMMAND_ACK in a data packet; protocol.nrf24's
closed forms, no loss) is reported apart: in the field it adds to the figure.

1. Latency: a COMMAND_LONG (disarm: always acknowledged) on gcs/tx, timed until its
   COMMAND_ACK arrives on gcs/rx, one at a time, with the telemetry flowing; p50 and p99.
   Target: p99 under 10 ms beyond the modelled air time.
2. Throughput: the twin publishes rover telemetry frames (the golden log's mix) at 10x the
   default telemetry rate (protocol.telemetry, rover -> ground), in 100 Hz batches as the
   twin does; frames routed to gcs/rx per second, and the bridge process's CPU time over
   wall time. Target: >= 10x the rate, under half a core. Then 100x, for the headroom.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from bus.session import free_loopback_ports
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.nrf24 import AIR_RATES_BPS, LinkConfig
from protocol.telemetry import frames_per_s
from protocol.tlog import read_tlog
from sim.scenario import ScenarioError
from spherebench.output import emit

ROVER = "bench"
LATENCY_TARGET_S = 0.010
"""p99 command round trip allowed beyond the modelled air time, s."""
RATE_TARGET_X = 10.0
"""Routed frames/s asked for, x the default telemetry rate."""
CPU_TARGET = 0.5
"""Bridge process CPU time / wall time allowed at that rate (cores)."""
CEILING_X = 100.0
"""The headroom run: frames/s offered, x the default telemetry rate."""
BATCH_HZ = 100.0
"""Samples per second the twin publishes (one per firmware tick)."""
ACK_TIMEOUT_S = 0.5
GOLDEN_TLOG = Path(__file__).resolve().parents[2] / "tests" / "data" / "demo_4s.tlog"


def modelled_air_time_s(up_frame: int, down_frame: int, config: LinkConfig) -> float:
    """NRF24 time on air (s) of a command of ``up_frame`` bytes and its reply of
    ``down_frame`` bytes, no loss: the command rides in ACK payloads (chunks of at most
    max_ack_payload) of full 32-byte rover packets, one transaction each; the reply goes in
    rover data packets acknowledged by empty acks."""
    chunk = config.max_ack_payload
    up = sum(config.transaction_s(32, min(chunk, up_frame - k)) for k in range(0, up_frame, chunk))
    down = sum(config.transaction_s(min(32, down_frame - k), 0) for k in range(0, down_frame, 32))
    return up + down


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class BridgeProcess:
    """The bridge in its own process (``python -m spherebench.bench.bridge --serve``)."""

    def __init__(self, listen: str, connect: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "spherebench.bench.bridge", "--serve",
             "--listen", listen, "--connect", connect],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().strip()
        if line != "ready":
            self.proc.kill()
            err = self.proc.communicate(timeout=5)[1].strip().splitlines()
            raise RuntimeError(f"the bridge process did not start: {err[-1] if err else line}")

    def cpu_s(self) -> float:
        """CPU seconds the bridge process has used."""
        return _cpu_s(self.proc.pid)

    def stop(self) -> None:
        """Close its stdin (it stops cleanly) and wait; killed if it hangs."""
        try:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            self.proc.wait(timeout=5)
        except (subprocess.TimeoutExpired, OSError):
            self.proc.kill()
            self.proc.wait(timeout=5)


class TwinPeer:
    """The rover side: the firmware core behind the twin/* keys (see the module docstring)."""

    def __init__(self, session: Any) -> None:
        import zenoh

        from bus.session import Keys
        from sim.gateway_emulator import FirmwareRover

        self.keys = Keys(ROVER)
        self.rover = FirmwareRover()
        self._rx: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.telemetry = True
        self._pub = session.declare_publisher(
            self.keys.twin_down, congestion_control=zenoh.CongestionControl.DROP
        )
        self._sub = session.declare_subscriber(self.keys.twin_up, self._on_up)
        self._token = session.liveliness().declare_token(self.keys.twin_alive)
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="bench-twin", daemon=True)
        self._thread.start()

    def _on_up(self, sample: Any) -> None:
        self._rx.put(sample.payload.to_bytes())
        self._wake.set()

    def _run(self) -> None:
        core = self.rover.core
        next_tick = 0.0
        while not self._stop.is_set():
            now = time.monotonic() - self._t0
            self._wake.wait(max(0.0, next_tick - now))
            self._wake.clear()
            now = time.monotonic() - self._t0
            t_us = round(now * 1e6) & 0xFFFFFFFF
            data = bytearray()
            while True:
                try:
                    data += self._rx.get_nowait()
                except queue.Empty:
                    break
            out = b""
            if data:  # answer at once: parse, then send what is due (the ack)
                core.t_us[0] = t_us
                core.link_rx(bytes(data), t_us)
                out = core.link_tx(t_us)
            if now >= next_tick:
                next_tick = max(next_tick + self.rover.tick_s, now)
                out += self.rover.step(b"", now)
            if out and self.telemetry:
                self._pub.put(out)
            elif out and data:
                self._pub.put(out)

    def publish(self, data: bytes) -> None:
        """Put ``data`` on twin/down (from the caller's thread)."""
        self._pub.put(data)

    def close(self) -> None:
        """Stop the core and undeclare (liveliness first)."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2)
        for e in (self._token, self._sub, self._pub):
            e.undeclare()


class GroundStation:
    """gcs/tx and gcs/rx: sends commands, times their acks, counts frames."""

    def __init__(self, session: Any) -> None:
        from bus.session import Keys

        keys = Keys(ROVER)
        self.codec = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.enc = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.frames = 0
        self._lock = threading.Lock()
        self._acked = threading.Event()
        self.ack_at = 0.0
        self._pub = session.declare_publisher(keys.gcs_tx)
        self._sub = session.declare_subscriber(keys.gcs_rx, self._on_rx)

    def _on_rx(self, sample: Any) -> None:
        t = time.monotonic()
        msgs = self.codec.feed(sample.payload.to_bytes())
        with self._lock:
            self.frames += len(msgs)
        for m in msgs:
            if m.get_type() == "COMMAND_ACK":
                self.ack_at = t
                self._acked.set()

    def command(self) -> bytes:
        """One COMMAND_LONG disarm frame (the firmware always acknowledges it)."""
        return self.enc.encode(
            dialect.MAVLink_command_long_message(
                1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )

    def round_trip(self, timeout_s: float = ACK_TIMEOUT_S) -> float | None:
        """Send one command; seconds until its COMMAND_ACK arrived, or None."""
        frame = self.command()
        self._acked.clear()
        t0 = time.monotonic()
        self._pub.put(frame)
        if not self._acked.wait(timeout_s):
            return None
        return self.ack_at - t0

    def close(self) -> None:
        """Undeclare."""
        self._sub.undeclare()
        self._pub.undeclare()


def _telemetry_mix() -> list[bytes]:
    """The rover's downlink frames of the golden log (its real mix of sizes and types)."""
    records, _ = read_tlog(GOLDEN_TLOG.read_bytes())
    return [r.frame for r in records if r.sysid != GCS_SYSTEM_ID]


def _throughput(
    twin: TwinPeer, gcs: GroundStation, bridge: BridgeProcess, rate_fps: float, seconds: float
) -> dict[str, float]:
    """Offer ``rate_fps`` frames/s for ``seconds`` in BATCH_HZ batches; what came through."""
    mix = _telemetry_mix()
    twin.telemetry = False
    time.sleep(0.1)
    start_frames = gcs.frames
    cpu0, t0 = bridge.cpu_s(), time.monotonic()
    sent, k = 0, 0
    while (now := time.monotonic()) - t0 < seconds:
        due = round((now - t0) * rate_fps)
        if due > sent:
            n = due - sent
            batch = b"".join(mix[(k + i) % len(mix)] for i in range(n))
            k += n
            twin.publish(batch)
            sent += n
        time.sleep(1.0 / BATCH_HZ)
    wall = time.monotonic() - t0
    due = round(wall * rate_fps)  # the batch the loop's last sleep left owing
    if due > sent:
        twin.publish(b"".join(mix[(k + i) % len(mix)] for i in range(due - sent)))
        sent = due
    cpu = bridge.cpu_s() - cpu0
    time.sleep(0.3)  # let the last batches through
    got = gcs.frames - start_frames
    twin.telemetry = True
    return {
        "offered_fps": sent / wall,
        "routed_fps": got / wall,
        "delivered_fraction": got / sent if sent else 0.0,
        "cpu_cores": cpu / wall,
        "seconds": wall,
    }


def bench_bridge(seconds: float = 3.0, commands: int = 300) -> dict[str, Any]:
    """Run both measurements; the report (JSON-ready) with printable ``lines``."""
    from bus.session import ZenohOptions, open_session

    p_bridge, p_twin = free_loopback_ports(2)
    bridge_ep, twin_ep = f"tcp/127.0.0.1:{p_bridge}", f"tcp/127.0.0.1:{p_twin}"
    twin_session = open_session(ZenohOptions(listen=(twin_ep,)))
    bridge = BridgeProcess(listen=bridge_ep, connect=twin_ep)
    gcs_session = open_session(ZenohOptions(connect=(bridge_ep,)))
    twin = TwinPeer(twin_session)
    gcs = GroundStation(gcs_session)
    try:
        warm_end = time.monotonic() + 10.0
        while gcs.round_trip(0.2) is None:  # until the three are joined and the twin alive
            if time.monotonic() > warm_end:
                raise RuntimeError("no COMMAND_ACK through the bridge within 10 s")
        for _ in range(20):
            gcs.round_trip()
        rng = np.random.default_rng(1)
        rtts, lost = [], 0
        for _ in range(commands):
            r = gcs.round_trip()
            if r is None:
                lost += 1
            else:
                rtts.append(r)
            time.sleep(float(rng.uniform(0.001, 0.01)))  # no phase lock with the ticks
        base_fps = frames_per_s(direction="down")
        at_rate = _throughput(twin, gcs, bridge, RATE_TARGET_X * base_fps, seconds)
        flat = _throughput(twin, gcs, bridge, CEILING_X * base_fps, min(seconds, 2.0))
    finally:
        gcs.close()
        twin.close()
        bridge.stop()
        gcs_session.close()
        twin_session.close()
    return _report(rtts, lost, gcs.command(), at_rate, flat, base_fps)


def _report(
    rtts: list[float],
    lost: int,
    cmd_frame: bytes,
    at_rate: dict[str, float],
    flat: dict[str, float],
    base_fps: float,
) -> dict[str, Any]:
    ack_len = len(MavCodec().encode(dialect.MAVLink_command_ack_message(400, 0)))
    air = {r: modelled_air_time_s(len(cmd_frame), ack_len, LinkConfig(air_rate_bps=r))
           for r in AIR_RATES_BPS}  # fmt: skip
    a = np.asarray(rtts) if rtts else np.asarray([np.inf])
    p50, p99 = float(np.percentile(a, 50)), float(np.percentile(a, 99))
    air250 = air[250_000]
    lat_ok = p99 < LATENCY_TARGET_S and lost == 0
    target_fps = RATE_TARGET_X * base_fps
    fps_ok = at_rate["routed_fps"] >= 0.99 * target_fps and at_rate["delivered_fraction"] > 0.99
    cpu_ok = at_rate["cpu_cores"] < CPU_TARGET
    mark = {True: "ok", False: "MISSED"}
    lines = [
        "bench bridge: ground station -> bridge (own process) -> twin peer (firmware core) "
        "and back, real Zenoh on tcp/127.0.0.1, peer mode, multicast scouting off",
        f"  command round trip ({len(rtts)} commands, {lost} lost): p50 {p50 * 1e3:.2f} ms, "
        f"p99 {p99 * 1e3:.2f} ms beyond the air time "
        f"(target < {LATENCY_TARGET_S * 1e3:.0f} ms: {p99 / LATENCY_TARGET_S:.2f}x, "
        f"{mark[lat_ok]})",
        f"  modelled NRF24 air time of it ({len(cmd_frame)} B up in ACK payloads, {ack_len} B "
        f"ack down): {air250 * 1e3:.2f} ms at 250 kbps, {air[1_000_000] * 1e3:.2f} ms at "
        f"1 Mbps, {air[2_000_000] * 1e3:.2f} ms at 2 Mbps; end to end at 250 kbps p99 "
        f"~{(p99 + air250) * 1e3:.1f} ms",
        f"  routed at 10x the default telemetry ({target_fps:.0f} frames/s asked): "
        f"{at_rate['routed_fps']:.0f} frames/s ({at_rate['routed_fps'] / base_fps:.1f}x, "
        f"{100 * at_rate['delivered_fraction']:.1f} % delivered, {mark[fps_ok]}), bridge CPU "
        f"{at_rate['cpu_cores']:.2f} core (target < {CPU_TARGET}: "
        f"{at_rate['cpu_cores'] / CPU_TARGET:.2f}x, {mark[cpu_ok]})",
        f"  headroom, {CEILING_X:.0f}x offered ({flat['offered_fps']:.0f} frames/s): "
        f"{flat['routed_fps']:.0f} frames/s routed ({flat['routed_fps'] / base_fps:.0f}x, "
        f"{100 * flat['delivered_fraction']:.1f} % delivered) at {flat['cpu_cores']:.2f} core",
    ]
    return {
        "latency": {
            "commands": len(rtts), "lost": lost, "p50_s": p50, "p99_s": p99,
            "max_s": float(a.max()), "target_p99_s": LATENCY_TARGET_S, "pass": lat_ok,
        },
        "air_time_s": {str(r): t for r, t in air.items()},
        "command_bytes": len(cmd_frame),
        "ack_bytes": ack_len,
        "default_telemetry_fps": base_fps,
        "at_10x": {**at_rate, "target_fps": target_fps, "pass": fps_ok and cpu_ok},
        "at_100x": flat,
        "all_pass": lat_ok and fps_ok and cpu_ok,
        "lines": lines,
    }  # fmt: skip


def _serve(listen: str, connect: str) -> int:
    """The bridge process: a Bridge on the twin endpoint until stdin closes or SIGTERM."""
    from bridge.core import Bridge
    from bus.session import ZenohOptions, open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(ZenohOptions(listen=(listen,), connect=(connect,)))
    bridge = Bridge(session, ROVER, "twin")
    bridge.start()
    print("ready", flush=True)
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    stop.wait()
    bridge.stop()
    session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m spherebench.bench.bridge --serve``: the bench's bridge process."""
    p = argparse.ArgumentParser(description="the bridge process of spherebench bench bridge")
    p.add_argument("--serve", action="store_true", required=True)
    p.add_argument("--listen", required=True)
    p.add_argument("--connect", required=True)
    args = p.parse_args(argv)
    return _serve(args.listen, args.connect)


if __name__ == "__main__":
    raise SystemExit(main())


def cmd_bench_bridge(args: argparse.Namespace) -> int:
    """``spherebench bench bridge``: command latency and routed frames/s through the bridge on
    loopback Zenoh; exit 1 when a target is missed."""
    if args.seconds <= 0:
        raise ScenarioError(f"--seconds must be > 0, got {args.seconds}")
    if args.commands < 1:
        raise ScenarioError(f"--commands must be >= 1, got {args.commands}")
    report = bench_bridge(seconds=args.seconds, commands=args.commands)
    emit(report, args.json)
    return 0 if report["all_pass"] else 1


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Add ``bridge`` to the ``bench`` subparsers."""
    bb = bsub.add_parser("bridge", help="command latency and frames/s through the Zenoh bridge")
    bb.add_argument("--seconds", type=float, default=3.0, help="length of the throughput run")
    bb.add_argument("--commands", type=int, default=300, help="commands timed for latency")
    bb.add_argument("--json", action="store_true", help="print the report as JSON")
    bb.set_defaults(func=cmd_bench_bridge)
