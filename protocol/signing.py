"""MAVLink v2 message signing (docs/signing.md): the check of a signed frame, the timestamp, and the
key file both ends load.

A signed frame carries incompat flag 0x01 and a 13-byte block after its CRC: link id (1 byte),
timestamp (6 bytes, little endian, 10 µs units since 2015-01-01 00:00 UTC) and the signature,
the first 6 bytes of SHA-256(secret key + header + payload + CRC + link id + timestamp).

The pure part (SigningState, timestamp_at) takes values and returns values. The key-file
functions at the end are the only I/O here, for the command-line edges.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

KEY_LEN = 32
"""Bytes of a MAVLink signing secret key."""
SIGNATURE_BLOCK_LEN = 13
EPOCH_2015_UNIX_S = 1420070400
"""2015-01-01 00:00:00 UTC, the signing timestamp's origin, as a Unix time (s)."""
TIMESTAMP_UNITS_PER_S = 100_000
"""The signing timestamp counts 10 µs units."""
NEW_STREAM_LIMIT = 60 * TIMESTAMP_UNITS_PER_S
"""A stream not seen before is taken if its timestamp is at most one minute behind ours (the
MAVLink spec's tolerance; the firmware's RC_LINK_SIGN_NEW_STREAM_LIMIT)."""
IFLAG_SIGNED = 0x01

OK = "ok"
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
REPLAY = "replay"
REJECT_REASONS = (UNSIGNED, BAD_SIGNATURE, REPLAY)
"""Why a frame is refused: no signature block; a signature not made with our key; a timestamp
not newer than its stream's last (a replayed frame), or a new stream more than a minute behind
ours."""

REJECT_TEXT = {
    UNSIGNED: "unsigned (a sender without signing, or signing off on the rover)",
    BAD_SIGNATURE: "signed with another key (a stranger, or the wrong key file)",
    REPLAY: "old or repeated signing timestamp (a replay)",
}
"""For the operator: each reason, and what usually causes it."""


class SigningKeyError(ValueError):
    """A signing key or key file is unusable; the message says which and how to fix it."""


def timestamp_at(unix_s: float) -> int:
    """The signing timestamp (10 µs units since 2015-01-01 UTC) of Unix time ``unix_s`` (s)."""
    return max(0, round((unix_s - EPOCH_2015_UNIX_S) * TIMESTAMP_UNITS_PER_S))


def check_key(key: bytes) -> bytes:
    """``key`` as bytes if it is a usable secret key (32 bytes, not all zero: common.xml's
    SETUP_SIGNING reads all zero as "signing off"); SigningKeyError otherwise."""
    key = bytes(key)
    if len(key) != KEY_LEN:
        raise SigningKeyError(f"a signing key is {KEY_LEN} bytes, this one has {len(key)}")
    if not any(key):
        raise SigningKeyError("an all-zero signing key means no signing: make one with keygen")
    return key


def signature(key: bytes, signed_part: bytes | bytearray | memoryview) -> bytes:
    """The 6 signature bytes of a frame whose bytes up to and including link id and timestamp
    (STX .. CRC, link id, timestamp) are ``signed_part``."""
    return hashlib.sha256(bytes(key) + bytes(signed_part)).digest()[:6]


@dataclass
class _Stream:
    last: int


