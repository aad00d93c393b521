"""The Zenoh flags every live command shares (``twin``, ``bridge``, ``gcs``, ``router``), the
options they make, and a clean stop on SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from bus.session import (
    MODES,
    ROUTER_DEFAULT_CONNECT,
    ZenohOptions,
    check_endpoint,
    check_options,
    read_password_file,
)


def zenoh_options(args: argparse.Namespace, listen: list[str], connect: list[str]) -> ZenohOptions:
    """The ZenohOptions of add_zenoh_arguments' flags, ``listen``/``connect`` when none are
    given (a client: no listen, the router's default endpoint); ValueError, one line."""
    mode = getattr(args, "mode", "peer")
    if mode == "client":
        listen, connect = [], [ROUTER_DEFAULT_CONNECT]
    listen = args.listen if args.listen is not None else listen
    connect = args.connect if args.connect is not None else connect
    for e in (*listen, *connect):
        check_endpoint(e)
    user, password = getattr(args, "user", None), None
    password_file = getattr(args, "password_file", None)
    if (user is None) != (password_file is None):
        raise ValueError("--user and --password-file go together: give both or neither")
    if password_file is not None:
        password = read_password_file(password_file)
    options = ZenohOptions(
        tuple(listen), tuple(connect), bool(args.multicast_scouting), mode, user, password
    )
    return check_options(options)


@contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set ``stop`` instead of killing the process."""

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def fail_line(command: str, exc: BaseException) -> int:
    """Print ``exc`` as one line ``spherebench COMMAND: error: ...`` on stderr; returns exit 2."""
    print(f"spherebench {command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 2


def add_zenoh_arguments(p: argparse.ArgumentParser, listen: str, connect: str) -> None:
    """--listen, --connect and --multicast-scouting, with their defaults named in --help."""
    p.add_argument(
        "--listen", action="append", metavar="EP",
        help=f"Zenoh endpoint to listen on, repeatable (default {listen})",
    )  # fmt: skip
    p.add_argument(
        "--connect", action="append", metavar="EP",
        help=f"Zenoh endpoint to connect to, repeatable (default {connect})",
    )  # fmt: skip
    p.add_argument(
        "--multicast-scouting", action="store_true",
        help="find peers by UDP multicast too (off by default: endpoints are explicit)",
    )  # fmt: skip
    p.add_argument(
        "--mode", choices=MODES, default="peer",
        help=f"peer (default), or client of a router (spherebench router; connects to "
        f"{ROUTER_DEFAULT_CONNECT} unless --connect, never listens)",
    )  # fmt: skip
    p.add_argument("--user", metavar="NAME", help="log in to the router as NAME (usrpwd)")
    p.add_argument(
        "--password-file", metavar="FILE", help="the password of --user, one line in FILE"
    )


QUIET_HELP = (
    "print only the start and stop lines (not a line on every change: ground station joined or "
    "left, peer answering or silent, endpoint switched, garbage; nor the frames/s every 10 s)"
)
