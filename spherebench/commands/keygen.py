"""``spherebench keygen FILE``: a MAVLink v2 signing key file (docs/signing.md), and the ground
station's ``--signing-key FILE`` option; ``spherebench keygen --eeprom OUT.eep FILE``: the
rover's EEPROM image of that key (Intel HEX for avrdude), in the layout of the firmware's
avr/drivers/drv_sign_store.h. The I/O edge of protocol.signing and protocol.key_record: the
random key, the files, the wall clock that starts the signing timestamp; the image itself is
made by protocol.key_record's pure functions."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from protocol.key_record import eeprom_image, intel_hex
from protocol.signing import (
    KEY_LEN,
    SigningKeyError,
    load_key_file,
    timestamp_at,
    write_key_file,
    write_secret_file,
)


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
        print(
            f"keygen: {path}: {KEY_LEN}-byte signing key, mode 0600 (docs/signing.md: provisioning)"
        )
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
        "(avrdude -U eeprom:w:OUT.eep:i; docs/signing.md)",
    )
    k.add_argument("--force", action="store_true", help="replace an existing file")
    k.add_argument("--json", action="store_true", help="print the result as JSON")
    k.set_defaults(func=cmd_keygen)
