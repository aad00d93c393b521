"""The ``spherebench`` command line: one entry point, subcommands.

spherebench sim SCENARIO [--json] [--trace FILE.csv] [--plot FILE.png]
spherebench sim --list
spherebench bench sim [--duration S] [--json]
spherebench bench link [--duration S] [--seed N] [--json]
spherebench targets [--seed N] [--json] [--plot DIR]
spherebench record-tlog --scenario NAME|FILE --out FILE.tlog [--duration S] [--start-unix S]
spherebench bench bridge [--seconds S] [--json]
spherebench energy [--json]
spherebench bench battery [--scenario FILE.toml] [--battery-calibration FILE.toml] [--json]
spherebench twin --rover R [--scenario NAME|FILE] [--rate X] [--listen EP] [--connect EP]
spherebench bridge --rover R --endpoint twin | serial:PORT[@BAUD] | serial-raw:PORT[@BAUD]
                   | replay:FILE.tlog[@SPEED]
spherebench gcs --rover R [--joystick | --keyboard | --script FILE] [--save FILE.rrd] ...
spherebench replay FILE.tlog [--speed X] [--from S] [--fast] [--save FILE.rrd]
spherebench resim FILE.tlog [--firmware-param NAME=VALUE]... [--json]
spherebench bench estimator [--scenario FILE.toml] [--seed N] [--json]
spherebench demo [--out DIR] [--viewer none|auto|spawn|web]
spherebench keygen FILE [--eeprom OUT.eep] [--force] [--json]
spherebench router --users FILE [--listen EP]... [--acl FILE.json5]
spherebench hil --can INTERFACE:CHANNEL [--bitrate B] [--scenario NAME|FILE] [--json]
spherebench bench replay [--minutes M] [--log FILE.tlog] [--json]
spherebench bench soak [--minutes M] [--rate X] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING

from sim.scenario import ScenarioError, builtin_description, list_builtin, load_scenario
from spherebench.output import finite_json, write_plot_png, write_trace_csv

if TYPE_CHECKING:
    from sim.runner import RunResult

# The commands other modules add, and the help each gives: ``spherebench --help`` shows them
# without importing their modules, and a command's module is imported only when it runs (so
# ``spherebench gcs`` on a real rover never loads MuJoCo; tests/test_cli_start.py checks that
# these lines match the modules' own).
MODULE_COMMANDS: dict[str, tuple[str, str]] = {
    "twin": ("spherebench.live", "the live twin over Zenoh, paced to the wall clock"),
    "bridge": ("spherebench.live", "route the ground station's Zenoh keys to an endpoint"),
    "gcs": ("spherebench.gcs_cli", "the ground station: drive, watch, estimate, log"),
    "replay": ("spherebench.gcs_cli", "a mission log through the ground station, as live"),
    "mission": ("spherebench.mission_cli", "mission tools"),
    "resim": (
        "spherebench.mission_cli",
        "re-fly a mission log's recorded commands in the twin, report the departure",
    ),
    "hil": ("spherebench.hil_cli", "the twin's plant against a controller board on CAN"),
    "router": (
        "spherebench.router_cli",
        "Zenoh router with login and access control (across hosts)",
    ),
    "keygen": (
        "spherebench.keygen",
        "make a MAVLink v2 signing key file (mode 0600), or the rover's EEPROM image of one",
    ),
}
BENCH_MODULES = (
    "spherebench.bench_estimator",
    "spherebench.bench_replay",
    "spherebench.bench_soak",
)


def _progress_bar(total_s: float, enabled: bool):  # noqa: ANN202 - returns a callback or None
    if not enabled or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=round(total_s), unit="sim s", file=sys.stderr, leave=False)
    state = {"done": 0}

    def update(now: float) -> None:
        n = int(now) - state["done"]
        if n > 0:
            bar.update(n)
            state["done"] += n

    return update, bar.close


def run_and_report(result_args: argparse.Namespace) -> RunResult:
    """Load, run and report one scenario as the ``sim`` subcommand does."""
    sc = load_scenario(result_args.scenario)
    if result_args.seed is not None:
        if result_args.seed < 0:
            raise ScenarioError(f"--seed must be >= 0, got {result_args.seed}")
        sc = replace(sc, seed=result_args.seed)
    if result_args.duration is not None:
        if result_args.duration <= 0:
            raise ScenarioError(f"--duration must be > 0 s, got {result_args.duration}")
        sc = replace(sc, duration=result_args.duration)
    progress, close = _progress_bar(sc.duration, not result_args.json)
    try:
        from sim.runner import run_scenario

        result = run_scenario(sc, progress=progress)
    finally:
        close()
    if result_args.trace:
        write_trace_csv(result, Path(result_args.trace))
    if result_args.plot:
        write_plot_png(result, Path(result_args.plot))
    return result


def _print_human(summary: dict) -> None:
    f = summary["final"]
    print(
        f"{summary['scenario']}: {summary['sim_seconds']:.1f} s simulated in "
        f"{summary['wall_seconds']:.2f} s ({summary['realtime_factor']:.0f}x real time)"
    )
    print(
        f"  final x {f['x']:.3f} m, y {f['y']:.3f} m, speed {f['speed']:.3f} m/s, "
        f"pendulum {f['pendulum_forward_deg']:.1f} deg fwd / "
        f"{f['pendulum_lateral_deg']:.1f} deg lat"
    )
    print(
        f"  battery {100 * f['battery_soc']:.2f} % at {f['battery_voltage']:.2f} V, "
        f"{summary['charge_used_mah']:.1f} mAh used, max motor current "
        f"{summary['max_motor_current_a']:.2f} A"
    )
    print(f"  MuJoCo warnings: {', '.join(summary['warnings']) or 'none'}")


def cmd_sim(args: argparse.Namespace) -> int:
    """``spherebench sim``: run a scenario file or built-in scenario."""
    if args.list:
        for name in list_builtin():
            print(f"{name:28s} {builtin_description(name)}")
        return 0
    if not args.scenario:
        raise ScenarioError(
            "sim: give a scenario file or built-in name (see spherebench sim --list)"
        )
    result = run_and_report(args)
    if args.json:
        print(json.dumps(finite_json(result.summary), indent=2))
    else:
        _print_human(result.summary)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """``spherebench demo``: twin + bridge + ground station on loopback, a scripted mission,
    its log, Rerun recording, summary and plot (spherebench.demo)."""
    from spherebench.demo import run_demo
    from spherebench.gcs_cli import format_summary

    summary = run_demo(Path(args.out), viewer=args.viewer)
    print("\n".join(format_summary(summary)))
    print("  wrote " + ", ".join(summary["files"].values()))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``spherebench bench``: benchmarks, printed as ratios against a same-run baseline."""
    from spherebench.bench import bench_sim

    report = bench_sim(duration_s=args.duration, repeats=args.repeats)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for line in report["lines"]:
            print(line)
    return 0


