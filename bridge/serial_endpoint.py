"""``serial:PORT[@BAUD]``: the real rover through a USB radio gateway (docs/gateway.md).

The ground station's bytes are cut into NRF24 payloads of at most 32 bytes (or the smaller
size the gateway announces), one gateway frame each; the rover's byte stream is the payloads
of the gateway's frames, in order. The gateway reports its radio counters STATUS_PERIOD_S
(0.1 s); the endpoint is alive while it hears the gateway within ALIVE_S (1 s), and once a
second it hands the ground station a MAVLink RADIO_STATUS built from those counters (the SiK
convention: system id 51, component MAV_COMP_ID_TELEMETRY_RADIO).

A reader thread owns the port: it decodes frames as they arrive (waking the bridge), and when
the port fails (USB unplugged) it closes it, reports the loss in ``status`` and reopens the
same name every RECONNECT_S until it is back (a udev /dev/serial/by-id/ name survives a
replug). Nothing here raises into the bridge after ``open``; ``open`` itself raises
EndpointError with one line naming the port and the fix.

While the gateway is not alive the ground station's bytes are dropped and counted, not queued:
a command must never reach the rover seconds late, and a freshly opened Arduino spends its
first second in the bootloader (opening the port resets it through DTR).
"""

from __future__ import annotations

import errno
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any, ClassVar

from bridge.endpoint import Endpoint, EndpointContext, EndpointError, EndpointSpec
from protocol.codec import MavCodec, dialect
from protocol.gateway_framing import (
    MAX_PAYLOAD,
    FrameDecoder,
    FrameEncoder,
    GatewayStatus,
    PayloadFrame,
    StatusFrame,
)
from protocol.nrf24 import UINT8_UNKNOWN, RadioStatus

ALIVE_S = 1.0
"""The gateway is alive while a valid frame from it came within this, s."""
RECONNECT_S = 0.5
"""Retry period for reopening a lost port, s."""
READ_TIMEOUT_S = 0.02
"""Longest a read waits in the reader thread (bounds close() and reconnect latency), s."""
RADIO_STATUS_PERIOD_S = 1.0
OUT_LIMIT_BYTES = 4096
"""Host -> gateway bytes buffered when the port cannot take them at once."""
RX_LIMIT_BYTES = 65536
"""Rover bytes kept for a bridge that does not poll; beyond this the oldest go."""
LOCAL_RADIO_SYSTEM_ID = 51
"""System id of a ground radio's own RADIO_STATUS (SiK radios use '3' = 51)."""


class FrameBoundaries:
    """Where MAVLink v2 frames end in a byte stream, from their headers alone (no CRC, no
    decode): lets the endpoint splice its own RADIO_STATUS between two of the rover's frames,
    never inside one that spans two NRF24 payloads."""

    def __init__(self) -> None:
        self._need = 0  # bytes left of the frame in progress
        self._hdr = bytearray()  # the first bytes of a header split across calls

    def last_boundary(self, data: bytes | bytearray) -> int | None:
        """Feed ``data``; the largest offset in 0..len(data) where no frame is in progress
        (before an STX or after a frame's last byte), or None if there is none."""
        n, i = len(data), 0
        last = 0 if self._need == 0 and not self._hdr else None
        while i < n:
            if self._need:
                take = min(self._need, n - i)
                i += take
                self._need -= take
                if not self._need:
                    last = i
                continue
            if not self._hdr:
                j = data.find(0xFD, i)
                if j < 0:
                    return n  # between frames: whatever this is, a frame may go after it
                last, i = j, j
            take = data[i : i + 3 - len(self._hdr)]
            self._hdr += take
            i += len(take)
            if len(self._hdr) < 3:
                break
            self._need = 12 + self._hdr[1] + (13 if self._hdr[2] & 0x01 else 0) - 3
            self._hdr.clear()
        return last


def open_error_line(
    port: str, exc: BaseException, kind: str = "serial", device: str = "the radio gateway"
) -> str:
    """One line for a port that does not open: what went wrong and what to do. ``kind``: the
    endpoint kind the line names; ``device``: what the user plugs in."""
    code = getattr(exc, "errno", None)
    if not isinstance(code, int) and exc.args and isinstance(exc.args[0], int):
        code = exc.args[0]
    text = str(exc)
    where = f"{kind}:{port}"
    if code == errno.ENOENT or "No such file" in text or "FileNotFound" in text:
        return (
            f"{where}: no such port - plug {device} in, or check the name "
            "(ls /dev/serial/by-id/ /dev/ttyUSB* /dev/ttyACM*)"
        )
    if code in (errno.EACCES, errno.EPERM):
        return (
            f"{where}: permission denied - add your user to the dialout group "
            "(sudo usermod -aG dialout $USER, then log in again)"
        )
    if code in (errno.EBUSY, errno.EAGAIN) or "lock" in text.lower():
        return f"{where}: in use by another program - close it (serial monitor, another bridge)"
    return f"{where}: cannot open ({text.splitlines()[0] if text else type(exc).__name__})"