class SigningState:
    """One link end's signing state: the secret key, our link id, our timestamp (never goes
    back) and the last timestamp accepted from every remote (sysid, compid, link id) stream.

    check() judges a whole received frame (CRC already checked) and, when it passes, records
    its timestamp; a frame is judged on its signature first, so a stranger without the key can
    neither add streams nor move a stream's timestamp.
    """

    def __init__(self, key: bytes, link_id: int = 0, timestamp: int = 0) -> None:
        if not 0 <= link_id <= 255:
            raise SigningKeyError(f"signing link id out of 0..255: {link_id}")
        if not 0 <= timestamp < 1 << 48:
            raise SigningKeyError(f"signing timestamp out of 48 bits: {timestamp}")
        self.key = check_key(key)
        self.link_id = link_id
        self.timestamp = timestamp
        """Ours, 10 µs units since 2015-01-01 UTC: the next frame we sign carries it."""
        self._streams: dict[tuple[int, int, int], _Stream] = {}

    def advance(self, timestamp: int) -> None:
        """Raise our timestamp to at least ``timestamp`` (a clock reading; it never goes back)."""
        self.timestamp = max(self.timestamp, int(timestamp))

    def check(self, frame: bytes | bytearray | memoryview) -> str:
        """OK, or the reason (REJECT_REASONS) a complete MAVLink v2 frame is refused."""
        frame = bytes(frame)
        if len(frame) < 3 or not frame[2] & IFLAG_SIGNED:
            return UNSIGNED
        body = frame[:-6]
        if not hmac.compare_digest(signature(self.key, body), frame[-6:]):
            return BAD_SIGNATURE
        block = frame[-SIGNATURE_BLOCK_LEN:]
        link_id = block[0]
        t = int.from_bytes(block[1:7], "little")
        key = (frame[5], frame[6], link_id)
        stream = self._streams.get(key)
        if stream is not None:
            if t <= stream.last:
                return REPLAY
            stream.last = t
        else:
            if t + NEW_STREAM_LIMIT < self.timestamp:
                return REPLAY
            self._streams[key] = _Stream(t)
        self.advance(t)
        return OK


class SigningClock:
    """Runs a SigningState's timestamp on with a monotonic clock (s): from the timestamp it has
    at the first reading, plus the time elapsed since (never back: SigningState.advance)."""

    def __init__(self, state: SigningState) -> None:
        self.state = state
        self._t0: tuple[float, int] | None = None  # (first now_s, the timestamp then)

    def tick(self, now_s: float) -> None:
        """Bring the timestamp to ``now_s`` on the caller's clock, s."""
        if self._t0 is None:
            self._t0 = (now_s, self.state.timestamp)
        t0, ts0 = self._t0
        self.state.advance(ts0 + math.floor((now_s - t0) * TIMESTAMP_UNITS_PER_S))


# --- key files (the I/O edge) ------------------------------------------------------------


def key_from_text(text: str, where: str) -> bytes:
    """The key of a key file's text (64 hex digits, surrounding white space ignored)."""
    hexkey = text.strip()
    try:
        key = bytes.fromhex(hexkey)
    except ValueError:
        key = b""
    if len(key) != KEY_LEN:
        raise SigningKeyError(
            f"{where}: not a signing key (64 hex digits expected): make one with "
            "`spherebench keygen FILE`"
        )
    try:
        return check_key(key)
    except SigningKeyError as exc:
        raise SigningKeyError(f"{where}: {exc}") from None


def load_key_file(path: Path | str) -> bytes:
    """The 32-byte key in key file ``path``; SigningKeyError (one line, with the fix) when it
    is missing, readable by group or others (it must be 0600), or not a key."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise SigningKeyError(
            f"signing key {path}: {exc.strerror}: make one with `spherebench keygen {path}`"
        ) from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"signing key {path}: not a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(
            f"signing key {path} is readable by others (mode {stat.S_IMODE(st.st_mode):04o}): "
            f"run `chmod 600 {path}`"
        )
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningKeyError(f"signing key {path}: cannot be read: {exc}") from None
    return key_from_text(text, f"signing key {path}")


def write_secret_file(path: Path | str, data: bytes, what: str, overwrite: bool = False) -> None:
    """Write ``data`` to ``path`` created with mode 0600 (never through a wider mode); an
    existing file is kept unless ``overwrite``. ``what`` names the contents in the one-line
    SigningKeyError raised when the file exists or cannot be written."""
    path = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise SigningKeyError(
            f"{path} exists: pick another name, or --force to replace the {what}"
        ) from None
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot be written: {exc.strerror}") from None
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)


def write_key_file(path: Path | str, key: bytes, overwrite: bool = False) -> None:
    """Write ``key`` to ``path`` as 64 hex digits and a newline, created with mode 0600 (never
    through a wider mode); an existing file is kept unless ``overwrite``."""
    key = check_key(key)
    write_secret_file(path, (key.hex() + "\n").encode("ascii"), "key", overwrite)
