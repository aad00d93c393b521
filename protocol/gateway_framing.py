"""The USB radio gateway's serial framing (docs/gateway.md): one NRF24 payload, or one status
report, per frame.

Pure logic: values in, bytes out (encoders); bytes in, values out (FrameDecoder). No I/O, no
clock. The gateway sketch (firmware/gateway/gateway_framing.h) is the C mirror of this file;
the CRC is pymavlink's and the COBS the cobs package's, so tests/test_serial_gateway_c.py
checks the C side's hand-written ones against implementations of their own.

A frame on the wire is ``COBS(type, seq, body..., crc_lo, crc_hi) 0x00``:

- ``type``: FRAME_PAYLOAD (one NRF24 payload, 1..32 bytes, either way) or FRAME_STATUS (the
  gateway's counters, gateway -> host, every STATUS_PERIOD_S);
- ``seq``: 0..255, counted per sender and per frame (both types), so the receiver counts the
  frames it never got;
- ``crc``: CRC-16/MCRF4XX (MAVLink's X.25 CRC: poly 0x1021 reflected, init 0xFFFF) of type,
  seq and body, little endian;
- COBS (Consistent Overhead Byte Stuffing) removes every 0x00 from the frame, so 0x00 only ever
  ends a frame: a receiver that starts mid-frame, or sees a corrupted one, loses that frame
  alone and is in step again at the next 0x00.

The decoder never raises on input: every byte fed ends up in a delivered frame, in
``garbage_bytes`` (a rejected frame, counted by why) or pending.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields

from cobs import cobs
from pymavlink.generator.mavcrc import x25crc

FRAME_PAYLOAD = 0x01
"""Frame type: one NRF24 payload (host -> gateway: for the rover; gateway -> host: from it)."""
FRAME_STATUS = 0x02
"""Frame type: GatewayStatus (gateway -> host)."""
MAX_PAYLOAD = 32
"""Largest NRF24 payload, bytes."""
STATUS_PERIOD_S = 0.1
"""How often the gateway sends its status frame, s (the host's liveness clock)."""
DELIMITER = 0x00
MAX_RAW = 64
"""Largest frame before COBS (type + seq + body + CRC), bytes; longer runs are rejected."""
MAX_ENCODED = MAX_RAW + 1
"""Largest COBS-encoded frame without its delimiter, bytes (MAX_RAW <= 254: one code byte)."""
OVERHEAD = 2 + 2 + 1 + 1
"""Wire bytes of a frame beyond its body: type, seq, CRC (2), COBS code, delimiter."""
STATUS_VERSION = 1

ROLE_PRX = 0
"""Gateway role: primary receiver (the rover transmits, the gateway answers in ACK payloads)."""
ROLE_PTX = 1
"""Gateway role: primary transmitter (reserved; the bench's rover is the PTX)."""


def crc16_mcrf4xx(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data`` from ``crc`` (pymavlink's x25crc, MAVLink's crc_accumulate;
    check value 0x6F91 for b"123456789")."""
    acc = x25crc()
    acc.crc = crc
    acc.accumulate(bytes(data))
    return acc.crc


def cobs_encode(raw: bytes | bytearray) -> bytes:
    """COBS of ``raw`` (the cobs package's encoder): no 0x00 in the result, at most one code
    byte per 254 data bytes, plus one."""
    return cobs.encode(bytes(raw))


def cobs_decode(enc: bytes | bytearray) -> bytes | None:
    """The inverse of cobs_encode, or None when ``enc`` is not a valid COBS encoding (a zero
    byte, or a code byte pointing past the end)."""
    try:
        return cobs.decode(bytes(enc))
    except cobs.DecodeError:
        return None


_STATUS = struct.Struct("<6B7IH")


@dataclass(frozen=True)
class GatewayStatus:
    """The gateway's report (FRAME_STATUS body, 36 bytes little endian, in this field order).

    Counters are since the gateway booted, unsigned 32-bit and wrapping (``host_bad_frames``
    16-bit). Their meaning for the gateway's radio role is in docs/gateway.md.
    """

    version: int = STATUS_VERSION
    """Body layout version (1)."""
    flags: int = 0
    """Bit 0 radio_ok (the NRF24 answers on SPI), bit 1 role PTX (clear = PRX)."""
    max_payload: int = MAX_PAYLOAD
    """Largest PAYLOAD body the gateway takes, bytes (its ACK payloads may be capped by ARD)."""
    queue_free_pct: int = 100
    """Free room of the gateway's host -> air queue and its radio's TX FIFO, percent."""
    link_quality: int = 255
    """0..254: share of recent received packets above the radio's -64 dBm RPD threshold (the
    nRF24's only signal reading); 255 = none received yet."""
    reserved: int = 0
    uptime_ms: int = 0
    """Milliseconds since the gateway booted (wraps after 49.7 days)."""
    rx_packets: int = 0
    """Payloads received from the air and sent to the host."""
    tx_packets: int = 0
    """Host payloads handed to the radio (as ACK payloads in the PRX role)."""
    retries: int = 0
    """Retransmissions: PRX, ACK payloads the radio sent again (the rover missed our ack);
    PTX, ARC_CNT summed over packets."""
    max_rt: int = 0
    """Payloads given up: PRX, ACK payloads flushed before they went out (the rover silent
    STALE_MS); PTX, MAX_RT events."""
    fifo_drops: int = 0
    """Host payloads dropped because the gateway's queue and TX FIFO were full."""
    rx_overflows: int = 0
    """Times the radio's RX FIFO was found full (packets from the air may have been lost)."""
    host_bad_frames: int = 0
    """Frames from the host the gateway rejected (COBS, CRC, type or length); 16-bit."""

    @property
    def radio_ok(self) -> bool:
        """Flag bit 0: the NRF24 answers on SPI."""
        return bool(self.flags & 0x01)

    @property
    def role(self) -> int:
        """ROLE_PRX or ROLE_PTX (flag bit 1)."""
        return ROLE_PTX if self.flags & 0x02 else ROLE_PRX

    def pack(self) -> bytes:
        """The 36-byte FRAME_STATUS body; ValueError when a field does not fit its type."""
        try:
            return _STATUS.pack(*(getattr(self, f.name) for f in fields(self)))
        except struct.error as exc:
            raise ValueError(f"GatewayStatus field out of range: {exc}") from exc

    @classmethod
    def unpack(cls, body: bytes | bytearray) -> GatewayStatus | None:
        """The status in ``body``, or None when it is shorter than version 1's 36 bytes or of
        version 0. Longer bodies (later versions) are read up to what version 1 knows."""
        if len(body) < _STATUS.size or body[0] < 1:
            return None
        return cls(*_STATUS.unpack_from(body))


STATUS_BODY_LEN = _STATUS.size


def encode_frame(kind: int, seq: int, body: bytes | bytearray) -> bytes:
    """One frame on the wire: COBS(kind, seq, body, CRC) + 0x00."""
    if not (0 <= kind <= 255 and 0 <= seq <= 255):
        raise ValueError(f"frame type/seq out of 0..255: {kind}/{seq}")
    if len(body) + 4 > MAX_RAW:
        raise ValueError(f"frame body of {len(body)} bytes exceeds {MAX_RAW - 4}")
    raw = bytearray((kind, seq))
    raw += body
    crc = crc16_mcrf4xx(raw)
    raw += bytes((crc & 0xFF, crc >> 8))
    return cobs_encode(raw) + b"\x00"


@dataclass(frozen=True)
class PayloadFrame:
    """A FRAME_PAYLOAD: ``data`` is one NRF24 payload (1..32 bytes)."""

    seq: int
    data: bytes


@dataclass(frozen=True)
class StatusFrame:
    """A FRAME_STATUS."""

    seq: int
    status: GatewayStatus


Frame = PayloadFrame | StatusFrame


class FrameEncoder:
    """The sending side of one end: numbers frames 0..255 (wrapping) across both types."""

    def __init__(self) -> None:
        self.seq = 0
        self.frames = 0

    def _next(self, kind: int, body: bytes | bytearray) -> bytes:
        frame = encode_frame(kind, self.seq, body)
        self.seq = (self.seq + 1) & 0xFF
        self.frames += 1
        return frame

    def payload(self, data: bytes | bytearray) -> bytes:
        """One FRAME_PAYLOAD carrying ``data`` (1..MAX_PAYLOAD bytes)."""
        if not 1 <= len(data) <= MAX_PAYLOAD:
            raise ValueError(f"an NRF24 payload is 1..{MAX_PAYLOAD} bytes, got {len(data)}")
        return self._next(FRAME_PAYLOAD, data)

    def chop(self, stream: bytes | bytearray, max_payload: int = MAX_PAYLOAD) -> bytes:
        """``stream`` cut into payloads of at most ``max_payload`` bytes, framed back to back
        (b"" for an empty stream)."""
        if not 1 <= max_payload <= MAX_PAYLOAD:
            raise ValueError(f"max_payload must be 1..{MAX_PAYLOAD}, got {max_payload}")
        return b"".join(
            self.payload(stream[i : i + max_payload]) for i in range(0, len(stream), max_payload)
        )

    def status(self, status: GatewayStatus) -> bytes:
        """One FRAME_STATUS."""
        return self._next(FRAME_STATUS, status.pack())


@dataclass(frozen=True)
class DecoderStats:
    """What a FrameDecoder has seen. ``bytes_in == frame_bytes + garbage_bytes + pending``."""

    bytes_in: int
    frames_ok: int
    frame_bytes: int
    """Wire bytes of delivered frames (delimiter included)."""
    bad_crc: int
    bad_cobs: int
    too_long: int
    """Runs longer than MAX_ENCODED without a delimiter (dropped up to the next 0x00)."""
    too_short: int
    """Frames shorter than type + seq + CRC."""
    bad_length: int
    """A PAYLOAD of 0 or more than 32 bytes, or a STATUS body too short or of version 0."""
    unknown_type: int
    seq_gaps: int
    """Frames missed, from the sequence numbers of the frames delivered (mod 256)."""
    garbage_bytes: int
    pending: int

    @property
    def bad_frames(self) -> int:
        """Every rejected frame, whatever the reason."""
        return (
            self.bad_crc
            + self.bad_cobs
            + self.too_long
            + self.too_short
            + self.bad_length
            + self.unknown_type
        )


class FrameDecoder:
    """Stream decoder for one end: feed() bytes in pieces of any size, get the valid frames.

    Empty frames (two delimiters in a row: a sender may lead with 0x00 to flush the far side)
    are skipped, not counted as bad (their byte goes to ``garbage_bytes``). Everything else
    that does not decode is counted by reason and dropped; the next frame after a 0x00 is
    decoded afresh.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False
        self._last_seq: int | None = None
        self._bytes_in = 0
        self._frames_ok = 0
        self._frame_bytes = 0
        self._garbage = 0
        self._seq_gaps = 0
        self._bad = dict.fromkeys(
            ("bad_crc", "bad_cobs", "too_long", "too_short", "bad_length", "unknown_type"), 0
        )

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """The frames ``data`` completes, in order; never raises on any input."""
        out: list[Frame] = []
        self._bytes_in += len(data)
        view = bytes(data)
        start = 0
        while True:
            end = view.find(b"\x00", start)
            if end < 0:
                self._take(view[start:])
                break
            self._take(view[start:end])
            self._end_frame(out)
            start = end + 1
        return out

    def _take(self, chunk: bytes) -> None:
        if self._overflow:
            self._garbage += len(chunk)
            return
        self._buf += chunk
        if len(self._buf) > MAX_ENCODED:
            self._bad["too_long"] += 1
            self._garbage += len(self._buf)
            self._buf.clear()
            self._overflow = True

    def _reject(self, reason: str, n_bytes: int) -> None:
        self._bad[reason] += 1
        self._garbage += n_bytes

    def _end_frame(self, out: list[Frame]) -> None:
        enc = bytes(self._buf)
        self._buf.clear()
        wire = len(enc) + 1
        if self._overflow:
            self._overflow = False
            self._garbage += 1
            return
        if not enc:
            self._garbage += 1  # an empty frame: a flush delimiter, not an error
            return
        raw = cobs_decode(enc)
        if raw is None:
            return self._reject("bad_cobs", wire)
        if len(raw) < 4:
            return self._reject("too_short", wire)
        crc = raw[-2] | raw[-1] << 8
        if crc16_mcrf4xx(raw[:-2]) != crc:
            return self._reject("bad_crc", wire)
        kind, seq, body = raw[0], raw[1], raw[2:-2]
        frame: Frame
        if kind == FRAME_PAYLOAD:
            if not 1 <= len(body) <= MAX_PAYLOAD:
                return self._reject("bad_length", wire)
            frame = PayloadFrame(seq, body)
        elif kind == FRAME_STATUS:
            status = GatewayStatus.unpack(body)
            if status is None:
                return self._reject("bad_length", wire)
            frame = StatusFrame(seq, status)
        else:
            return self._reject("unknown_type", wire)
        if self._last_seq is not None:
            self._seq_gaps += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq
        self._frames_ok += 1
        self._frame_bytes += wire
        out.append(frame)
        return None

    def resync(self) -> None:
        """Forget the partial frame and the last sequence number (after a reconnect: the
        gateway may have rebooted, so a sequence jump is not a loss)."""
        self._garbage += len(self._buf)
        self._buf.clear()
        self._overflow = False
        self._last_seq = None

    def stats(self) -> DecoderStats:
        """The counters (see DecoderStats)."""
        return DecoderStats(
            bytes_in=self._bytes_in,
            frames_ok=self._frames_ok,
            frame_bytes=self._frame_bytes,
            seq_gaps=self._seq_gaps,
            garbage_bytes=self._garbage,
            pending=len(self._buf),
            **self._bad,
        )