class SerialEndpoint(Endpoint):
    """The USB radio gateway on a serial port (pyserial)."""

    calls_wakeup = True
    """The reader thread wakes the bridge when rover bytes arrive and when alive() changes."""
    DEVICE: ClassVar[str] = "the radio gateway"
    """What the user plugs in, for one-line errors."""

    def __init__(
        self,
        spec: EndpointSpec,
        context: EndpointContext,
        *,
        clock: Callable[[], float] = time.monotonic,
        radio_status_period_s: float = RADIO_STATUS_PERIOD_S,
    ) -> None:
        """``clock``: monotonic seconds for liveness and the RADIO_STATUS period;
        ``radio_status_period_s``: 0 turns the injected RADIO_STATUS off."""
        super().__init__(spec, context)
        self.port_name: str = str(spec.args["port"])
        self.baud: int = int(spec.args.get("baud", 115_200))
        self._where = f"{spec.kind}:{self.port_name}"
        self._clock = clock
        self._status_period = radio_status_period_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ser: Any = None
        self._serial_mod: Any = None
        self._decoder = FrameDecoder()
        self._encoder = FrameEncoder()
        self._mav = MavCodec(LOCAL_RADIO_SYSTEM_ID, dialect.MAV_COMP_ID_TELEMETRY_RADIO)
        self._rx = bytearray()
        self._out = bytearray()
        self._last_heard: float | None = None
        self._gateway: GatewayStatus | None = None
        self._next_radio_status = 0.0
        self._boundaries = FrameBoundaries()
        self._last_error: str | None = None
        self._lost_at: float | None = None
        self.counters = dict.fromkeys(
            (
                "payloads_in", "bytes_in", "payloads_out", "bytes_out", "sends_dropped",
                "bytes_dropped", "rx_overflow_bytes", "port_losses", "reconnects",
                "status_frames", "radio_status_sent",
            ),
            0,
        )  # fmt: skip

    # --- Endpoint ------------------------------------------------------------------------

    def open(self) -> None:
        """Open PORT at BAUD and start the reader; EndpointError (one line) if it fails."""
        try:
            import serial
        except ModuleNotFoundError:
            raise EndpointError(
                f"{self._where}: pyserial is not installed (run `python3 -m uv sync`)"
            ) from None
        self._serial_mod = serial
        self._stop.clear()
        ser = self._try_open()
        if ser is None:
            raise EndpointError(self._last_error or f"{self._where}: cannot open")
        with self._lock:
            self._ser = ser
        self._thread = threading.Thread(target=self._reader, name=self._where, daemon=True)
        self._thread.start()

    def send(self, data: bytes) -> None:
        """Frame ``data`` into payloads for the gateway; dropped (counted) unless it is alive."""
        if not data:
            return
        if not self.alive():
            self._drop(len(data))
            return
        max_payload = self._gateway.max_payload if self._gateway else MAX_PAYLOAD
        max_payload = max(1, min(MAX_PAYLOAD, max_payload))
        with self._lock:
            if len(self._out) + len(data) * 2 > OUT_LIMIT_BYTES:
                self._drop(len(data))
                return
            self._out += self._encoder.chop(data, max_payload)
            self.counters["payloads_out"] += -(-len(data) // max_payload)
            self.counters["bytes_out"] += len(data)
            self._flush_locked()

    def poll(self) -> bytes:
        """The rover's bytes since the last poll, with a RADIO_STATUS spliced in between two of
        its frames when one is due."""
        with self._lock:
            self._flush_locked()
            data = bytes(self._rx)
            self._rx.clear()
        cut = self._boundaries.last_boundary(data)
        if (
            cut is not None
            and self._status_period > 0
            and self._gateway is not None
            and self.alive()
            and self._clock() >= self._next_radio_status
        ):
            self._next_radio_status = self._clock() + self._status_period
            st = self.radio_status()
            assert st is not None
            frame = self._mav.encode(dialect.MAVLink_radio_status_message(**st.as_dict()))
            data = data[:cut] + frame + data[cut:]
            self.counters["radio_status_sent"] += 1
        return data

    def alive(self) -> bool:
        """The port is open and the gateway spoke within ALIVE_S."""
        heard = self._last_heard
        return self._ser is not None and heard is not None and self._clock() - heard <= ALIVE_S

    def port_status(self) -> dict[str, Any]:
        """What every serial kind reports: kind, alive, port, baud, open, how long since the
        other end was heard (s), the last error, the byte / frame counters."""
        heard = self._last_heard
        return {
            "kind": self.spec.kind,
            "alive": self.alive(),
            "port": self.port_name,
            "baud": self.baud,
            "port_open": self._ser is not None,
            "last_heard_s_ago": None if heard is None else self._clock() - heard,
            "error": self._last_error,
            **self.counters,
        }

    def status(self) -> dict[str, Any]:
        """Port state, the gateway's last report, the RADIO_STATUS fields, serial-line counters."""
        d = self._decoder.stats()
        st = self.radio_status()
        return {
            **self.port_status(),
            "serial_line": {
                "frames_ok": d.frames_ok,
                "bad_frames": d.bad_frames,
                "bad_crc": d.bad_crc,
                "bad_cobs": d.bad_cobs,
                "too_long": d.too_long,
                "bad_length": d.bad_length,
                "unknown_type": d.unknown_type,
                "frames_missed": d.seq_gaps,
                "garbage_bytes": d.garbage_bytes,
            },
            "gateway": asdict(self._gateway) if self._gateway else None,
            "radio_status": st.as_dict() if st else None,
        }

    def close(self) -> None:
        """Stop the reader and close the port; idempotent."""
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        with self._lock:
            ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # closing a dead port: nothing left to do
                pass

    # --- RADIO_STATUS --------------------------------------------------------------------

    def radio_status(self) -> RadioStatus | None:
        """What the ground station sees of the gateway's radio (None before its first report):
        rssi = the gateway's link quality (RPD share, 0..254); remrssi, noise, remnoise = 255
        (unknown: the nRF24 measures no RSSI or noise); txbuf = the gateway's free queue,
        percent; rxerrors = payloads lost at the gateway, either way (RX FIFO overflows +
        given-up ACK payloads + host payloads dropped on a full queue) plus serial frames the
        host missed or rejected, mod 65536; fixed = retransmissions, mod 65536."""
        g = self._gateway
        if g is None:
            return None
        d = self._decoder.stats()
        errors = g.rx_overflows + g.max_rt + g.fifo_drops + d.seq_gaps + d.bad_frames
        return RadioStatus(
            rssi=min(g.link_quality, UINT8_UNKNOWN),
            remrssi=UINT8_UNKNOWN,
            txbuf=min(g.queue_free_pct, 100),
            noise=UINT8_UNKNOWN,
            remnoise=UINT8_UNKNOWN,
            rxerrors=errors % 65536,
            fixed=g.retries % 65536,
        )

    # --- the port ------------------------------------------------------------------------

    def _drop(self, n: int) -> None:
        self.counters["sends_dropped"] += 1
        self.counters["bytes_dropped"] += n

    def _try_open(self) -> Any:
        """A configured pyserial port, or None with ``_last_error`` set."""
        serial = self._serial_mod
        try:
            ser = serial.Serial(
                self.port_name,
                self.baud,
                timeout=READ_TIMEOUT_S,
                write_timeout=0,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self._last_error = open_error_line(self.port_name, exc, self.spec.kind, self.DEVICE)
            return None
        self._on_open(ser)
        self._last_error = None
        return ser

    def _on_open(self, ser: Any) -> None:
        """A port just (re)opened: end whatever partial frame the gateway holds, and resync."""
        try:
            ser.write(b"\x00")
        except (self._serial_mod.SerialException, OSError):
            pass
        self._decoder.resync()

    def _flush_locked(self) -> None:
        """Write what the port takes now (non-blocking); the rest waits for the next call."""
        ser = self._ser
        if ser is None or not self._out:
            return
        try:
            n = ser.write(self._out)
        except Exception as exc:  # any port failure is a lost port
            self._last_error = f"{self._where}: write failed ({exc})"
            return
        del self._out[: n or 0]

    def _reader(self) -> None:
        """Reader thread: decode frames; on a port failure close it and reopen periodically.
        Wakes the bridge whenever alive() changes (checked at least every READ_TIMEOUT_S)."""
        was_alive = False
        while not self._stop.is_set():
            now_alive = self.alive()
            if now_alive != was_alive:
                was_alive = now_alive
                self.context.wakeup()
            ser = self._ser
            if ser is None:
                if self._stop.wait(RECONNECT_S):
                    break
                ser = self._try_open()
                if ser is not None:
                    with self._lock:
                        self._ser = ser
                        self._out.clear()
                    self.counters["reconnects"] += 1
                    self._lost_at = None
                continue
            try:
                chunk = ser.read(max(1, ser.in_waiting))
            except Exception as exc:  # pyserial raises several kinds here
                self._lose(ser, exc)
                continue
            if chunk:
                self._on_bytes(chunk)

    def _lose(self, ser: Any, exc: BaseException) -> None:
        with self._lock:
            if self._ser is ser:
                self._ser = None
            self._out.clear()
        try:
            ser.close()
        except Exception:
            pass
        self.counters["port_losses"] += 1
        self._lost_at = self._clock()
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        self._last_error = (
            f"{self._where}: port lost ({reason}) - reconnecting every "
            f"{RECONNECT_S:g} s; check the USB cable"
        )
        self.context.wakeup()

    def _on_bytes(self, chunk: bytes) -> None:
        got = False
        for frame in self._decoder.feed(chunk):
            self._last_heard = self._clock()
            if isinstance(frame, PayloadFrame):
                with self._lock:
                    self._rx += frame.data
                    if len(self._rx) > RX_LIMIT_BYTES:
                        extra = len(self._rx) - RX_LIMIT_BYTES
                        del self._rx[:extra]
                        self.counters["rx_overflow_bytes"] += extra
                self.counters["payloads_in"] += 1
                self.counters["bytes_in"] += len(frame.data)
                got = True
            elif isinstance(frame, StatusFrame):
                self._gateway = frame.status
                self.counters["status_frames"] += 1
        if got:
            self.context.wakeup()
