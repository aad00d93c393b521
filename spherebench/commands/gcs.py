"""``spherebench gcs``: the ground station, live (``spherebench replay`` flies it from a log).

    spherebench gcs --rover R [--joystick | --keyboard | --script FILE] [--mapping FILE]
                    [--save FILE.rrd] [--viewer auto|spawn|web|none] [--log FILE.tlog]
                    [--mavlink-out udpout:HOST:PORT] [--connect EP]... [--duration S] [--json]

The live ground station connects to the bridge (default tcp/127.0.0.1:7448), sends the
operator's input as MAVLink (groundstation.session), and shows, estimates and logs what comes
back (groundstation.station). Every mission is logged (default missions/R-<UTC>.tlog with its
sidecar). A bad flag value, a missing joystick without a fallback, or a bridge endpoint that
cannot be opened is one line on stderr and exit 2; SIGINT / SIGTERM end it cleanly.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bus.session import BRIDGE_DEFAULT_LISTEN, SessionError, open_session

if TYPE_CHECKING:  # the station (and the dialect it decodes) loads when a command runs
    from groundstation.station import Event, GroundStation

MISSIONS_DIR = Path("missions")
"""Where missions are logged unless --log says otherwise."""


def _print_event(ev: Event) -> None:
    start = "\r\x1b[2K" if sys.stderr.isatty() else ""  # over the status line, if any
    print(f"{start}gcs: [{ev.level}] {ev.text}", file=sys.stderr, flush=True)


def pendulum_filter() -> Any:
    """The ground's pendulum-angle filter (estimator.pendulum.PendulumKalman)."""
    from estimator.pendulum import PendulumKalman

    return PendulumKalman()


def battery_estimator(calibration: str | None = None) -> Any:
    """The ground's battery estimator with the pack's datasheet model (thesis table 3.6) and,
    given a divider calibration file (estimator.battery_calibration, made at the bench with a
    reference voltmeter), its gain; one-line CalibrationError for a bad file."""
    from estimator.battery import BatteryEstimator, EstimatorParams

    if calibration is None:
        return BatteryEstimator(EstimatorParams.from_pack())
    from groundstation.calibration_file import read_calibration

    gain = read_calibration(calibration).gain
    return BatteryEstimator(EstimatorParams.from_pack(voltage_scale=gain))


def open_station(
    args: argparse.Namespace,
    rover: str,
    started_unix: float,
    with_session: bool,
    log: Any = None,
) -> GroundStation:
    """A GroundStation with the parts the flags ask for (view, forwarder, estimators)."""
    from groundstation.mavlink_out import open_mavlink_out
    from groundstation.rerun_view import open_view, recording_id_for

    view = open_view(args.viewer, args.save, recording_id=recording_id_for(rover, started_unix))
    from groundstation.station import GroundStation, StationParts

    parts = StationParts(
        view=view,
        log=log,
        forward=open_mavlink_out(getattr(args, "mavlink_out", None)),
        pendulum=pendulum_filter(),
        battery=battery_estimator(getattr(args, "battery_calibration", None)),
        on_event=_print_event,
        wall_us=lambda now: round((now - _MONO0 + _WALL0) * 1e6),
    )
    session = None
    if with_session:
        from groundstation.session import GcsSession
        from spherebench.commands.keygen import gcs_signing

        session = GcsSession(**gcs_signing(args))
    return GroundStation(session, parts)


_MONO0 = time.monotonic()
_WALL0 = time.time()


def close_station(station: GroundStation) -> None:
    """Close the parts that hold resources (input, view, forwarder, log)."""
    p = station.parts
    for part in (p.input, p.view, p.forward):
        if part is not None:
            try:
                part.close()
            except Exception as exc:  # closing must not hide the mission's result
                print(f"gcs: closing {type(part).__name__}: {exc}", file=sys.stderr)
    if p.log is not None:
        p.log.close()


def _status_printer() -> Any:
    """Prints the status line in place on the terminal (stderr)."""

    def show(line: str) -> None:
        print(f"\r\x1b[2K{line}", end="", file=sys.stderr, flush=True)

    return show


def _input(args: argparse.Namespace) -> Any:
    from groundstation.input import open_input

    kind = "script" if args.script else "keyboard" if args.keyboard else "joystick"
    opened = open_input(
        kind, mapping=args.mapping, joystick_index=args.joystick_index, script=args.script,
        stream=sys.stderr,
    )  # fmt: skip
    if opened.notice:
        print(f"gcs: {opened.notice}", file=sys.stderr)
    print(f"gcs: input: {opened.source.describe()}", file=sys.stderr)
    return opened.source


