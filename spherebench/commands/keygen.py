"""``spherebench keygen FILE``: a MAVLink v2 signing key file (SIGNING.md), and the ground
station's ``--signing-key FILE`` option; ``spherebench keygen --eeprom OUT.eep FILE``: the
rover's EEPROM image of that key (Intel HEX for avrdude), in the layout of the firmware's
avr/drivers/drv_sign_store.h. The I/O edge of protocol.signing: the random key, the files, the
wall clock that starts the signing timestamp; the image itself is made by pure functions."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from protocol.signing import (
    KEY_LEN,
    SigningKeyError,
    check_key,
    load_key_file,
    timestamp_at,
    write_key_file,
    write_secret_file,
)

EEPROM_MAGIC = b"SBK1"
"""The key record's first 4 bytes (drv_sign_store.h)."""
EEPROM_KEY_RECORD_LEN = 38
"""Key record: magic (4), key (32), CRC-16/CCITT-FALSE over both, little endian (2)."""
EEPROM_RING_ADDR = 64
"""EEPROM offset of the timestamp ring."""
EEPROM_SLOT_LEN = 8
"""A timestamp record: timestamp (6, little endian), CRC-8 over seq + timestamp, seq."""
EEPROM_SLOTS = 128
"""Slots in the ring (the record with sequence number s lives in slot s mod 128)."""
EEPROM_IMAGE_LEN = EEPROM_RING_ADDR + EEPROM_SLOTS * EEPROM_SLOT_LEN
"""Bytes of the image keygen writes (1088): key record, gap, the whole ring."""
EEPROM_SIZE = 4096
"""The ATmega2560's EEPROM, bytes."""
TIMESTAMP_MAX = (1 << 48) - 1


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of ``data``."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
    return crc


def crc8(data: bytes) -> int:
    """CRC-8 (poly 0x07, init 0, no reflection, no final xor) of ``data``."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07 if crc & 0x80 else crc << 1) & 0xFF
    return crc


def eeprom_key_record(key: bytes) -> bytes:
    """The 38-byte key record of ``key`` (EEPROM offset 0). Raises SigningKeyError for a key
    that is not 32 bytes or all zero."""
    body = EEPROM_MAGIC + check_key(key)
    return body + crc16_ccitt_false(body).to_bytes(2, "little")


def eeprom_timestamp_record(seq: int, timestamp: int) -> bytes:
    """The 8-byte ring record of sequence number ``seq`` (0..255) and ``timestamp`` (10 µs
    units since 2015-01-01 UTC, 48 bits), in the order the firmware writes it."""
    if not 0 <= seq <= 255:
        raise ValueError(f"timestamp record sequence number out of 0..255: {seq}")
    if not 0 <= timestamp <= TIMESTAMP_MAX:
        raise ValueError(f"signing timestamp out of 48 bits: {timestamp}")
    ts = timestamp.to_bytes(6, "little")
    return ts + bytes((crc8(bytes((seq,)) + ts), seq))


def eeprom_image(key: bytes, timestamp: int) -> bytes:
    """The EEPROM's first EEPROM_IMAGE_LEN bytes for a freshly provisioned rover: the key
    record, erased gap, and a ring holding one record (seq 0, ``timestamp``) with every other
    slot erased (0xFF), so no record of an earlier key's ring can outrank it."""
    image = bytearray(b"\xff" * EEPROM_IMAGE_LEN)
    image[:EEPROM_KEY_RECORD_LEN] = eeprom_key_record(key)
    image[EEPROM_RING_ADDR : EEPROM_RING_ADDR + EEPROM_SLOT_LEN] = eeprom_timestamp_record(
        0, timestamp
    )
    return bytes(image)


def intel_hex(data: bytes, base: int = 0, width: int = 16) -> str:
    """``data`` at address ``base`` as Intel HEX text: data records of ``width`` bytes, then
    the end-of-file record (addresses below 64 KB only: no extended address records)."""
    if base < 0 or base + len(data) > 0x10000:
        raise ValueError("Intel HEX without extended records: the data must fit below 64 KB")
    lines = []
    for off in range(0, len(data), width):
        chunk = data[off : off + width]
        addr = base + off
        rec = bytes((len(chunk), addr >> 8, addr & 0xFF, 0x00)) + chunk
        lines.append(f":{rec.hex().upper()}{(-sum(rec)) & 0xFF:02X}")
    lines.append(":00000001FF")
    return "\n".join(lines) + "\n"


