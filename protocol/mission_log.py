"""Mission logs: every MAVLink frame both ways in a ``.tlog``, plus a JSON sidecar.

``FILE.tlog`` is a plain .tlog (``protocol.tlog``: 8-byte big-endian µs timestamp + one frame,
records back to back, in arrival order), so pymavlink's ``mavlogdump.py``, MAVProxy and
QGroundControl read it. The direction of a record is its frame's system id: the ground
station's 255 (uplink) or the rover's 1 (downlink, the rover's radio included).

``FILE.tlog.json`` (the sidecar) says what the log is: rover, endpoint, firmware, dialect and
pymavlink versions, scenario, seed, start time, system ids, the clock of the timestamps, and
``complete``. It is written atomically (temporary file + rename) when the log opens, with
``"complete": false``, and again at ``close`` with ``"complete": true``, frame counts per
direction and the duration.

Crash safety: ``MissionLogWriter.write`` buffers records and, on the caller's own clock (the
``t_us`` it is given), writes them out and fsyncs at least every ``flush_period_s`` (0.5 s);
``maybe_flush(now_us)`` does the same for a caller that goes idle. After ``kill -9`` the log
therefore ends at most one flush period (plus one frame gap) before the last frame handed
over, and reads back (a cut last record is skipped by the reader).

``MissionLog.open`` reads both files back: records, the uplink / downlink split, and a time
index (bisect on the timestamps, never on byte offsets) for seeking.
"""

from __future__ import annotations

import bisect
import itertools
import json
import os
import sys
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from protocol.codec import GCS_SYSTEM_ID, ROVER_SYSTEM_ID
from protocol.frame import frame_sysid
from protocol.tlog import TlogRecord, TlogStats, encode_record, read_tlog

FORMAT = "spherebench-mission-log"
FORMAT_VERSION = 1
FLUSH_PERIOD_S = 0.5
"""Default longest time (on the caller's clock) a record stays in the writer's buffer, s."""
_BUFFER_LIMIT = 1 << 18  # bytes: written out (without fsync) beyond this, whatever the clock


class MissionLogError(ValueError):
    """A mission log or its sidecar is missing, unreadable or garbled (one line: the file and
    what is wrong)."""


def sidecar_path(tlog: Path) -> Path:
    """The sidecar of ``tlog``: the same name with ``.json`` appended."""
    return tlog.with_name(tlog.name + ".json")


