"""MAVLink telemetry logs (.tlog): what pymavlink, MAVProxy, QGroundControl and MAVExplorer read.

A .tlog is records back to back, nothing else: an 8-byte big-endian timestamp (µs since the
Unix epoch) and one raw MAVLink frame (v2 0xFD or v1 0xFE, its length from its own header).
There is no record length and no file header, so a damaged spot can only be found by checking
each frame; the reader here does that with the frame's CRC (and CRC-extra).

Pure logic, bytes in and out: ``encode_record`` / ``TlogWriter`` (to any binary file-like
object) write; ``TlogReader.feed`` takes bytes in pieces of any size and never raises
(``finish`` at the end of the log); ``read_tlog`` reads a whole log at once. After a bad
record the reader searches byte by byte for the next record whose frame checks, so the good
records around damage all come through, and it reports the damage in one line
(``TlogStats.problem``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import BinaryIO

from protocol.codec import dialect
from protocol.frame import (
    CHECKSUM_LEN,
    HEADER_LEN_V1,
    HEADER_LEN_V2,
    STX_V1,
    STX_V2,
    crc_matches,
    frame_length,
    frame_msgid,
    frame_sysid,
)

TIMESTAMP_LEN = 8
_MIN_RECORD = TIMESTAMP_LEN + HEADER_LEN_V1 + CHECKSUM_LEN
_TS = struct.Struct(">Q")


def encode_record(t_us: int, frame: bytes | bytearray) -> bytes:
    """One .tlog record: ``t_us`` (µs since the Unix epoch, 0..2^64-1) then ``frame``."""
    if not 0 <= t_us < 1 << 64:
        raise ValueError(f"tlog timestamp must be 0..2^64-1 us, got {t_us}")
    if not frame or frame[0] not in (STX_V1, STX_V2):
        raise ValueError("a tlog record carries one MAVLink frame (starting 0xFD or 0xFE)")
    return _TS.pack(t_us) + bytes(frame)


class TlogWriter:
    """Writes records to a binary file-like object (an open file, io.BytesIO, ...)."""

    def __init__(self, out: BinaryIO) -> None:
        self.out = out
        self.records = 0
        self.bytes_written = 0

    def write(self, t_us: int, frame: bytes | bytearray) -> None:
        """Append one record (see encode_record)."""
        rec = encode_record(t_us, frame)
        self.out.write(rec)
        self.records += 1
        self.bytes_written += len(rec)


@dataclass(frozen=True)
class TlogRecord:
    """One record: ``t_us`` µs since the Unix epoch, ``frame`` the raw MAVLink frame."""

    t_us: int
    frame: bytes

    @property
    def msgid(self) -> int:
        """The frame's message id."""
        return frame_msgid(self.frame)

    @property
    def sysid(self) -> int:
        """The sender's system id."""
        return frame_sysid(self.frame)


@dataclass(frozen=True)
class TlogStats:
    """What a TlogReader has seen. ``bytes_in == record_bytes + skipped_bytes + pending``
    (after ``finish``, ``pending`` is 0; a cut-off last record is counted in both
    ``skipped_bytes`` and ``truncated_bytes``)."""

    bytes_in: int
    records: int
    record_bytes: int
    unchecked: int
    """Records delivered whose message id the dialect does not know (CRC not checkable): taken
    only where the previous record ended and when the next record starts where this one ends,
    never while searching past damage."""
    bad_spots: int
    """Damaged stretches skipped (one or more bad records each)."""
    skipped_bytes: int
    truncated_bytes: int
    """Bytes of a last record cut off by the end of the log."""
    pending: int

    @property
    def problem(self) -> str | None:
        """One line describing the damage, or None for a clean log."""
        parts = []
        if self.bad_spots:
            body = self.skipped_bytes - self.truncated_bytes
            parts.append(
                f"{self.bad_spots} damaged stretch{'es' if self.bad_spots > 1 else ''} "
                f"({body} bytes skipped)"
            )
        if self.truncated_bytes:
            parts.append(f"a truncated last record ({self.truncated_bytes} bytes)")
        if not parts:
            return None
        return f"{' and '.join(parts)}; {self.records} good records kept"


def _crc_ok(frame: bytes) -> bool | None:
    """True/False: the frame's CRC with its CRC-extra matches / does not; None: unknown id."""
    cls = dialect.mavlink_map.get(frame_msgid(frame))
    if cls is None:
        return None
    hdr = HEADER_LEN_V2 if frame[0] == STX_V2 else HEADER_LEN_V1
    return crc_matches(frame, 0, hdr, cls.crc_extra)