def write_eeprom_file(path: Path, key: bytes, timestamp: int, overwrite: bool = False) -> int:
    """Write the EEPROM image of ``key`` and ``timestamp`` to ``path`` as Intel HEX, mode 0600
    (it holds the key); an existing file is kept unless ``overwrite``. Returns the image's
    length in bytes. Raises SigningKeyError (one line) when the file cannot be written."""
    image = eeprom_image(key, timestamp)
    write_secret_file(path, intel_hex(image).encode("ascii"), "image", overwrite)
    return len(image)


def cmd_eeprom(args: argparse.Namespace) -> int:
    """``keygen --eeprom OUT FILE``: the EEPROM image of key file FILE (checked as the ground
    station checks it) with the signing timestamp of the wall clock now; exit 2 with one line
    for a bad key file or an unwritable / existing OUT."""
    out = Path(args.eeprom)
    try:
        key = load_key_file(args.file)
        ts = timestamp_at(time.time())
        n = write_eeprom_file(out, key, ts, overwrite=args.force)
    except SigningKeyError as exc:
        print(f"spherebench keygen: {exc}", file=sys.stderr)
        return 2
    flash = f"avrdude -p m2560 -c <programmer> -P <port> -U eeprom:w:{out}:i"
    if args.json:
        print(json.dumps({"eeprom": str(out), "key_file": str(args.file), "bytes": n,
                          "timestamp": ts, "avrdude": flash}))  # fmt: skip
    else:
        print(f"keygen: {out}: EEPROM image of {args.file} ({n} B, Intel HEX, mode 0600); "
              f"at the bench: {flash}")  # fmt: skip
    return 0


def cmd_keygen(args: argparse.Namespace) -> int:
    """Write a fresh random key (os.urandom, 32 bytes) to ``args.file`` with mode 0600; exit 2
    with one line when the file exists (without --force) or cannot be written. With
    ``--eeprom OUT``: the EEPROM image of the existing key file instead (cmd_eeprom)."""
    if getattr(args, "eeprom", None) is not None:
        return cmd_eeprom(args)
    path = Path(args.file)
    key = os.urandom(KEY_LEN)
    try:
        write_key_file(path, key, overwrite=args.force)
    except SigningKeyError as exc:
        print(f"spherebench keygen: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"file": str(path), "mode": "0600", "bytes": KEY_LEN}))
    else:
        print(f"keygen: {path}: {KEY_LEN}-byte signing key, mode 0600 (SIGNING.md: provisioning)")
    return 0


def gcs_signing(args: argparse.Namespace) -> dict[str, Any]:
    """GcsSession keyword arguments for ``--signing-key FILE`` (none without it): the key, and
    the signing timestamp from the wall clock now. Raises SigningKeyError (a ValueError, one
    line with the fix) for a missing, unprotected or malformed key file."""
    path = getattr(args, "signing_key", None)
    if path is None:
        return {}
    return {
        "signing_key": load_key_file(path),
        "signing_link_id": 0,
        "signing_timestamp": timestamp_at(time.time()),
    }


def add_signing_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--signing-key FILE`` option of a ground-station command."""
    parser.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink v2 signing key file (spherebench keygen; mode 0600): sign what is sent, "
        "accept only rover frames signed with it",
    )


def add_parsers(sub: Any) -> None:
    """The ``keygen`` subcommand, added to ``spherebench``'s subparsers."""
    k = sub.add_parser(
        "keygen",
        help="make a MAVLink v2 signing key file (mode 0600), or the rover's EEPROM image of one",
    )
    k.add_argument("file", metavar="FILE", help="the key file to create (with --eeprom: to read)")
    k.add_argument(
        "--eeprom",
        metavar="OUT.eep",
        help="write the rover's EEPROM image of key file FILE as Intel HEX instead "
        "(avrdude -U eeprom:w:OUT.eep:i; SIGNING.md)",
    )
    k.add_argument("--force", action="store_true", help="replace an existing file")
    k.add_argument("--json", action="store_true", help="print the result as JSON")
    k.set_defaults(func=cmd_keygen)