def cmd_bench_battery(args: argparse.Namespace) -> int:
    """``spherebench bench battery``: the battery estimator against the twin on a mission; exit
    1 when a target is missed."""
    from spherebench.bench_battery import bench_battery, format_battery

    try:
        report = bench_battery(args.scenario, calibration=args.calibration)
    except (ValueError, FileNotFoundError) as exc:
        raise ScenarioError(str(exc)) from None
    print(json.dumps(finite_json(report), indent=2) if args.json else format_battery(report))
    t = report["targets"]
    ok = [report[k] is not None and report[k] <= t[k] for k in t]
    return 0 if all(ok) else 1


def cmd_bench_link(args: argparse.Namespace) -> int:
    """``spherebench bench link``: the default telemetry set against each NRF24 air rate; exit 1
    when it does not fit 250 kbps with the headroom it needs."""
    from spherebench.bench_link import bench_link

    try:
        report = bench_link(duration_s=args.duration, seed=args.seed)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if args.json:
        print(json.dumps(finite_json({k: v for k, v in report.items() if k != "lines"}), indent=2))
    else:
        print("\n".join(report["lines"]))
    return 0 if 250_000 in report["fits"] else 1


def cmd_record_tlog(args: argparse.Namespace) -> int:
    """``spherebench record-tlog``: a closed-loop scenario's mission log (what the ground
    station sent and received) as a .tlog, in lockstep."""
    from spherebench.record_tlog import DEFAULT_START_UNIX_S, record_tlog_file

    sc = load_scenario(args.scenario)
    if args.duration is not None:
        if args.duration <= 0:
            raise ScenarioError(f"--duration must be > 0 s, got {args.duration}")
        sc = replace(sc, duration=args.duration)
    start = DEFAULT_START_UNIX_S if args.start_unix is None else args.start_unix
    report = record_tlog_file(sc, Path(args.out), start)
    types = ", ".join(f"{k} {v}" for k, v in report["frames_by_type"].items())
    print(
        f"wrote {report['path']}: {report['records']} records, {report['bytes']} bytes, "
        f"{report['sim_seconds']:.1f} s of {report['scenario']} ({types})"
    )
    return 0