class TlogReader:
    """Incremental .tlog reader; ``feed`` bytes, ``finish`` at the end of the log."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._in_sync = True
        self._bad_start: int | None = None  # bytes skipped in the current bad stretch
        self._bytes_in = 0
        self._records = 0
        self._record_bytes = 0
        self._unchecked = 0
        self._bad_spots = 0
        self._skipped = 0
        self._truncated = 0

    def feed(self, data: bytes | bytearray | memoryview) -> list[TlogRecord]:
        """The records ``data`` completes, in order (never raises)."""
        self._bytes_in += len(data)
        self._buf += data
        return self._parse(final=False)

    def _parse(self, final: bool) -> list[TlogRecord]:
        """Records from the buffer. ``final``: no more bytes will come, so a record that does
        not fit in what is left is damage (searched past) rather than waited for."""
        buf = self._buf
        out: list[TlogRecord] = []
        p = 0
        while len(buf) - p >= TIMESTAMP_LEN + 3:
            f = p + TIMESTAMP_LEN
            flen = frame_length(buf, f)
            if flen is None or (flen and len(buf) - f < flen):
                if not final:
                    break
                flen = 0
            frame = bytes(buf[f : f + flen]) if flen else b""
            ok = _crc_ok(frame) if flen else False
            if ok is None and self._in_sync:
                # unchecked: take it only if the next record starts where this one ends
                nxt = f + flen + TIMESTAMP_LEN
                if nxt >= len(buf) and not (final and f + flen == len(buf)):
                    if not final:
                        break
                    ok = False
                elif nxt < len(buf) and buf[nxt] not in (STX_V1, STX_V2):
                    ok = False
            if ok or (ok is None and self._in_sync):
                if ok is None:
                    self._unchecked += 1
                self._end_bad_stretch()
                out.append(TlogRecord(_TS.unpack_from(buf, p)[0], frame))
                self._records += 1
                self._record_bytes += TIMESTAMP_LEN + flen
                self._in_sync = True
                p = f + flen
                continue
            # damage: skip to the next byte that could start a frame, 8 bytes on
            self._in_sync = False
            if self._bad_start is None:
                self._bad_start = 0
            nxt = self._next_candidate(buf, p + 1)
            self._skipped += nxt - p
            self._bad_start += nxt - p
            p = nxt
        del buf[:p]
        return out

    @staticmethod
    def _next_candidate(buf: bytearray, p: int) -> int:
        """The first q >= p where buf[q + 8] is an STX (or the last spot short of one)."""
        lo = p + TIMESTAMP_LEN
        hits = [i for i in (buf.find(STX_V2, lo), buf.find(STX_V1, lo)) if i >= 0]
        if not hits:
            return max(p, len(buf) - TIMESTAMP_LEN)
        return min(hits) - TIMESTAMP_LEN

    def _end_bad_stretch(self) -> None:
        if self._bad_start is not None:
            self._bad_spots += 1
            self._bad_start = None

    def finish(self) -> list[TlogRecord]:
        """End of the log: the records still in the buffer (behind a record whose header
        promised more bytes than came); what is left then is a truncated last record when it
        follows a good one, else the tail of a damaged stretch."""
        clean_tail = self._in_sync and self._bad_start is None
        first_pending = len(self._buf)
        out = self._parse(final=True)
        rest = len(self._buf)
        self._buf.clear()
        self._skipped += rest
        if not out and clean_tail and first_pending:
            self._truncated += first_pending
            self._bad_start = None
            self._in_sync = True
        else:
            if rest:
                self._in_sync = False
                self._bad_start = (self._bad_start or 0) + rest
            self._end_bad_stretch()
        return out

    def stats(self) -> TlogStats:
        """The counters so far (see TlogStats)."""
        return TlogStats(
            bytes_in=self._bytes_in,
            records=self._records,
            record_bytes=self._record_bytes,
            unchecked=self._unchecked,
            bad_spots=self._bad_spots,
            skipped_bytes=self._skipped,
            truncated_bytes=self._truncated,
            pending=len(self._buf),
        )


def read_tlog(data: bytes | bytearray) -> tuple[list[TlogRecord], TlogStats]:
    """Every good record of a whole log, and the reader's counters after ``finish``."""
    reader = TlogReader()
    records = reader.feed(data)
    records += reader.finish()
    return records, reader.stats()
