"""MAVLink v2 frames of the spherebench dialect: encoding, a stream parser that survives any
input, and the MANUAL_CONTROL mapping of protocol/spherebench.xml.

Pure logic: no I/O, no clock, no pymavlink.mavutil, nothing changed at import. The message
classes come from the code mavgen makes from the dialect (`make protocol` writes
protocol/_generated/spherebench.py); they are re-exported here as `dialect`, so a message is
built as e.g. ``dialect.MAVLink_heartbeat_message(...)``.

Wire format (MAVLink v2): STX 0xFD, payload length, incompat flags, compat flags, sequence,
system id, component id, 24-bit message id (little endian), payload, CRC-16/MCRF4XX over
everything after the STX plus the message's CRC-extra byte, and a 13-byte signature when
incompat flag 0x01 is set. Trailing zero bytes of the payload are not sent (zero truncation,
at least one payload byte stays); the receiver fills them back with zeros.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from protocol import signing as _signing
from protocol.frame import (
    CHECKSUM_LEN,
    HEADER_LEN_V2,
    IFLAG_SIGNED,
    SIGNATURE_LEN,
    STX_V2,
    crc_matches,
)

try:
    from protocol._generated import spherebench as dialect
except ModuleNotFoundError as exc:  # pragma: no cover - only on a tree never built
    raise ModuleNotFoundError(
        "protocol/_generated/ is missing: run `make protocol` (mavgen from spherebench.xml)"
    ) from exc

Message = dialect.MAVLink_message

STX = STX_V2
"""First byte of every MAVLink v2 frame (v1's 0xFE is not spoken on this link)."""
HEADER_LEN = HEADER_LEN_V2
"""Bytes from the STX to the end of the message id."""
FRAME_OVERHEAD = HEADER_LEN + CHECKSUM_LEN
"""Bytes of an unsigned frame beyond its payload (12)."""
MAX_FRAME_LEN = HEADER_LEN + 255 + CHECKSUM_LEN + SIGNATURE_LEN
"""Longest possible frame (280 bytes): the parser never buffers more than this minus one."""
ROVER_SYSTEM_ID = 1
"""System id of the rover (one rover per bench)."""
ROVER_COMPONENT_ID = dialect.MAV_COMP_ID_AUTOPILOT1
GCS_SYSTEM_ID = 255
"""System id of the ground station (the QGroundControl convention)."""
GCS_COMPONENT_ID = dialect.MAV_COMP_ID_MISSIONPLANNER

ROVER_UNSIGNED_OK = frozenset(
    {
        dialect.MAVLINK_MSG_ID_ATTITUDE,
        dialect.MAVLINK_MSG_ID_SB_IMU_PENDULUM,
        dialect.MAVLINK_MSG_ID_SB_IMU_DIFFERENTIAL,
        dialect.MAVLINK_MSG_ID_SB_ENCODERS,
        dialect.MAVLINK_MSG_ID_SB_MOTORS,
        dialect.MAVLINK_MSG_ID_SB_PENDULUM,
        dialect.MAVLINK_MSG_ID_SB_CONTROL,
        dialect.MAVLINK_MSG_ID_RADIO_STATUS,
    }
)
"""With signing on, the ground station's `allow_unsigned` (docs/signing.md): the rover's 5-25 Hz
telemetry streams, which the Mega sends unsigned by default (a signature costs it ~6 ms), and
RADIO_STATUS (from the USB radio gateway, not the rover). HEARTBEAT, SYS_STATUS,
BATTERY_STATUS, COMMAND_ACK and PARAM_VALUE (mode, arming, battery, acks, parameters) must
still be signed."""

MANUAL_AXIS_FULL_SCALE = 1000
"""MANUAL_CONTROL x and y span -1000..1000 (QGroundControl's joystick range)."""
MANUAL_SPEED_FULL_SCALE_MPS = 2.5
"""Speed reference at x = +1000, m/s (2.5 mm/s per count)."""
MANUAL_AXIS_INVALID = 0x7FFF
"""INT16_MAX on a MANUAL_CONTROL axis means "axis not in use" (common.xml)."""


def enum_names(enum: str, prefix: str) -> tuple[str, ...]:
    """The entries of dialect enum ``enum`` in value order, lower-case without ``prefix``
    (``SB_FIRMWARE_MODE_ARMED`` -> ``armed``); the values must be 0, 1, 2, ... (the index is
    the value)."""
    table = dialect.enums[enum]
    entries = {v: e.name for v, e in table.items() if not e.name.endswith("_ENUM_END")}
    if sorted(entries) != list(range(len(entries))):
        raise ValueError(f"{enum}: values are not 0..{len(entries) - 1}")
    return tuple(entries[v].removeprefix(prefix).lower() for v in range(len(entries)))


FIRMWARE_MODES = enum_names("SB_FIRMWARE_MODE", "SB_FIRMWARE_MODE_")
"""The firmware's modes by value (SB_FIRMWARE_MODE, = enum rc_mode of rover_core.h):
calibrating, disarmed, armed, failsafe."""


@dataclass(frozen=True)
class CodecStats:
    """What a MavCodec has seen since it was made.

    Every byte fed is in exactly one of: a delivered frame (`frame_bytes`), a frame refused by
    signing (`rejected_bytes`), `garbage_bytes`, or `pending` (an incomplete frame waiting for
    more bytes), so ``bytes_in == frame_bytes + rejected_bytes + garbage_bytes + pending``.
    """

    bytes_in: int
    """Bytes given to feed()."""
    frames_ok: int
    """Frames delivered: known message id, CRC (with CRC-extra) correct, decoded."""
    frame_bytes: int
    """Bytes of the delivered frames (signature included)."""
    bad_crc: int
    """Candidate frames of a known message id whose checksum did not match."""
    unknown_msgid: int
    """Candidate frames whose message id the dialect does not define (their CRC-extra is unknown,
    so they cannot be checked and are not delivered)."""
    garbage_bytes: int
    """Bytes dropped while resynchronising: anything before an STX, and the STX of every
    rejected candidate (bad CRC, unknown id, unknown incompat flag)."""
    pending: int
    """Bytes buffered: the start of a frame not complete yet (< MAX_FRAME_LEN)."""
    rejected_bytes: int = 0
    """Bytes of well-formed frames (CRC correct) that signing refused."""
    unsigned: int = 0
    """Signing on: frames refused for carrying no signature."""
    bad_signature: int = 0
    """Signing on: frames refused for a signature not made with our key."""
    replay: int = 0
    """Signing on: frames refused for an old or repeated timestamp (protocol.signing)."""


class MavCodec:
    """MAVLink v2 encoder and stream parser for one link end.

    encode() frames messages as `system_id`/`component_id` with a sequence number counting
    0..255 and wrapping. feed() takes bytes as they arrive, in pieces of any size, and returns
    the complete, checked messages; it never raises on bad input. After a rejected candidate
    frame it drops only the STX byte and searches again from the next byte, so a good frame
    right behind garbage or a truncated frame is still found.

    Signing (enable_signing, docs/signing.md) off: signed frames (incompat flag 0x01) are delivered
    with their signature unchecked and encode() does not sign. On: encode() signs every frame
    (pymavlink's signer) and feed() delivers only frames signed with our key whose timestamp is
    newer than their stream's last (protocol.signing.SigningState); the others are dropped
    whole and counted by reason.
    """

    def __init__(
        self, system_id: int = ROVER_SYSTEM_ID, component_id: int = ROVER_COMPONENT_ID
    ) -> None:
        if not (0 <= system_id <= 255 and 0 <= component_id <= 255):
            raise ValueError(f"system/component id out of 0..255: {system_id}/{component_id}")
        self._mav = dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._buf = bytearray()
        self._bytes_in = 0
        self._frames_ok = 0
        self._frame_bytes = 0
        self._bad_crc = 0
        self._unknown_msgid = 0
        self._garbage_bytes = 0
        self._signing: _signing.SigningState | None = None
        self._allow_unsigned: frozenset[int] = frozenset()
        self._signer: dialect.MAVLink | None = None
        self._rejected_bytes = 0
        self._rejects = dict.fromkeys(_signing.REJECT_REASONS, 0)

    def enable_signing(
        self,
        key: bytes,
        link_id: int = 0,
        timestamp: int = 0,
        allow_unsigned: frozenset[int] = frozenset(),
    ) -> None:
        """Sign everything encoded from now on with ``key`` (32 bytes) and ``link_id``, starting at
        ``timestamp`` (10 µs units since 2015-01-01 UTC, protocol.signing.timestamp_at), and
        accept only frames signed with it, except unsigned frames of the message ids in
        ``allow_unsigned``. Raises SigningKeyError for a bad key or value."""
        state = _signing.SigningState(key, link_id, timestamp)
        self._allow_unsigned = frozenset(allow_unsigned)
        signer = dialect.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        signer.signing.secret_key = state.key
        signer.signing.link_id = link_id
        signer.signing.sign_outgoing = True
        self._signing, self._signer = state, signer

    def disable_signing(self) -> None:
        """Back to unsigned frames out and unchecked frames in."""
        self._signing = self._signer = None

    @property
    def signing(self) -> _signing.SigningState | None:
        """The signing state (key, link id, our timestamp, streams), None while signing is off."""
        return self._signing

    @property
    def signature_rejects(self) -> dict[str, int]:
        """Frames refused by signing so far, by reason (protocol.signing.REJECT_REASONS)."""
        return dict(self._rejects)

    @property
    def system_id(self) -> int:
        """System id written into every encoded frame."""
        return int(self._mav.srcSystem)

    @property
    def component_id(self) -> int:
        """Component id written into every encoded frame."""
        return int(self._mav.srcComponent)

    @property
    def seq(self) -> int:
        """Sequence number of the next frame encode() makes (0..255)."""
        return int(self._mav.seq)

    @seq.setter
    def seq(self, value: int) -> None:
        if not 0 <= value <= 255:
            raise ValueError(f"sequence number out of 0..255: {value}")
        self._mav.seq = value

    def encode(self, msg: Message) -> bytes:
        """One MAVLink v2 frame of `msg` (payload zero-truncated, CRC with CRC-extra, unsigned);
        advances the sequence number. Raises ValueError when a field does not fit its type."""
        mav = self._mav
        if self._signer is not None and self._signing is not None:
            mav = self._signer
            mav.seq = self._mav.seq
            mav.signing.timestamp = self._signing.timestamp
        try:
            frame = msg.pack(mav)
        except (struct.error, TypeError) as exc:
            raise ValueError(f"{msg.get_type()}: a field does not fit its type: {exc}") from exc
        if self._signing is not None:
            self._signing.advance(mav.signing.timestamp)  # one fresh timestamp per frame
        self._mav.seq = (self._mav.seq + 1) % 256
        return frame

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message]:
        """The messages completed by `data` (possibly none), in stream order. Bytes of an
        incomplete frame stay buffered for the next call; garbage is counted and dropped."""
        buf = self._buf
        buf += data
        self._bytes_in += len(data)
        out: list[Message] = []
        n = len(buf)
        pos = 0
        while True:
            start = buf.find(STX, pos)
            if start < 0:
                self._garbage_bytes += n - pos
                pos = n
                break
            self._garbage_bytes += start - pos
            pos = start
            if n - pos >= 3 and buf[pos + 2] & ~IFLAG_SIGNED:
                self._reject_stx()
                pos += 1
                continue
            if n - pos < HEADER_LEN:
                break
            msg_cls = dialect.mavlink_map.get(buf[pos + 7] | buf[pos + 8] << 8 | buf[pos + 9] << 16)
            if msg_cls is None:
                self._unknown_msgid += 1
                self._reject_stx()
                pos += 1
                continue
            plen = buf[pos + 1]
            frame_len = FRAME_OVERHEAD + plen
            if buf[pos + 2] & IFLAG_SIGNED:
                frame_len += SIGNATURE_LEN
            if n - pos < frame_len:
                break
            if not crc_matches(buf, pos, HEADER_LEN, msg_cls.crc_extra):
                self._bad_crc += 1
                self._reject_stx()
                pos += 1
                continue
            if self._signing is not None:
                verdict = self._signing.check(memoryview(buf)[pos : pos + frame_len])
                if verdict == _signing.UNSIGNED and msg_cls.id in self._allow_unsigned:
                    verdict = _signing.OK
                if verdict != _signing.OK:
                    self._rejects[verdict] += 1
                    self._rejected_bytes += frame_len
                    pos += frame_len
                    continue
            msg = self._decode(buf, pos, frame_len)
            if msg is None:
                self._bad_crc += 1
                self._reject_stx()
                pos += 1
                continue
            out.append(msg)
            self._frames_ok += 1
            self._frame_bytes += frame_len
            pos += frame_len
        del buf[:pos]
        return out

    def _reject_stx(self) -> None:
        self._garbage_bytes += 1

    def _decode(self, buf: bytearray, pos: int, frame_len: int) -> Message | None:
        try:
            return self._mav.decode(buf[pos : pos + frame_len])
        except dialect.MAVError:
            # Cannot happen with a frame whose CRC matched (the generated decoder checks the
            # same things); rejected like a bad CRC if it ever does.
            return None

    @property
    def pending(self) -> int:
        """Bytes buffered for an incomplete frame (always < MAX_FRAME_LEN between calls)."""
        return len(self._buf)

    def stats(self) -> CodecStats:
        """The counters (see CodecStats)."""
        return CodecStats(
            bytes_in=self._bytes_in,
            frames_ok=self._frames_ok,
            frame_bytes=self._frame_bytes,
            bad_crc=self._bad_crc,
            unknown_msgid=self._unknown_msgid,
            garbage_bytes=self._garbage_bytes,
            pending=len(self._buf),
            rejected_bytes=self._rejected_bytes,
            unsigned=self._rejects[_signing.UNSIGNED],
            bad_signature=self._rejects[_signing.BAD_SIGNATURE],
            replay=self._rejects[_signing.REPLAY],
        )

    @property
    def frames_ok(self) -> int:
        """Frames delivered (CodecStats.frames_ok)."""
        return self._frames_ok

    @property
    def bad_crc(self) -> int:
        """Candidate frames with a wrong checksum (CodecStats.bad_crc)."""
        return self._bad_crc

    @property
    def unknown_msgid(self) -> int:
        """Candidate frames of a message id not in the dialect (CodecStats.unknown_msgid)."""
        return self._unknown_msgid

    @property
    def garbage_bytes(self) -> int:
        """Bytes dropped while resynchronising (CodecStats.garbage_bytes)."""
        return self._garbage_bytes


