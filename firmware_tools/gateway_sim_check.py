"""The gateway's flashable ELF alive in simavr: it boots, reports on its UART in the bridge's
framing and takes the host's frames, with no radio on the SPI bus.

    make -C firmware/gateway sim-check
    python3 -m uv run --frozen python -m firmware_tools.gateway_sim_check \
        firmware/gateway/build/gateway.elf [--simavr firmware/build/host/simavr_pty]
        [--reports 12] [--timeout 30]

Runs the ELF in simavr_pty as an ATmega328P at 16 MHz (flat out, UART0 on a pty), opens the
pty as the serial endpoint would (one 0x00 to flush), sends one good PAYLOAD frame and one
with a broken CRC, and decodes everything the gateway writes with protocol.gateway_framing until
--reports STATUS frames arrived. Checks, from docs/gateway.md and gateway_core.h (never from a
previous run): only STATUS frames (no rover on the air), none rejected, sequence numbers
consecutive, version 1, radio_ok clear (no chip answers), max_payload 32, uptime exactly
GW_STATUS_PERIOD_MS apart, link_quality 255 (nothing received), and once the host's frames were
in: host_bad_frames 1 (the broken one) and max_rt 1 (the good one, dropped: no rover heard for
GW_STALE_MS). Then the bridge's own serial endpoint (bridge/serial_endpoint.py) opens the same
pty: the gateway must be alive to it, the payload it sends must come back counted in the
gateway's max_rt, and its RADIO_STATUS must say what docs/gateway.md maps the report to (rssi 255,
txbuf 100, fixed 0, rxerrors at least max_rt). Prints one JSON line; exits 0 when every check
holds, 1 when one fails or the gateway never reports (--timeout s of wall time), 2 when the
ELF or the harness is missing.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import subprocess
import sys
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.endpoint import EndpointContext, make_endpoint
from firmware_tools.simavr_pty import HARNESS
from protocol.gateway_framing import (
    MAX_PAYLOAD,
    STATUS_VERSION,
    FrameDecoder,
    FrameEncoder,
    GatewayStatus,
    PayloadFrame,
    StatusFrame,
    encode_frame,
)

STATUS_PERIOD_MS = 100
"""GW_STATUS_PERIOD_MS (gateway_core.h)."""


class SimCheckError(Exception):
    """A missing ELF or harness: one line naming it and the fix."""


@dataclass
class Observed:
    """What the host saw: the reports (seq, status) in order, how many had come when the host
    wrote its frames, the PAYLOAD frames and the frames the host's decoder rejected."""

    statuses: list[tuple[int, GatewayStatus]] = field(default_factory=list)
    sent_at: int = -1
    payloads: int = 0
    bad_frames: int = 0
    endpoint: dict[str, Any] = field(default_factory=dict)
    """The bridge's serial endpoint on the same pty afterwards: its status when the gateway's
    report counted the payload the endpoint sent, or the last one seen."""


def broken_frame() -> bytes:
    """A PAYLOAD frame whose CRC is wrong (its last CRC byte flipped before COBS)."""
    good = bytearray(encode_frame(0x01, 1, b"\x55\xaa"))
    good[-2] ^= 0x01  # the CRC's high byte: never 0 before or after, so COBS stays valid
    return bytes(good)


def check(seen: Observed, reports: int) -> list[str]:
    """The problems with what the host saw (empty: the gateway is alive and as specified)."""
    problems = []
    if len(seen.statuses) < reports:
        problems.append(f"{len(seen.statuses)} STATUS frames, {reports} expected")
    if seen.payloads:
        problems.append(f"{seen.payloads} PAYLOAD frames with no rover on the air")
    if seen.bad_frames:
        problems.append(f"{seen.bad_frames} frames from the gateway rejected by the host")
    for (seq0, s0), (seq1, s1) in zip(seen.statuses, seen.statuses[1:], strict=False):
        if seq1 != (seq0 + 1) % 256:
            problems.append(f"sequence {seq0} then {seq1}")
        if s1.uptime_ms - s0.uptime_ms != STATUS_PERIOD_MS:
            problems.append(f"uptime {s0.uptime_ms} then {s1.uptime_ms} ms")
        if s1.host_bad_frames < s0.host_bad_frames or s1.max_rt < s0.max_rt:
            problems.append("a counter went down")
    want = {
        "version": STATUS_VERSION, "flags": 0, "max_payload": MAX_PAYLOAD, "link_quality": 255,
        "rx_packets": 0, "tx_packets": 0, "fifo_drops": 0, "rx_overflows": 0,
    }  # fmt: skip
    for _, s in seen.statuses:
        for name, value in want.items():
            if getattr(s, name) != value:
                problems.append(f"{name} {getattr(s, name)}, {value} expected (no radio)")
    before = [s for _, s in seen.statuses[: max(seen.sent_at, 0)]]
    if seen.sent_at < 0:
        problems.append("the host's frames never went in")
    elif any(s.host_bad_frames or s.max_rt for s in before):
        problems.append("counters moved before the host wrote anything")
    elif seen.statuses:
        last = seen.statuses[-1][1]
        if (last.host_bad_frames, last.max_rt) != (1, 1):
            problems.append(
                f"host_bad_frames {last.host_bad_frames}, max_rt {last.max_rt}: 1 and 1 "
                "expected (one broken frame, one payload with no rover to take it)"
            )
    problems += check_endpoint(seen.endpoint)
    return sorted(set(problems))


