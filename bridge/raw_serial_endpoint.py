"""``serial-raw:PORT[@BAUD]``: the rover's own MAVLink serial port, bytes as they are.

What a rover on a USB-serial cable looks like (the Arduino Mega's USB port is its UART0), what a
transparent telemetry radio (a SiK pair) looks like, and what the AVR firmware's UART0 build
looks like in simavr on a pty (firmware/avr/simavr_pty.c): MAVLink v2 frames both ways with no
framing of the line's own. The ground station's bytes are written as they come; the rover's are
passed on as they arrive.

Port handling is the serial gateway's (bridge.serial_endpoint.SerialEndpoint: a reader thread
owns the port, reopens a lost one every RECONNECT_S, one-line open errors), and so is the
liveness rule, with the rover's own frames as the sign of life: alive while a MAVLink frame
with a valid CRC came from the port within ALIVE_S (1 s; the firmware sends HEARTBEAT at 1 Hz
and telemetry at 25 Hz). While not alive the ground station's bytes are dropped and counted, not
queued: an Arduino that the open just reset (DTR) spends its first second in the bootloader,
and a command must never reach the rover seconds late. No RADIO_STATUS is made up: there is no
radio here to report on (a SiK radio sends its own, in band).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, ClassVar

from bridge.endpoint import EndpointContext, EndpointSpec
from bridge.serial_endpoint import OUT_LIMIT_BYTES, RX_LIMIT_BYTES, SerialEndpoint
from protocol.codec import MavCodec


class RawSerialEndpoint(SerialEndpoint):
    """The rover's MAVLink serial port (pyserial), no gateway framing."""

    DEVICE: ClassVar[str] = "the rover's USB-serial cable"

    def __init__(
        self,
        spec: EndpointSpec,
        context: EndpointContext,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``clock``: monotonic seconds for liveness."""
        super().__init__(spec, context, clock=clock, radio_status_period_s=0.0)
        self._codec = MavCodec()  # checks the rover's frames for liveness; delivers nothing
        self.counters = dict.fromkeys(
            (
                "bytes_in", "frames_in", "bytes_out", "sends_dropped", "bytes_dropped",
                "rx_overflow_bytes", "port_losses", "reconnects",
            ),
            0,
        )  # fmt: skip

    def send(self, data: bytes) -> None:
        """Write ``data`` to the rover; dropped (counted) unless it is alive."""
        if not data:
            return
        if not self.alive():
            self._drop(len(data))
            return
        with self._lock:
            if len(self._out) + len(data) > OUT_LIMIT_BYTES:
                self._drop(len(data))
                return
            self._out += data
            self.counters["bytes_out"] += len(data)
            self._flush_locked()

    def poll(self) -> bytes:
        """The rover's bytes since the last poll, as they came off the line."""
        with self._lock:
            self._flush_locked()
            data = bytes(self._rx)
            self._rx.clear()
        return data

    def status(self) -> dict[str, Any]:
        """Port state and serial-line counters (the MAVLink frames seen, checked by CRC)."""
        c = self._codec.stats()
        return {
            **self.port_status(),
            "serial_line": {
                "frames_ok": c.frames_ok,
                "bad_crc": c.bad_crc,
                "unknown_msgid": c.unknown_msgid,
                "garbage_bytes": c.garbage_bytes,
            },
        }

    def _on_open(self, ser: Any) -> None:
        """A port just (re)opened: parse from scratch (nothing is written: the line has no
        framing of its own to reset)."""
        self._codec = MavCodec()

    def _on_bytes(self, chunk: bytes) -> None:
        frames = self._codec.feed(chunk)
        if frames:
            self._last_heard = self._clock()
            self.counters["frames_in"] += len(frames)
        with self._lock:
            self._rx += chunk
            if len(self._rx) > RX_LIMIT_BYTES:
                extra = len(self._rx) - RX_LIMIT_BYTES
                del self._rx[:extra]
                self.counters["rx_overflow_bytes"] += extra
        self.counters["bytes_in"] += len(chunk)
        self.context.wakeup()