# --- MANUAL_CONTROL (protocol/spherebench.xml) -----------------------------------------------


def split_frames(data: bytes) -> list[bytes]:
    """Whole MAVLink v2 frames of a stream the caller made itself (v2, whole, in order: no
    resynchronisation, for a parser of untrusted bytes use MavCodec.feed)."""
    out, i = [], 0
    while i + FRAME_OVERHEAD <= len(data) and data[i] == STX:
        signature = SIGNATURE_LEN if data[i + 2] & IFLAG_SIGNED else 0
        end = i + FRAME_OVERHEAD + data[i + 1] + signature
        out.append(bytes(data[i:end]))
        i = end
    return out


@dataclass(frozen=True)
class ManualCommand:
    """What a MANUAL_CONTROL frame asks of the rover."""

    speed_mps: float
    """Speed reference, m/s (+ = forward), within +-MANUAL_SPEED_FULL_SCALE_MPS."""
    lateral_rad: float
    """Lateral joint angle reference, rad (+ = towards +y, left), within +- the lateral limit."""
    enabled: bool
    """SB_MANUAL_BUTTON_ENABLE (the dead-man): when clear, speed and lateral are 0."""


def _axis_counts(value: float, full_scale: float) -> int:
    """value / full_scale in counts of 1/1000, rounded half away from zero (so the mapping is
    symmetric: -v gives exactly -counts(v)), then clamped to +-1000."""
    scaled = value / full_scale * MANUAL_AXIS_FULL_SCALE
    counts = math.copysign(math.floor(abs(scaled) + 0.5), scaled)
    return int(max(-MANUAL_AXIS_FULL_SCALE, min(MANUAL_AXIS_FULL_SCALE, counts)))