def check_endpoint(st: dict[str, Any]) -> list[str]:
    """The problems with the serial endpoint's view of the gateway (docs/gateway.md, "What
    the ground station sees"): alive, its payload taken and counted, RADIO_STATUS as the
    report says."""
    if not st:
        return ["the serial endpoint never heard the gateway"]
    problems = []
    gw, radio = st.get("gateway") or {}, st.get("radio_status") or {}
    if not st.get("alive"):
        problems.append("the serial endpoint does not see the gateway alive")
    if st.get("payloads_out") != 1 or gw.get("max_rt") != 2:
        problems.append(
            f"endpoint sent {st.get('payloads_out')} payloads, gateway max_rt "
            f"{gw.get('max_rt')}: 1 and 2 expected (its payload, dropped: no rover)"
        )
    want = {"rssi": 255, "remrssi": 255, "noise": 255, "remnoise": 255, "txbuf": 100, "fixed": 0}
    for name, value in want.items():
        if radio.get(name) != value:
            problems.append(f"RADIO_STATUS {name} {radio.get(name)}, {value} expected")
    if radio.get("rxerrors", 0) < gw.get("max_rt", 0):
        problems.append("RADIO_STATUS rxerrors below the gateway's max_rt")
    return problems


def run(elf: Path, simavr: Path, reports: int, timeout_s: float) -> Observed:
    """Run the ELF in simavr_pty, talk to it as the host does and collect its frames."""
    if not elf.is_file():
        raise SimCheckError(f"no gateway ELF at {elf}: build it with make -C firmware/gateway avr")
    if not os.access(simavr, os.X_OK):
        raise SimCheckError(
            f"no simavr harness at {simavr}: make -C firmware build/host/simavr_pty"
        )
    cmd = [str(simavr), "-m", "atmega328p", "-s", "0", "-p", "3600", str(elf)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    fd = -1
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        tag, _, rest = line.partition(" ")
        if tag != "SIMAVR_PTY":
            raise SimCheckError(f"simavr_pty did not start ({line.strip() or 'no output'})")
        fd = os.open(json.loads(rest)["pty"], os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(fd)
        seen = _talk(fd, reports, timeout_s)
        os.close(fd)
        fd = -1
        seen.endpoint = _endpoint(json.loads(rest)["pty"], timeout_s)
        return seen
    finally:
        if fd >= 0:
            os.close(fd)
        proc.terminate()
        proc.wait(timeout=10)


def _talk(fd: int, reports: int, timeout_s: float) -> Observed:
    dec = FrameDecoder()
    seen = Observed()
    sel = selectors.DefaultSelector()
    sel.register(fd, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    # collect `reports`, and at least 3 once the gateway counted the host's frames (reports
    # already on their way when the frames went in show the old counters)
    while time.monotonic() < deadline:
        counted = [s for _, s in seen.statuses[max(seen.sent_at, 0) :] if s.host_bad_frames]
        if len(seen.statuses) >= reports and len(counted) >= 3:
            break
        if not sel.select(timeout=0.5):
            continue
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            continue
        for frame in dec.feed(data):
            if isinstance(frame, StatusFrame):
                seen.statuses.append((frame.seq, frame.status))
            elif isinstance(frame, PayloadFrame):
                seen.payloads += 1
        if len(seen.statuses) >= 2 and seen.sent_at < 0:
            # the gateway is up: the host's flush, one good frame, one broken one
            os.write(fd, b"\x00" + FrameEncoder().payload(b"\x01\x02\x03") + broken_frame())
            seen.sent_at = len(seen.statuses)
    seen.bad_frames = dec.stats().bad_frames
    return seen


def _endpoint(pty: str, timeout_s: float) -> dict[str, Any]:
    """The bridge's serial endpoint on the pty: wait for the gateway's report, send one
    payload, wait for the report that counts it (max_rt 2); its status then (or at timeout)."""
    ep = make_endpoint(f"serial:{pty}", EndpointContext("sim-check"))
    ep.open()
    try:
        deadline = time.monotonic() + timeout_s
        sent = False
        st: dict[str, Any] = {}
        while time.monotonic() < deadline:
            ep.poll()
            st = ep.status()
            if not sent and st["alive"] and st["gateway"]:
                ep.send(b"\xfd\x09")  # 2 bytes of a MAVLink frame: one payload
                sent = True
            if sent and (st["gateway"] or {}).get("max_rt", 0) >= 2:
                break
            time.sleep(0.02)
        return st
    finally:
        ep.close()


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("elf", type=Path)
    ap.add_argument("--simavr", type=Path, default=HARNESS)
    ap.add_argument("--reports", type=int, default=12, help="STATUS frames to collect (>= 4)")
    ap.add_argument("--timeout", type=float, default=30.0, help="s of wall time at most")
    args = ap.parse_args(argv)
    if args.reports < 4 or args.timeout <= 0:
        print("sim_check: --reports must be >= 4 and --timeout > 0", file=sys.stderr)
        return 2
    try:
        seen = run(args.elf, args.simavr, args.reports, args.timeout)
    except SimCheckError as exc:
        print(f"sim_check: {exc}", file=sys.stderr)
        return 2
    problems = check(seen, args.reports)
    last = seen.statuses[-1][1] if seen.statuses else None
    print(json.dumps({
        "elf": str(args.elf), "reports": len(seen.statuses), "ok": not problems,
        "problems": problems, "last_status": last.__dict__ if last else None,
        "endpoint": {k: seen.endpoint.get(k) for k in ("alive", "payloads_out", "radio_status")},
    }))  # fmt: skip
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
