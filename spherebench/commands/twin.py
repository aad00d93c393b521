"""``spherebench twin``: the live twin over Zenoh (``spherebench bridge`` is its peer).

    spherebench twin --rover R [--scenario NAME|FILE] [--rate 1.0] [--duration S] [--quiet]
                     [--listen EP]... [--connect EP]... [--multicast-scouting]
                     [--mode peer|client] [--user NAME --password-file FILE]

The twin runs the closed-loop twin (C firmware in the loop) paced to the wall clock (sim.live),
behind the modelled NRF24 link, with the far side of its radio on the twin/* keys
(sim.twin_link). The bridge routes the ground station's keys to an endpoint (bridge.core).
Both are Zenoh peers with explicit endpoints and multicast scouting off unless asked for; by
default the twin listens on tcp/127.0.0.1:7447 and the bridge listens on tcp/127.0.0.1:7448
(for ground stations) and connects to the twin's. Across hosts both are clients of a router
(``--mode client``, bridge.router) and log in with ``--user`` / ``--password-file``. Both
print their Zenoh endpoints at start, then a line on every change (bridge.status_report: a
ground station joined or left, the peer answering or silent, the endpoint switched, garbage
dropped) and the frames/s each way every 10 s unless ``--quiet``, and stop cleanly, exit 0, on
SIGINT or SIGTERM. A bad endpoint string, a port in use, a bad scenario or a missing password
file is one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from typing import Any

from bus.session import (
    TWIN_DEFAULT_LISTEN,
    SessionError,
    check_rover,
    open_session,
    undeclare_all,
)
from sim.scenario import Scenario, ScenarioError, load_scenario
from sim.twin_link import ZenohGroundLink
from spherebench.commands.zenoh_args import (
    QUIET_HELP,
    add_zenoh_arguments,
    fail_line,
    stop_on_signals,
    zenoh_options,
)

DEFAULT_TWIN_SCENARIO = "demo"


class LiveTwin:
    """The twin of ``scenario`` on ``session`` as rover ``rover``, paced at ``rate`` x real time:
    run() in the calling thread, or start()/stop() in a thread of its own (tests, benchmarks).
    The Zenoh side (liveliness token included) is declared at construction and released when
    the run ends."""

    def __init__(
        self,
        session: Any,
        rover: str,
        scenario: Scenario,
        rate: float = 1.0,
        duration_s: float | None = None,
        stop_event: threading.Event | None = None,
    ) -> None:
        """``stop_event``: set it to end the run (a signal handler's, say); one of its own by
        default."""
        self.scenario = scenario
        self.rate = rate
        self.duration_s = duration_s
        self.stop_event = stop_event or threading.Event()
        self.started = threading.Event()
        self.link = ZenohGroundLink(session, rover)
        self._scenario_query = session.declare_queryable(
            self.link.keys.twin_scenario, self._answer_scenario
        )
        self.result: dict | None = None
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def _answer_scenario(self, query: Any) -> None:
        from sim.scenario_record import scenario_record

        try:
            body = {"scenario": scenario_record(self.scenario), "seed": self.scenario.seed}
            query.reply(self.link.keys.twin_scenario, json.dumps(body), encoding="application/json")
        except Exception:  # the querier may have gone
            pass
        finally:
            query.drop()

    def _close(self) -> None:
        self.link.close()
        undeclare_all((self._scenario_query,))

    def run(self) -> dict:
        """Fly until stopped (or the duration); returns the live run's summary."""
        from sim.live import run_live

        try:
            res = run_live(
                self.scenario,
                self.link,
                self.stop_event,
                rate=self.rate,
                duration_s=self.duration_s,
                on_start=self.started.set,
                observe=self.link.publish_truth,
            )
            self.result = res.summary
            return res.summary
        finally:
            self._close()
            self.started.set()

    def _run_in_thread(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # kept for whoever joins the thread
            self.error = exc

    def start(self) -> None:
        """Run in a daemon thread; returns once the twin is built and ticking."""
        self._thread = threading.Thread(target=self._run_in_thread, name="live-twin", daemon=True)
        self._thread.start()
        self.started.wait()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the run and wait for it (its liveliness token goes with it)."""
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._close()


def cmd_twin(args: argparse.Namespace) -> int:
    """``spherebench twin``: the live twin over Zenoh until SIGINT/SIGTERM (or --duration)."""
    stop = threading.Event()
    with stop_on_signals(stop):  # from the start: a signal at any point is a clean stop
        return _twin(args, stop)


def _twin(args: argparse.Namespace, stop: threading.Event) -> int:
    try:
        rover = check_rover(args.rover)
        if not args.rate > 0:
            raise ValueError(f"--rate must be > 0 (x real time), got {args.rate}")
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be > 0 s, got {args.duration}")
        scenario = load_scenario(args.scenario)
        if scenario.drive.mode != "closed-loop":
            raise ScenarioError(
                f'{scenario.name}: the live twin needs [drive] mode = "closed-loop", got '
                f"{scenario.drive.mode!r}"
            )
        options = zenoh_options(args, [TWIN_DEFAULT_LISTEN], [])
        session = open_session(options)
    except (ValueError, SessionError) as exc:
        return fail_line("twin", exc)
    try:
        twin = LiveTwin(session, rover, scenario, args.rate, args.duration, stop_event=stop)
        radio = scenario.radio
        link = (
            f"NRF24 {radio.air_rate // 1000} kbps, loss {radio.loss:g}"
            if radio.model == "nrf24"
            else "ideal radio"
        )
        print(
            f"spherebench twin: rover {rover}, scenario {scenario.name} at {args.rate:g}x real "
            f"time, {link}; zenoh peer {session.zid()} {options.describe()}",
            flush=True,
        )
        report_stop = threading.Event()
        reporter = _report_twin(twin, report_stop, args.quiet)
        summary = twin.run()
        report_stop.set()
        if reporter is not None:
            reporter.join(2.0)
        print(
            f"spherebench twin: stopped after {summary['sim_seconds']:.1f} s simulated in "
            f"{summary['wall_seconds']:.1f} s (max lag {1000 * summary['max_lag_s']:.0f} ms)",
            flush=True,
        )
        return 0
    finally:
        session.close()


def _report_twin(twin: LiveTwin, stop: threading.Event, quiet: bool) -> threading.Thread | None:
    """A thread printing the twin's report lines (bridge.status_report) until ``stop``."""
    if quiet:
        return None
    from bridge.status_report import TwinReport

    report = TwinReport()

    def loop() -> None:
        done = False
        while not done:
            done = stop.wait(0.5)  # once more after the stop: what came in its last moments
            link = twin.link
            for line in report.feed(link.samples_up, link.bytes_down, time.monotonic()):
                print(f"spherebench twin: {line}", flush=True)

    th = threading.Thread(target=loop, name="twin-report", daemon=True)
    th.start()
    return th


def add_parsers(sub: Any) -> None:
    """Add ``twin`` to the top-level subparsers."""
    t = sub.add_parser("twin", help="the live twin over Zenoh, paced to the wall clock")
    t.add_argument("--rover", required=True, help="rover name (the <rover> of the Zenoh keys)")
    t.add_argument(
        "--scenario", default=DEFAULT_TWIN_SCENARIO, metavar="NAME|FILE",
        help="closed-loop scenario: ground, physics, firmware, radio (default demo)",
    )  # fmt: skip
    t.add_argument("--rate", type=float, default=1.0, help="x real time (default 1)")
    t.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    t.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    add_zenoh_arguments(t, TWIN_DEFAULT_LISTEN, "nothing")
    t.set_defaults(func=cmd_twin)