def _check_limit(lateral_limit_rad: float) -> None:
    if not (math.isfinite(lateral_limit_rad) and lateral_limit_rad > 0.0):
        raise ValueError(f"lateral_limit_rad must be finite and > 0, got {lateral_limit_rad}")


def manual_control_from(
    speed_mps: float,
    lateral_rad: float,
    lateral_limit_rad: float,
    enable: bool,
    target_system: int = ROVER_SYSTEM_ID,
) -> Message:
    """The MANUAL_CONTROL message for a speed reference (m/s, + forward) and a lateral joint angle
    reference (rad, + left), given the rover's lateral limit (rad, firmware parameter
    lateral_max_rad).

    x = speed / 2.5 m/s x 1000 and y = lateral / limit x 1000, each rounded half away from zero
    and clamped to +-1000 (so beyond-range references ask for the limit); z = r = 0; buttons =
    SB_MANUAL_BUTTON_ENABLE when `enable`. Resolution: 2.5 mm/s and limit/1000 rad per count.
    Raises ValueError for a non-finite reference or a limit that is not finite and > 0.
    """
    _check_limit(lateral_limit_rad)
    if not (math.isfinite(speed_mps) and math.isfinite(lateral_rad)):
        raise ValueError(f"references must be finite, got {speed_mps} m/s, {lateral_rad} rad")
    return dialect.MAVLink_manual_control_message(
        target=target_system,
        x=_axis_counts(speed_mps, MANUAL_SPEED_FULL_SCALE_MPS),
        y=_axis_counts(lateral_rad, lateral_limit_rad),
        z=0,
        r=0,
        buttons=dialect.SB_MANUAL_BUTTON_ENABLE if enable else 0,
    )


