"""A USB radio gateway in software: speaks the gateway framing (docs/gateway.md) on a pty, so
the serial endpoint can be tested, and tried by hand, with a real peer on the far side.

    ground station -> bridge -> SerialEndpoint --pty--> GatewayEmulator --Nrf24Link--> rover

The emulator does what firmware/gateway/ does on the Arduino: payload frames from the host
become the ground end's ACK payloads, payloads from the air become payload frames, and a
status frame goes out every STATUS_PERIOD_S with the radio's counters. The air is the NRF24
link model (protocol.nrf24, paced by the wall clock) and the rover is the host-built firmware
core (sim.firmware.FirmwareCore) ticking at its period on synthetic sensor inputs: level,
still, a 29 V pack. Anything else with ``tick_s`` and ``step(rx, now) -> tx`` can stand in.

Faults, for tests: ``silent`` (a hung gateway: reads and writes nothing), ``unplug()`` (the
pty goes away, as a USB device does) and ``replug()`` (a new pty behind the same path: the
emulator publishes its port as a symlink, like udev's /dev/serial/by-id/ names).

    python -m sim.gateway_emulator --link /tmp/spherebench-gateway [--loss 0.1]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import threading
import time
import tty
from pathlib import Path
from typing import Protocol

from protocol.gateway_framing import (
    STATUS_PERIOD_S,
    FrameDecoder,
    FrameEncoder,
    GatewayStatus,
    PayloadFrame,
)
from protocol.nrf24 import GilbertElliott, IndependentLoss, LinkConfig, Nrf24Link

LEVEL_STILL_I16 = (0, 0, 0, 0, 0, 8192, 0, 0, 0, 0, 0, 8192)
"""Both IMUs level and still: gyro 0, accel +1 g on z (8192 LSB/g)."""
PACK_29V_ADC = (742, 512)
"""ADC codes of a 29 V pack at rest (divider 1/8, 4.89 mV/code; current sensor at 2.5 V)."""
MAX_CATCH_UP_TICKS = 10
"""Rover ticks run at once after a stall before the emulator lets the rover's clock slip."""
OUT_LIMIT_BYTES = 8192


class RoverPeer(Protocol):
    """The rover on the far side of the air link."""

    tick_s: float

    def step(self, rx: bytes, now: float) -> bytes:
        """One control period at ``now`` (s): ``rx`` arrived by the radio; returns what the
        rover's radio sends."""
        ...


class FirmwareRover:
    """The firmware core (the C source of the Arduino Mega, built for the host) on synthetic
    sensors: both IMUs level and still, encoders at 0, a 29 V pack drawing nothing."""

    def __init__(self) -> None:
        from sim.firmware import FirmwareCore

        self.core = FirmwareCore()
        self.tick_s = self.core.tick_s
        self.core.inputs_i16[:] = LEVEL_STILL_I16
        self.core.adc[:] = PACK_29V_ADC

    def step(self, rx: bytes, now: float) -> bytes:
        """One tick of the core at ``now`` (s) with ``rx`` fed to its radio side first."""
        core = self.core
        t_us = round(now * 1e6) & 0xFFFFFFFF
        core.t_us[0] = t_us
        if rx:
            core.link_rx(rx, t_us)
        core.tick(adc_fresh=True)
        return core.link_tx(t_us)


