"""``spherebench bridge``: route the ground station's Zenoh keys to an endpoint (the twin, a
serial radio gateway, a raw serial port, a recorded mission) until SIGINT/SIGTERM.

    spherebench bridge --rover R --endpoint twin [--quiet] [--listen EP]... [--connect EP]...
                     [--multicast-scouting] [--mode peer|client]
                     [--user NAME --password-file FILE]

By default it listens on tcp/127.0.0.1:7448 (for ground stations) and connects to the twin's
tcp/127.0.0.1:7447; it prints a line on every change of its status (bridge.status_report)
unless ``--quiet``. A bad endpoint string, a port in use or a missing password file is one line
on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import json
import queue
import threading
import time
from typing import Any

from bridge.endpoint import ACCEPTED_FORMS, EndpointError
from bus.session import (
    BRIDGE_DEFAULT_LISTEN,
    TWIN_DEFAULT_LISTEN,
    SessionError,
    check_rover,
    open_session,
)
from spherebench.commands.zenoh_args import (
    QUIET_HELP,
    add_zenoh_arguments,
    fail_line,
    stop_on_signals,
    zenoh_options,
)


def cmd_bridge(args: argparse.Namespace) -> int:
    """``spherebench bridge``: route the ground station's keys to an endpoint until
    SIGINT/SIGTERM."""
    stop = threading.Event()
    with stop_on_signals(stop):  # from the start: a signal at any point is a clean stop
        return _bridge(args, stop)


def _bridge(args: argparse.Namespace, stop: threading.Event) -> int:
    from bridge.core import Bridge
    from bridge.status_report import BridgeReport

    try:
        rover = check_rover(args.rover)
        options = zenoh_options(args, [BRIDGE_DEFAULT_LISTEN], [TWIN_DEFAULT_LISTEN])
        from bridge.endpoint import parse_endpoint

        parse_endpoint(args.endpoint)  # a bad string fails before any socket is opened
        session = open_session(options)
    except (ValueError, SessionError) as exc:
        return fail_line("bridge", exc)
    try:
        bridge = Bridge(session, rover, args.endpoint)
        try:
            bridge.start()
        except (ValueError, EndpointError) as exc:
            return fail_line("bridge", exc)
        print(
            f"spherebench bridge: rover {rover}, endpoint {bridge.endpoint.text}; zenoh peer "
            f"{session.zid()} {options.describe()}",
            flush=True,
        )
        statuses: queue.SimpleQueue[dict] = queue.SimpleQueue()

        def on_status(sample: Any) -> None:
            try:
                statuses.put(json.loads(sample.payload.to_string()))
            except ValueError:
                pass

        sub = None if args.quiet else session.declare_subscriber(bridge.keys.status, on_status)
        report = BridgeReport()
        done = False
        while not done:
            done = stop.wait(0.2)  # once more after the stop: the statuses still queued
            while not statuses.empty():
                for line in report.feed(statuses.get_nowait(), time.monotonic()):
                    print(f"spherebench bridge: {line}", flush=True)
        if sub is not None:
            sub.undeclare()
        bridge.stop()
        print("spherebench bridge: stopped", flush=True)
        return 0
    finally:
        session.close()


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``bridge`` to the top-level subparsers."""
    b = sub.add_parser("bridge", help="route the ground station's Zenoh keys to an endpoint")
    b.add_argument("--rover", required=True, help="rover name (the <rover> of the Zenoh keys)")
    b.add_argument("--endpoint", required=True, help=f"one of {ACCEPTED_FORMS}")
    b.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    add_zenoh_arguments(b, BRIDGE_DEFAULT_LISTEN, TWIN_DEFAULT_LISTEN)
    b.set_defaults(func=cmd_bridge)