def cmd_bench_bridge(args: argparse.Namespace) -> int:
    """``spherebench bench bridge``: command latency and routed frames/s through the bridge on
    loopback Zenoh; exit 1 when a target is missed."""
    from spherebench.bench_bridge import bench_bridge

    if args.seconds <= 0:
        raise ScenarioError(f"--seconds must be > 0, got {args.seconds}")
    if args.commands < 1:
        raise ScenarioError(f"--commands must be >= 1, got {args.commands}")
    report = bench_bridge(seconds=args.seconds, commands=args.commands)
    if args.json:
        print(json.dumps(finite_json({k: v for k, v in report.items() if k != "lines"}), indent=2))
    else:
        print("\n".join(report["lines"]))
    return 0 if report["all_pass"] else 1


def cmd_targets(args: argparse.Namespace) -> int:
    """``spherebench targets``: every closed-loop target scenario, twin vs thesis vs target;
    exit 1 when a target is missed."""
    from tqdm import tqdm

    from spherebench.targets import ROWS, format_table, plot_targets, run_targets

    if args.seed < 0:
        raise ScenarioError(f"--seed must be >= 0, got {args.seed}")
    with tqdm(total=len(ROWS), desc="targets", disable=args.json, leave=False) as bar:

        def step(name: str) -> None:
            bar.set_postfix_str(name)
            bar.update(1)

        report = run_targets(seed=args.seed, progress=step, timing_scale=args.timing_scale)
    runs = report.pop("_runs")
    ok = all(c["pass"] for row in report["rows"] for c in row["checks"])
    report["all_pass"] = ok
    if args.plot:
        report["plots"] = [str(p) for p in plot_targets(runs, Path(args.plot))]
    if args.json:
        print(json.dumps(finite_json(report), indent=2))
    else:
        print("\n".join(format_table(report)))
        for p in report.get("plots", []):
            print(f"  wrote {p}")
    return 0 if ok else 1