class GatewayEmulator:
    """The gateway and the rover behind it, in a thread. ``port`` is the path to open."""

    def __init__(
        self,
        link_path: Path,
        rover: RoverPeer | None = None,
        link: Nrf24Link | None = None,
        status_period_s: float = STATUS_PERIOD_S,
    ) -> None:
        """``link_path``: where the pty's symlink goes; ``rover``: default FirmwareRover;
        ``link``: default a lossless 250 kbps Nrf24Link."""
        self.link_path = Path(link_path)
        self.rover: RoverPeer = rover if rover is not None else FirmwareRover()
        self.link = link if link is not None else Nrf24Link(LinkConfig())
        self.status_period_s = status_period_s
        self.silent = False
        self._master: int | None = None
        self._slave: int | None = None
        self._decoder = FrameDecoder()
        self._encoder = FrameEncoder()
        self._out = bytearray()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        self.host_payloads = 0
        self.frames_to_host = 0
        self.bytes_to_host_dropped = 0
        self.rover_ticks = 0
        self.fault = ""

    @property
    def port(self) -> str:
        """The port name for SerialEndpoint: the symlink."""
        return str(self.link_path)

    def now(self) -> float:
        """Emulator time, s since start (the link model's and the rover's clock)."""
        return time.monotonic() - self._t0

    # --- the pty -------------------------------------------------------------------------

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing: a byte pipe, as a USB CDC device is
        os.set_blocking(master, False)
        tmp = self.link_path.with_name(self.link_path.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(os.ttyname(slave))
        os.replace(tmp, self.link_path)
        self._decoder = FrameDecoder()
        self._encoder = FrameEncoder()
        self._out.clear()
        self._master, self._slave = master, slave

    def unplug(self) -> None:
        """The USB device goes away: the pty closes and its name disappears."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None
            with contextlib.suppress(FileNotFoundError):
                self.link_path.unlink()

    def replug(self) -> None:
        """The device comes back (a new pty behind the same name); the gateway reboots."""
        with self._lock:
            self._plug()

    def inject_to_host(self, raw: bytes) -> None:
        """Put ``raw`` on the line to the host between two frames (line noise, a confused
        gateway): the host must count it and drop it."""
        with self._lock:
            self._out += raw

    # --- running -------------------------------------------------------------------------

    def start(self) -> GatewayEmulator:
        """Create the pty and run the gateway and rover in a thread."""
        self._t0 = time.monotonic()
        with self._lock:
            self._plug()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="gateway-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and remove the pty and its name."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.unplug()

    def __enter__(self) -> GatewayEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        tick = self.rover.tick_s
        next_tick = next_status = 0.0
        try:
            while not self._stop.is_set():
                now = self.now()
                self._read_host(min(next_tick, next_status) - now)
                now = self.now()
                ran = 0
                while now >= next_tick and ran < MAX_CATCH_UP_TICKS:
                    self._rover_tick(next_tick)
                    next_tick += tick
                    ran += 1
                if now >= next_tick:
                    next_tick = now + tick  # stalled: the rover's clock slips, never bursts
                self._air_to_host(now)
                if now >= next_status:
                    next_status += self.status_period_s
                    if not self.silent:
                        with self._lock:
                            self._out += self._encoder.status(self.gateway_status(now))
                self._write_host()
        except Exception as exc:  # reported by tests instead of a dead thread
            self.fault = f"{type(exc).__name__}: {exc}"
            raise

    def _read_host(self, timeout_s: float) -> None:
        master = self._master
        wait = max(0.0, min(timeout_s, 0.002))
        if master is None or self.silent:
            time.sleep(wait)
            return
        try:
            ready, _, _ = select.select([master], [], [], wait)
            data = os.read(master, 4096) if ready else b""
        except (OSError, ValueError):
            return
        now = self.now()
        for frame in self._decoder.feed(data):
            if isinstance(frame, PayloadFrame):
                self.host_payloads += 1
                self.link.ground.write(frame.data, now)

    def _rover_tick(self, t: float) -> None:
        rx = self.link.rover.read(max(t, self.link.now))
        tx = self.rover.step(rx, t)
        self.rover_ticks += 1
        if tx:
            self.link.rover.write(tx, max(t, self.link.now))

    def _air_to_host(self, now: float) -> None:
        arrivals = self.link.ground.receive(max(now, self.link.now))
        if not arrivals or self.silent or self._master is None:
            return
        with self._lock:
            for a in arrivals:
                self._out += self._encoder.payload(a.data)
                self.frames_to_host += 1

    def _write_host(self) -> None:
        with self._lock:
            master = self._master
            if master is None or not self._out:
                self._out.clear()
                return
            try:
                n = os.write(master, self._out)
            except BlockingIOError:
                n = 0
            except OSError:
                return
            del self._out[:n]
            if len(self._out) > OUT_LIMIT_BYTES:  # nobody reads the port: the USB chip drops
                self.bytes_to_host_dropped += len(self._out)
                self._out.clear()

    def gateway_status(self, now: float) -> GatewayStatus:
        """The status frame a PRX gateway would send, from the link model's counters."""
        g, r = self.link.ground, self.link.rover
        d = self._decoder.stats()
        return GatewayStatus(
            flags=0x01,
            max_payload=self.link.config.max_ack_payload,
            queue_free_pct=g.radio_status().txbuf,
            link_quality=g.link_quality(),
            uptime_ms=round(now * 1000) & 0xFFFFFFFF,
            rx_packets=r.stats.delivered & 0xFFFFFFFF,
            tx_packets=g.stats.packets & 0xFFFFFFFF,
            retries=g.stats.retried & 0xFFFFFFFF,
            max_rt=g.stats.lost & 0xFFFFFFFF,
            fifo_drops=g.stats.writes_dropped & 0xFFFFFFFF,
            rx_overflows=0,
            host_bad_frames=d.bad_frames & 0xFFFF,
        )


def main(argv: list[str] | None = None) -> int:
    """Run an emulated gateway (firmware core behind a modelled NRF24 link) until Ctrl-C."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--link", default="/tmp/spherebench-gateway", help="symlink to the pty")
    p.add_argument("--loss", type=float, default=0.0, help="packet loss on air, 0..1")
    p.add_argument("--burst", type=float, default=1.0, help="mean loss burst, packets")
    p.add_argument("--air-rate", type=int, default=250_000, help="bit/s")
    args = p.parse_args(argv)
    loss = (
        GilbertElliott.bursts(args.loss, args.burst)
        if args.burst > 1
        else IndependentLoss(args.loss)
    )
    link = Nrf24Link(LinkConfig(air_rate_bps=args.air_rate), loss, seed=1)
    emu = GatewayEmulator(Path(args.link), link=link).start()
    print(f"gateway emulator: serial:{emu.port} ({os.readlink(emu.port)}); Ctrl-C stops")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
