"""``spherebench hil --can INTERFACE:CHANNEL``: the twin's plant against a controller board on
CAN (sim.hil_plant), python-can bus by configuration, paced to real time; prints the
closed-loop metrics, the targets they meet (spherebench.commands.targets, with 10 % allowed
over CAN) and the CAN counters of both sides.
"""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any

from sim.hil_plant import FaultPlan, HilError, parse_fault

HIL_TARGET_MARGIN = 0.10
"""Over CAN, a target row passes within this fraction of its bound (issue 6)."""


def parse_can_spec(text: str) -> tuple[str, str]:
    """``INTERFACE:CHANNEL`` (split at the first colon; the channel may hold more) ->
    (interface, channel); HilError naming the fix otherwise."""
    import can

    interface, sep, channel = text.partition(":")
    valid = sorted(can.VALID_INTERFACES)
    if not sep or not interface or not channel:
        raise HilError(
            f"--can {text!r}: expected INTERFACE:CHANNEL, e.g. slcan:/dev/ttyACM0, "
            "socketcan:can0, pcan:PCAN_USBBUS1, virtual:bench"
        )
    if interface not in can.VALID_INTERFACES:
        raise HilError(f"--can {text!r}: unknown python-can interface {interface!r} "
                       f"(one of {', '.join(valid)})")  # fmt: skip
    return interface, channel


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_can_opts(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` bus options (ints, floats, true/false, else strings); HilError when one
    has no ``=`` or an empty key."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise HilError(f"--can-opt {item!r}: expected KEY=VALUE, e.g. sleep_after_open=0")
        out[key.strip()] = _value(value.strip())
    return out


def open_bus(interface: str, channel: str, bitrate: int | None, opts: dict[str, Any]) -> Any:
    """A python-can bus; HilError (one line) when the adapter cannot be opened."""
    import can

    kwargs = dict(opts)
    if bitrate is not None:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HilError(
            f"cannot open CAN bus {interface}:{channel} ({reason}): check the adapter, the "
            "channel name and the bitrate"
        ) from None


def close_bus(bus: Any) -> None:
    """Shut ``bus`` down; an adapter that has already gone away is not an error here."""
    import can

    try:
        bus.shutdown()
    except (can.CanError, OSError):
        pass


def target_checks(name: str, metrics: dict) -> list[dict]:
    """The targets row of scenario ``name`` (spherebench.commands.targets.ROWS), each check with its
    value, bound, the bound widened by HIL_TARGET_MARGIN, and whether it meets that."""
    from spherebench.commands.targets import ROWS

    out = []
    for _, scenario, checks in ROWS:
        if scenario != name:
            continue
        for c in checks:
            v = c.read(metrics)
            wide = c.bound * (1 + HIL_TARGET_MARGIN if c.upper else 1 - HIL_TARGET_MARGIN)
            ok = v is not None and (v <= wide if c.upper else v >= wide)
            out.append({"check": c.name, "value": v, "target": c.bound, "hil_bound": wide,
                        "pass": ok})  # fmt: skip
    return out


def format_summary(s: dict) -> list[str]:
    """Human-readable lines of a HIL run's summary."""
    m, c, b = s["metrics"], s["can"], s["board"]
    lines = [
        f"hil {s['scenario']} over {s['bus']}: {s['sim_seconds']:.2f} s of plant time in "
        f"{s['wall_seconds']:.2f} s (x{s['realtime_factor']:.2f}), max lag {s['max_lag_s']:.3f} s, "
        f"{s['resyncs']} resyncs",
        "  board modes: " + ", ".join(f"{e['t']:.2f} s {e['mode']}" for e in s["modes"]),
    ]
    if s["plant_lost"]:
        lines.append(
            "  board flagged the plant: "
            + ", ".join(
                f"{e['t']:.2f} s {'lost' if e['lost'] else 'back'}" for e in s["plant_lost"]
            )
        )
    if "rise_time_s" in m:
        f = lambda v, u: "n/a" if v is None else f"{v:.3g}{u}"  # noqa: E731
        lines.append(
            f"  speed step: rise {f(m['rise_time_s'], ' s')}, settle "
            f"{f(m['settling_time_s'], ' s')}, overshoot {f(m['overshoot_pct'], ' %')}"
        )
    for t in s["targets"]:
        v = "n/a" if t["value"] is None else f"{t['value']:.3g}"
        lines.append(f"    {t['check']:36s} {v:>8s}  target {t['target']:g} (HIL "
                     f"{t['hil_bound']:.3g})  {'pass' if t['pass'] else 'FAIL'}")  # fmt: skip
    load = c["bus_load_worst_case"]
    lines.append(
        f"  CAN: sent {c['frames_tx']['sample']} sample + {c['frames_tx']['tunnel']} tunnel "
        f"frames; received {c['frames_rx']['setpoint']} setpoints, {c['frames_rx']['status']} "
        f"status, {c['frames_rx']['tunnel']} tunnel, {c['frames_rx']['bad']} bad; bus load "
        + ("n/a" if load is None else f"{100 * load:.1f} %")
        + f" of {c['bitrate'] // 1000} kbit/s (worst-case stuffing)"
    )
    if b:
        lines.append(
            f"  board: {b.get('sets_ok', 0)} sets, {b.get('ticks_missed', 0)} missed, "
            f"{b.get('frames_lost', 0)} frames lost, {b.get('frames_late', 0)} late, "
            f"{b.get('frames_bad', 0)} bad, plant lost {b.get('plant_lost_events', 0)}x, "
            f"{b.get('overruns', 0)} overruns"
        )
    return lines


def cmd_hil(args: argparse.Namespace) -> int:
    """``spherebench hil``: exit 0 when the board flew the run, 1 when it never answered or a
    target missed, 2 on bad input."""
    from sim.scenario import ScenarioError, load_scenario
    from spherebench.output import emit

    try:
        interface, channel = parse_can_spec(args.can)
        opts = parse_can_opts(args.can_opt)
        drop, late = [], []
        for text in args.fault:
            kind, window = parse_fault(text)
            (drop if kind == "drop" else late).append(window)
        if args.bitrate is not None and args.bitrate <= 0:
            raise HilError(f"--bitrate must be > 0 bit/s, got {args.bitrate}")
        scenario = load_scenario(args.scenario)
        bus = open_bus(interface, channel, args.bitrate, opts)
    except (HilError, ScenarioError) as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    from sim.hil_plant import run_hil

    try:
        summary = run_hil(
            bus,
            scenario,
            threading.Event(),
            args.duration,
            FaultPlan(tuple(drop), tuple(late)),
            args.bitrate or 500_000,
        )
    except HilError as exc:
        print(f"spherebench: hil failed: {exc}", file=sys.stderr)
        return 1
    finally:
        close_bus(bus)
    summary.pop("trace")
    summary["bus"] = f"{interface}:{channel}"
    summary["targets"] = target_checks(scenario.name, summary["metrics"])
    answered = summary["can"]["frames_rx"]["setpoint"] > 0
    emit(summary, args.json, format_summary(summary), drop=())
    if not answered:
        print(
            f"spherebench: the board never answered on {interface}:{channel}: is it powered, "
            "on this bus, at this bitrate?",
            file=sys.stderr,
        )
        return 1
    return 0 if all(t["pass"] for t in summary["targets"]) else 1


def add_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``hil`` on the ``spherebench`` subcommand parser."""
    h = sub.add_parser("hil", help="the twin's plant against a controller board on CAN")
    h.add_argument(
        "--can",
        required=True,
        metavar="INTERFACE:CHANNEL",
        help="python-can bus, e.g. slcan:/dev/ttyACM0, socketcan:can0",
    )
    h.add_argument("--bitrate", type=int, help="CAN bit rate, bit/s (default: the adapter's)")
    h.add_argument(
        "--can-opt",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra python-can bus option, repeatable (e.g. sleep_after_open=0)",
    )
    h.add_argument(
        "--scenario", default="speed_step_1mps", help="closed-loop scenario file or name"
    )
    h.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    h.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="drop:T0:T1|late:T:DELAY",
        help="withhold sample frames in [T0, T1) s, or delay one by DELAY s",
    )
    h.add_argument("--json", action="store_true", help="print the summary as JSON")
    h.set_defaults(func=cmd_hil)