def cmd_energy(args: argparse.Namespace) -> int:
    """``spherebench energy``: chapter 3's power budget, formula against thesis."""
    from spherebench.energy_report import energy_report, format_energy

    report = energy_report()
    if args.json:
        print(json.dumps(finite_json(report), indent=2))
    else:
        print("\n".join(format_energy(report)))
    return 0


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``spherebench``: every command in full (``command`` None), or
    ``command``'s in full and the others as their name and help only (any other string, ""
    for the top level alone: what ``main`` builds, so only the modules it runs are imported)."""
    p = argparse.ArgumentParser(
        prog="spherebench", description="Bench and twin for the spherical rover."
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("sim", help="run a scenario in lockstep, as fast as possible")
    s.add_argument("scenario", nargs="?", help="scenario TOML file or built-in name")
    s.add_argument("--list", action="store_true", help="list built-in scenarios")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--trace", metavar="FILE.csv", help="write the ground-truth trace as CSV")
    s.add_argument("--plot", metavar="FILE.png", help="write a PNG plot of the run")
    s.add_argument("--seed", type=int, help="override the scenario's seed")
    s.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    s.set_defaults(func=cmd_sim)

    d = sub.add_parser("demo", help="twin + bridge + ground station on loopback (headless)")
    d.add_argument("--out", default="out", help="output folder (default: out)")
    d.add_argument(
        "--viewer", choices=("none", "auto", "spawn", "web"), default="none",
        help="Rerun viewer while it runs (default none: the .rrd is saved either way)",
    )  # fmt: skip
    d.set_defaults(func=cmd_demo)

    t = sub.add_parser("targets", help="closed-loop targets: twin vs thesis vs target")
    t.add_argument("--seed", type=int, default=1, help="sensor-noise seed (default 1)")
    t.add_argument("--json", action="store_true", help="print the report as JSON")
    t.add_argument(
        "--timing-scale",
        type=float,
        default=None,
        metavar="K",
        help="[firmware] timing_scale for every scenario: 1 the Mega's delays (the scenarios' "
        "default), 2 doubled, 0 the ideal loop",
    )
    t.add_argument("--plot", metavar="DIR", help="write speed_steps.png and circle.png here")
    t.set_defaults(func=cmd_targets)

    r = sub.add_parser(
        "record-tlog", help="record a closed-loop scenario's mission log (both ways) as .tlog"
    )
    r.add_argument("--scenario", required=True, help="scenario TOML file or built-in name")
    r.add_argument("--out", required=True, metavar="FILE.tlog", help="the log to write")
    r.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    r.add_argument(
        "--start-unix", type=float, help="timestamp of t = 0, s since 1970 (default 2026-01-01)"
    )
    r.set_defaults(func=cmd_record_tlog)

    e = sub.add_parser("energy", help="chapter 3's power budget: formula vs thesis")
    e.add_argument("--json", action="store_true", help="print the budget as JSON")
    e.set_defaults(func=cmd_energy)

    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="bench", required=True)
    bs = bsub.add_parser("sim", help="twin speed against bare mj_step on the same model")
    bs.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    bs.add_argument("--repeats", type=int, default=3, help="runs per measurement (best is kept)")
    bs.add_argument("--json", action="store_true", help="print the report as JSON")
    bs.set_defaults(func=cmd_bench)
    bl = bsub.add_parser("link", help="default telemetry against each NRF24 air rate")
    bl.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    bl.add_argument("--seed", type=int, default=1, help="loss seed (default 1)")
    bl.add_argument("--json", action="store_true", help="print the report as JSON")
    bl.set_defaults(func=cmd_bench_link)
    bb = bsub.add_parser("bridge", help="command latency and frames/s through the Zenoh bridge")
    bb.add_argument("--seconds", type=float, default=3.0, help="length of the throughput run")
    bb.add_argument("--commands", type=int, default=300, help="commands timed for latency")
    bb.add_argument("--json", action="store_true", help="print the report as JSON")
    bb.set_defaults(func=cmd_bench_bridge)
    bbat = bsub.add_parser("battery", help="battery estimator against the twin on a mission")
    bbat.add_argument(
        "--scenario", default="battery_mission_60min", help="closed-loop scenario file or name"
    )
    bbat.add_argument(
        "--battery-calibration",
        "--calibration",  # the old name, kept
        dest="calibration",
        metavar="FILE.toml",
        help="the pack voltage divider's calibration, as `gcs --battery-calibration` takes it "
        "(default: simulate the voltmeter reading)",
    )
    bbat.add_argument("--json", action="store_true", help="print the report as JSON")
    bbat.set_defaults(func=cmd_bench_battery)
    if command in (None, "bench"):
        for name in BENCH_MODULES:
            import_module(name).add_parsers(bsub)

    wanted = {m for n, (m, _) in MODULE_COMMANDS.items() if command is None or n == command}
    for module in dict.fromkeys(m for m, _ in MODULE_COMMANDS.values()):  # in order, once
        if module in wanted:
            import_module(module).add_parsers(sub)
    for name, (_, help_) in MODULE_COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=help_)  # a stub: its module is imported when it runs
    return p


def _first_command(argv: list[str]) -> str:
    """The subcommand named in ``argv`` ("" when none is: then only the top level is built)."""
    return next((a for a in argv if not a.startswith("-")), "")


def _is_error(exc: BaseException, module: str, name: str) -> bool:
    """Whether ``exc`` is ``module.name``, without importing ``module`` (not imported: the
    command never ran its code, so it cannot be one of its errors)."""
    m = sys.modules.get(module)
    return m is not None and isinstance(exc, getattr(m, name))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spherebench`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_first_command(argv)).parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        for line in str(exc).splitlines():  # one line per error, all of them at once
            print(f"spherebench: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("spherebench: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if _is_error(exc, "sim.firmware", "FirmwareError"):
            print(f"spherebench: firmware: {exc}", file=sys.stderr)
            return 2
        if _is_error(exc, "sim.runner", "SimulationError"):
            print(f"spherebench: simulation failed: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