def twin_scenario(session: Any, rover: str, timeout_s: float = 1.5) -> dict | None:
    """The scenario and seed of the twin flying ``rover`` (its twin/scenario queryable), or
    None when no twin answers within ``timeout_s`` (a real rover, a replay). Asked again every
    0.1 s: a session just opened learns the routes to the queryable only after a moment."""
    from bus.session import Keys

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            for reply in session.get(Keys(rover).twin_scenario, timeout=0.5):
                if reply.ok is not None:
                    return json.loads(reply.ok.payload.to_string())
        except Exception:  # a bad reply is no reply
            return None
        if time.monotonic() + 0.1 > deadline:
            return None
        time.sleep(0.1)


def _mission_log(
    args: argparse.Namespace, rover: str, started: float, endpoint: str, twin: dict | None
) -> Any:
    from protocol.mission_log import MissionLogWriter, MissionMeta
    from spherebench.provenance import software_versions

    if args.no_log:
        return None
    path = (
        Path(args.log)
        if args.log
        else MISSIONS_DIR / (time.strftime(f"{rover}-%Y%m%dT%H%M%SZ.tlog", time.gmtime(started)))
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = MissionMeta(
        rover=rover,
        endpoint=endpoint,
        started_unix=started,
        scenario=None if twin is None else twin["scenario"],
        seed=None if twin is None else twin["seed"],
    )
    print(f"gcs: logging every frame to {path} (+ {path.name}.json)", file=sys.stderr)
    return MissionLogWriter(path, meta, versions=software_versions())


def one_line_errors(command: str, fn: Any) -> Any:
    """``fn(args)`` with a bad value, file, device or endpoint reported as one line, exit 2."""
    from bridge.endpoint import EndpointError

    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except (ValueError, OSError, SessionError, EndpointError) as exc:
            print(f"spherebench {command}: {exc}", file=sys.stderr)
            return 2

    run.__doc__ = fn.__doc__
    return run


def cmd_gcs(args: argparse.Namespace) -> int:
    """``spherebench gcs``: drive rover ``--rover`` through the bridge until the script ends,
    ``--duration`` passes or SIGINT / SIGTERM; prints the mission's summary."""
    report_summary(run_gcs(args), args.json)
    return 0


def run_gcs(args: argparse.Namespace) -> dict:
    """The ground station of ``spherebench gcs`` (its flags in ``args``) until it ends; returns
    the mission's summary (GroundStation.summary, plus the log's path)."""
    from bus.session import check_rover
    from groundstation.app import ZenohGroundStation
    from spherebench.commands.zenoh_args import stop_on_signals

    rover = check_rover(args.rover)
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    from spherebench.commands.zenoh_args import zenoh_options

    options = zenoh_options(args, [], [BRIDGE_DEFAULT_LISTEN])  # --mode client: the router's
    connect = options.connect
    if args.mavlink_out is not None:
        from groundstation.mavlink_out import parse_mavlink_out

        parse_mavlink_out(args.mavlink_out)  # a bad value is refused before anything opens
    from spherebench.commands.keygen import gcs_signing

    gcs_signing(args)  # so is a bad signing key file
    if args.battery_calibration is not None:
        from groundstation.calibration_file import read_calibration

        read_calibration(args.battery_calibration)  # a bad file is refused before anything opens
    started = time.time()
    source = _input(args)
    station: GroundStation | None = None
    zs = None
    try:
        zs = open_session(options)
        print(f"gcs: {rover}: {options.describe()}", file=sys.stderr)
        twin = twin_scenario(zs, rover)
        log = _mission_log(args, rover, started, f"zenoh {', '.join(connect)}", twin)
        station = open_station(args, rover, started, with_session=True, log=log)
        station.parts.input = source
        show = _status_printer() if sys.stderr.isatty() and not args.json else None
        app = ZenohGroundStation(zs, rover, station, show=show)
        stop = threading.Event()
        until = source.finished if hasattr(source, "finished") else None
        with stop_on_signals(stop):
            app.run(stop, args.duration, until)
            if args.leave_armed:
                print("gcs: --leave-armed: the rover is left as it is", file=sys.stderr)
            else:
                print(f"gcs: {app.stop_rover()}", file=sys.stderr)
        app.close()
    finally:
        if station is not None:
            close_station(station)
        else:
            source.close()
        if zs is not None:
            zs.close()
    summary = station.summary()
    summary["log"] = None if station.parts.log is None else str(station.parts.log.path)
    return summary


def report_summary(summary: dict, as_json: bool) -> None:
    """Print a mission summary as JSON or as format_summary's lines."""
    from spherebench.output import emit

    emit(summary, as_json, format_summary(summary), drop=())


def format_summary(s: dict) -> list[str]:
    """The human summary of a mission: distance, top speed, estimator RMS, battery, link."""

    def f(x: float | None, fmt: str, unit: str) -> str:
        return "n/a" if x is None else f"{x:{fmt}} {unit}"

    def minutes(x: float | None) -> str:
        return "n/a" if x is None else "> 24 h" if x > 1440 else f"{x:.0f} min"

    est, bat = s["estimator"], s["battery"] or {}
    lines = [
        f"mission: {f(s['rover_time_s'], '.1f', 's')} of rover time, mode {s['mode']}",
        f"  distance {f(s['distance_m'], '.2f', 'm')}, top speed "
        f"{f(s['top_speed_mps'], '.2f', 'm/s')}",
        f"  pendulum estimate vs twin truth: RMS {f(est['rms_deg'], '.2f', 'deg')}, max "
        f"{f(est['max_deg'], '.2f', 'deg')} ({est['truth']})",
        f"  battery: SoC {f(bat.get('soc_pct'), '.1f', '%')}, charge used "
        f"{f(bat.get('charge_used_ah'), '.4f', 'Ah')}, remaining "
        f"{minutes(bat.get('remaining_min'))} at the present draw, "
        f"{minutes(bat.get('remaining_nominal_min'))} at the nominal mix",
        f"  frames: {s['frames']['up']} up, {s['frames']['down']} down, "
        f"{s['frames']['bad_crc']} bad CRC; {len(s['events'])} events",
    ]
    link = s.get("link")
    if link:
        got, missing = link["frames_received"], link["frames_missing"]
        pct = 100.0 * missing / (got + missing) if got + missing else 0.0
        lines.append(
            f"  link {link['link_state']} at the end: {got} rover frames, {missing} missing "
            f"({pct:.1f} %); {link['manual_control_sent']} MANUAL_CONTROL and "
            f"{link['commands_sent']} commands sent"
        )
    if s.get("failed_parts"):
        lines.append(f"  parts that failed: {s['failed_parts']}")
    return lines


def add_view_arguments(p: argparse.ArgumentParser) -> None:
    """--save, --viewer and --battery-calibration: what the station shows and assumes, for
    ``gcs`` and ``replay`` alike."""
    from groundstation.rerun_modes import MODES

    views = [m for m in MODES if m != "memory"]
    p.add_argument("--save", metavar="FILE.rrd", help="write the Rerun recording here")
    p.add_argument("--viewer", choices=views, default="auto", help="Rerun viewer (auto)")
    p.add_argument(
        "--battery-calibration", metavar="FILE.toml",
        help="the pack voltage divider's calibration (docs/groundstation.md: Battery estimate)",
    )  # fmt: skip


def add_parsers(sub: Any) -> None:
    """Add ``gcs`` to the top-level subparsers."""
    from groundstation.mavlink_out import add_mavlink_out_argument
    from spherebench.commands.zenoh_args import add_zenoh_arguments

    g = sub.add_parser("gcs", help="the ground station: drive, watch, estimate, log")
    g.add_argument("--rover", required=True, help="rover name (the <rover> of the Zenoh keys)")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--joystick", action="store_true", help="drive by joystick (default)")
    src.add_argument("--keyboard", action="store_true", help="drive by keyboard (a terminal)")
    src.add_argument("--script", metavar="FILE.toml", help="scripted input, headless")
    g.add_argument("--mapping", metavar="FILE.toml", help="joystick mapping (default gamepad)")
    g.add_argument("--joystick-index", type=int, default=0, help="SDL joystick index")
    add_view_arguments(g)
    g.add_argument("--log", metavar="FILE.tlog", help="mission log (default missions/)")
    g.add_argument("--no-log", action="store_true", help="do not log the mission")
    add_mavlink_out_argument(g)
    from spherebench.commands.keygen import add_signing_argument

    add_signing_argument(g)
    g.add_argument("--duration", type=float, help="stop after this many seconds")
    g.add_argument(
        "--leave-armed",
        action="store_true",
        help="on exit (Ctrl-C, q q, --duration, a finished script) leave the rover as it is; "
        "by default an armed rover is brought to a controlled stop and disarmed first",
    )
    g.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_zenoh_arguments(g, "nothing", BRIDGE_DEFAULT_LISTEN)
    g.set_defaults(func=one_line_errors("gcs", cmd_gcs))


__all__ = ["SessionError", "add_parsers", "cmd_gcs", "format_summary"]
