"""``spherebench keygen FILE``: a MAVLink v2 signing key file (SIGNING.md), and the ground
station's ``--signing-key FILE`` option. The I/O edge of protocol.signing: the random key,
the file, the wall clock that starts the signing timestamp."""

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
    load_key_file,
    timestamp_at,
    write_key_file,
)


def cmd_keygen(args: argparse.Namespace) -> int:
    """Write a fresh random key (os.urandom, 32 bytes) to ``args.file`` with mode 0600; exit 2
    with one line when the file exists (without --force) or cannot be written."""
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
    k = sub.add_parser("keygen", help="make a MAVLink v2 signing key file (mode 0600)")
    k.add_argument("file", metavar="FILE", help="the key file to create")
    k.add_argument("--force", action="store_true", help="replace an existing file")
    k.add_argument("--json", action="store_true", help="print the result as JSON")
    k.set_defaults(func=cmd_keygen)
