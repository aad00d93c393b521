"""``spherebench router``: the Zenoh router that joins a bench across hosts.

    spherebench router --users FILE [--listen EP]... [--acl FILE.json5]

Listens on the endpoints given (default tcp/0.0.0.0:7449), lets in only the users of the
users file (``name:password`` lines; Zenoh usrpwd) and applies the access control of the ACL
file (default config/zenoh/acl.json5: only the user ``gcs`` may put on ``gcs/tx``). The
twin, bridge and ground station join it with ``--mode client --connect EP --user NAME
--password-file FILE``. Prints one line at start, stops cleanly (exit 0) on SIGINT / SIGTERM;
a bad file, endpoint or port in use is one line on stderr and exit 2 (bridge.router).
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any

from bridge.router import DEFAULT_ACL, RouterError, RouterOptions, open_router
from bus.session import ROUTER_DEFAULT_LISTEN


def cmd_router(args: argparse.Namespace) -> int:
    """``spherebench router``: run the router until SIGINT / SIGTERM."""
    from spherebench.commands.zenoh_args import stop_on_signals

    stop = threading.Event()
    with stop_on_signals(stop):  # from the start: a signal at any point is a clean stop
        options = RouterOptions(
            listen=tuple(args.listen or (ROUTER_DEFAULT_LISTEN,)),
            acl=Path(args.acl),
            users=None if args.users is None else Path(args.users),
        )
        try:
            router = open_router(options)
        except RouterError as exc:
            print(f"spherebench router: error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        try:
            print(f"spherebench router: {router.describe()}", flush=True)
            while not stop.wait(0.2):
                pass
        finally:
            router.close()
    print("spherebench router: stopped", flush=True)
    return 0


def add_parsers(sub: Any) -> None:
    """The ``router`` subcommand, added to ``spherebench``'s subparsers."""
    r = sub.add_parser("router", help="Zenoh router with login and access control (across hosts)")
    r.add_argument(
        "--listen", action="append", metavar="EP",
        help=f"Zenoh endpoint to listen on, repeatable (default {ROUTER_DEFAULT_LISTEN})",
    )  # fmt: skip
    r.add_argument(
        "--acl", default=str(DEFAULT_ACL), metavar="FILE.json5",
        help="access_control section (default config/zenoh/acl.json5)",
    )  # fmt: skip
    r.add_argument(
        "--users", metavar="FILE",
        help="who may log in: one name:password line per user (required)",
    )  # fmt: skip
    r.set_defaults(func=cmd_router)
