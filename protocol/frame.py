"""The MAVLink frame header and its CRC, once: what the stream parser (``protocol.codec``), the
.tlog reader (``protocol.tlog``) and the mission log (``protocol.mission_log``) all read.

Wire format, MAVLink v2: STX 0xFD, payload length, incompat flags, compat flags, sequence,
system id, component id, 24-bit message id (little endian), payload, CRC-16/MCRF4XX (the X.25
CRC, pymavlink's ``x25crc``) over everything after the STX plus the message's CRC-extra byte,
and a 13-byte signature when incompat flag 0x01 is set. MAVLink v1 (STX 0xFE, 6-byte header,
8-bit message id, no signature) only ever appears in logs written by other tools. Pure.
"""

from __future__ import annotations

try:  # the generated dialect's table-driven X.25 CRC (the same CRC, faster)
    from protocol._generated.spherebench import x25crc
except ImportError:  # before `make protocol`: protocol.codec says so when it is imported
    from pymavlink.generator.mavcrc import x25crc

STX_V2 = 0xFD
"""First byte of every MAVLink v2 frame."""
STX_V1 = 0xFE
"""First byte of a MAVLink v1 frame (not spoken on this link; read in others' logs)."""
HEADER_LEN_V2 = 10
"""Bytes from the STX to the end of the message id, v2."""
HEADER_LEN_V1 = 6
"""Bytes from the STX to the end of the message id, v1."""
CHECKSUM_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
"""Incompat flag: a signature follows the CRC."""


def frame_msgid(frame: bytes | bytearray) -> int:
    """The message id of the whole frame ``frame`` (v1 or v2)."""
    if frame[0] == STX_V1:
        return frame[5]
    return frame[7] | frame[8] << 8 | frame[9] << 16


def frame_sysid(frame: bytes | bytearray) -> int:
    """The sender's system id of the whole frame ``frame`` (v1 or v2)."""
    return frame[3] if frame[0] == STX_V1 else frame[5]


def frame_length(buf: bytes | bytearray, p: int) -> int | None:
    """Length in bytes of the frame starting at ``buf[p]``, from its header; None when ``buf``
    does not hold enough of the header yet; 0 when the header is impossible (not an STX, or an
    unknown incompat flag)."""
    n = len(buf) - p
    stx = buf[p]
    if stx == STX_V2:
        if n < 3:
            return None
        if buf[p + 2] & ~IFLAG_SIGNED:
            return 0
        signed = SIGNATURE_LEN if buf[p + 2] & IFLAG_SIGNED else 0
        return HEADER_LEN_V2 + buf[p + 1] + CHECKSUM_LEN + signed
    if stx == STX_V1:
        if n < 2:
            return None
        return HEADER_LEN_V1 + buf[p + 1] + CHECKSUM_LEN
    return 0


def crc_matches(buf: bytes | bytearray, pos: int, header_len: int, crc_extra: int) -> bool:
    """Whether the frame at ``buf[pos]`` (header ``header_len`` bytes, payload length in its
    second byte) carries the CRC of its header and payload with ``crc_extra`` appended."""
    end = pos + header_len + buf[pos + 1]
    crc = x25crc(buf[pos + 1 : end])
    crc.accumulate(bytes((crc_extra,)))
    return bool(crc.crc == buf[end] | buf[end + 1] << 8)