def _axis_value(counts: int, full_scale: float) -> float:
    if counts == MANUAL_AXIS_INVALID:
        return 0.0
    counts = max(-MANUAL_AXIS_FULL_SCALE, min(MANUAL_AXIS_FULL_SCALE, counts))
    return counts * full_scale / MANUAL_AXIS_FULL_SCALE


def manual_command_from(msg: Message, lateral_limit_rad: float) -> ManualCommand:
    """The inverse of manual_control_from: what the rover makes of a MANUAL_CONTROL message.

    speed = x / 1000 x 2.5 m/s, lateral = y / 1000 x limit (rad); an axis at INT16_MAX (not in
    use) reads 0, any other value outside +-1000 is clamped to it. With the dead-man bit
    (SB_MANUAL_BUTTON_ENABLE) clear, speed and lateral are 0 whatever x and y say.
    """
    _check_limit(lateral_limit_rad)
    enabled = bool(msg.buttons & dialect.SB_MANUAL_BUTTON_ENABLE)
    if not enabled:
        return ManualCommand(speed_mps=0.0, lateral_rad=0.0, enabled=False)
    return ManualCommand(
        speed_mps=_axis_value(msg.x, MANUAL_SPEED_FULL_SCALE_MPS),
        lateral_rad=_axis_value(msg.y, lateral_limit_rad),
        enabled=True,
    )