@dataclass(frozen=True)
class MissionMeta:
    """What the caller knows about a mission; the writer adds the software versions.

    ``clock``: what the record timestamps are. Live logs leave it None (µs of the Unix wall
    clock). Lockstep logs say ``{"time_base": "sim", "t0_unix_us": T0}``: a record at
    ``t_us`` was made at simulated time ``(t_us - T0) / 1e6`` s, exactly.
    """

    rover: str
    endpoint: str
    started_unix: float
    """Start of the mission, s since the Unix epoch."""
    scenario: dict[str, Any] | None = None
    """``scenario_record(...)`` of the twin's scenario, or None (a real rover)."""
    seed: int | None = None
    clock: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def sidecar_dict(
    tlog_name: str,
    meta: MissionMeta,
    versions: dict[str, Any],
    frames: dict[str, int],
    first_us: int | None,
    last_us: int | None,
    complete: bool,
) -> dict[str, Any]:
    """The sidecar's content (pure). ``frames``: records per direction so far; ``first_us`` /
    ``last_us``: the first and last record timestamps (µs), None before the first."""
    duration = (last_us - first_us) / 1e6 if first_us is not None and last_us is not None else 0.0
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "tlog": tlog_name,
        "rover": meta.rover,
        "endpoint": meta.endpoint,
        **versions,
        "scenario": meta.scenario,
        "seed": meta.seed,
        "started_unix": meta.started_unix,
        "clock": meta.clock,
        "sysids": {"gcs": GCS_SYSTEM_ID, "rover": ROVER_SYSTEM_ID},
        "complete": complete,
        "frames": dict(frames),
        "first_us": first_us,
        "last_us": last_us,
        "duration_s": duration,
        **({"extra": meta.extra} if meta.extra else {}),
    }


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class MissionLogWriter:
    """Writes ``path`` (.tlog, both directions, in arrival order) and its sidecar.

    ``write(t_us, frame)`` costs an append to a buffer; the buffer goes to the file and is
    fsynced (``durable``) whenever the caller's clock has moved ``flush_period_s`` past the
    last flush. Written out is enough to survive the process (kill -9); the fsync is for the
    machine (power loss), and costs 0.5-2 ms each: ``durable=False`` suits a log re-written
    from another one (replay --fast) or made in lockstep, which fsyncs once at close. Call
    ``maybe_flush(now_us)`` from an idle loop, and ``close()`` at the end (also as a context
    manager). Raises MissionLogError (one line) when the files cannot be written. Not
    thread-safe: call it from one thread, or under the caller's lock.
    """

    def __init__(
        self,
        path: Path | str,
        meta: MissionMeta,
        flush_period_s: float = FLUSH_PERIOD_S,
        durable: bool = True,
        versions: dict[str, Any] | None = None,
    ) -> None:
        if not flush_period_s > 0:
            raise MissionLogError(f"flush period must be > 0 s, got {flush_period_s}")
        self.path = Path(path)
        self.sidecar = sidecar_path(self.path)
        self.meta = meta
        self.durable = durable
        self.versions = {} if versions is None else versions
        self._period_us = round(flush_period_s * 1e6)
        self._buf = bytearray()
        self._last_flush_us: int | None = None
        self.frames = {"uplink": 0, "downlink": 0, "other": 0}
        self.records = 0
        self.bytes_written = 0
        self.flushes = 0
        self.first_us: int | None = None
        self.last_us: int | None = None
        self._closed = False
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            self._write_sidecar(complete=False)
        except OSError as exc:
            raise MissionLogError(
                f"{self.path}: cannot write the mission log ({exc.strerror or exc}); "
                "give a path in a writable folder"
            ) from None

    def _write_sidecar(self, complete: bool) -> None:
        d = sidecar_dict(
            self.path.name, self.meta, self.versions, self.frames,
            self.first_us, self.last_us, complete,
        )  # fmt: skip
        _write_atomic(self.sidecar, json.dumps(d, indent=2, allow_nan=False) + "\n")

    def write(self, t_us: int, frame: bytes | bytearray) -> None:
        """Append one record: ``frame`` (one whole MAVLink frame) arrived or left at ``t_us``
        (µs, the log's clock). Flushes when ``t_us`` is a flush period past the last flush."""
        if self._closed:
            raise MissionLogError(f"{self.path}: the mission log is closed")
        rec = encode_record(t_us, frame)
        self._buf += rec
        sysid = frame_sysid(frame)
        key = (
            "uplink" if sysid == GCS_SYSTEM_ID
            else "downlink" if sysid == ROVER_SYSTEM_ID
            else "other"
        )  # fmt: skip
        self.frames[key] += 1
        self.records += 1
        self.bytes_written += len(rec)
        if self.first_us is None:
            self.first_us = t_us
        self.last_us = t_us
        if self._last_flush_us is None:
            self._last_flush_us = t_us
        self.maybe_flush(t_us)
        if len(self._buf) >= _BUFFER_LIMIT:
            self._drain()

    def maybe_flush(self, now_us: int) -> None:
        """Flush if ``now_us`` (the log's clock, µs) is a flush period past the last flush (or
        before it: the clock went back)."""
        last = self._last_flush_us
        if last is None:
            self._last_flush_us = now_us
            return
        if now_us - last >= self._period_us or now_us < last:
            self.flush()
            self._last_flush_us = now_us

    def _drain(self) -> None:
        view = memoryview(self._buf)
        done = 0
        try:
            while done < len(view):
                done += os.write(self._fd, view[done:])
        except OSError as exc:
            raise MissionLogError(
                f"{self.path}: cannot write the mission log ({exc.strerror or exc})"
            ) from None
        finally:
            view.release()
            del self._buf[:done]

    def flush(self) -> None:
        """Write out the buffer and, when ``durable``, fsync the file."""
        self._drain()
        if self.durable:
            os.fsync(self._fd)
        self.flushes += 1

    def close(self) -> dict[str, Any]:
        """Flush, close, and rewrite the sidecar with ``complete: true``; returns the sidecar."""
        if not self._closed:
            self.flush()
            if not self.durable:
                os.fsync(self._fd)  # once, so a finished log is on disk whatever the mode
            os.close(self._fd)
            self._closed = True
            self._write_sidecar(complete=True)
        return json.loads(self.sidecar.read_text(encoding="utf-8"))

    def abort(self) -> None:
        """Close the file without marking the log complete (what a crash leaves, minus the
        buffer, which is written out)."""
        if not self._closed:
            self._drain()
            os.close(self._fd)
            self._closed = True

    def __enter__(self) -> MissionLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _load_sidecar(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionLogError(
            f"{path}: no sidecar next to the log (a mission log is FILE.tlog + FILE.tlog.json; "
            "record one with spherebench record-tlog or the ground station)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionLogError(f"{path}: cannot read the sidecar ({exc})") from None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionLogError(
            f"{path}: the sidecar is not valid JSON (line {exc.lineno}: {exc.msg})"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise MissionLogError(
            f"{path}: not a spherebench mission-log sidecar (no format {FORMAT!r})"
        )
    if not isinstance(meta.get("format_version"), int) or meta["format_version"] > FORMAT_VERSION:
        raise MissionLogError(
            f"{path}: sidecar format_version {meta.get('format_version')!r} is not one this "
            f"spherebench reads (<= {FORMAT_VERSION})"
        )
    return meta


@dataclass
class MissionLog:
    """A mission log read back: records in file order, the sidecar, the split by direction and
    a time index. Times in ``records_between`` / ``index_at`` are seconds since the first
    record."""

    path: Path
    meta: dict[str, Any] | None
    records: list[TlogRecord]
    stats: TlogStats
    _order: list[int] = field(repr=False, default_factory=list)
    _times: list[int] = field(repr=False, default_factory=list)

    @classmethod
    def open(cls, path: Path | str, require_sidecar: bool = True) -> MissionLog:
        """Read ``path`` and its sidecar (MissionLogError, one line, when either is missing or
        garbled; damage inside the tlog is read through and described in ``problem``)."""
        path = Path(path)
        meta = _load_sidecar(sidecar_path(path)) if require_sidecar else None
        if meta is None and sidecar_path(path).exists():
            meta = _load_sidecar(sidecar_path(path))
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MissionLogError(f"{path}: cannot read the log ({exc.strerror or exc})") from None
        records, stats = read_tlog(data)
        if not records:
            raise MissionLogError(
                f"{path}: no MAVLink records in {len(data)} bytes (not a .tlog, or empty)"
            )
        log = cls(path, meta, records, stats)
        log._index()
        return log

    def _index(self) -> None:
        ts = [r.t_us for r in self.records]
        if all(a <= b for a, b in itertools.pairwise(ts)):
            self._order = list(range(len(ts)))
        else:  # a clock that stepped back: index by time, keep arrival order among equals
            self._order = sorted(range(len(ts)), key=ts.__getitem__)
        self._times = [ts[i] for i in self._order]

    @property
    def problem(self) -> str | None:
        """One line about damage read through in the tlog, or None."""
        return self.stats.problem

    @property
    def complete(self) -> bool:
        """The sidecar says the writer closed the log (False after a crash)."""
        return bool(self.meta and self.meta.get("complete"))

    @property
    def start_us(self) -> int:
        """Earliest timestamp, µs."""
        return self._times[0]

    @property
    def end_us(self) -> int:
        """Latest timestamp, µs."""
        return self._times[-1]

    @property
    def duration_s(self) -> float:
        """Span of the timestamps, s."""
        return (self.end_us - self.start_us) / 1e6

    def _sysid(self, role: str, default: int) -> int:
        ids = (self.meta or {}).get("sysids") or {}
        return int(ids.get(role, default))

    @cached_property
    def uplink(self) -> list[TlogRecord]:
        """Frames the ground station sent (its system id), in file order."""
        gcs = self._sysid("gcs", GCS_SYSTEM_ID)
        return [r for r in self.records if r.sysid == gcs]

    @cached_property
    def downlink(self) -> list[TlogRecord]:
        """Frames from the rover (its system id, radio included), in file order."""
        rover = self._sysid("rover", ROVER_SYSTEM_ID)
        return [r for r in self.records if r.sysid == rover]

    def index_at(self, t_s: float) -> int:
        """Position in time order of the first record at or after ``t_s`` (s since start)."""
        return bisect.bisect_left(self._times, self.start_us + round(t_s * 1e6))

    def records_between(self, t0_s: float, t1_s: float) -> list[TlogRecord]:
        """Records with ``t0_s <= t < t1_s`` (s since the first record), in time order."""
        lo, hi = self.index_at(t0_s), self.index_at(t1_s)
        return [self.records[i] for i in self._order[lo:hi]]


def install_pymavlink_dialect() -> Any:
    """Make ``mavutil.mavlink_connection(..., dialect="spherebench")`` (and mavlogdump.py's
    ``--dialect spherebench``) use protocol/_generated/spherebench.py, in this process only
    (nothing is written into pymavlink's folder; registered for both of mavutil's dialect
    packages, v10 and v20, since which one it imports depends on MAVLINK20). Returns the
    dialect module."""
    import pymavlink.dialects.v10 as v10
    import pymavlink.dialects.v20 as v20

    from protocol._generated import spherebench

    for pkg in (v10, v20):
        sys.modules[f"{pkg.__name__}.spherebench"] = spherebench
        pkg.spherebench = spherebench  # type: ignore[attr-defined]
    return spherebench
