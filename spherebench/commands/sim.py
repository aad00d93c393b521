"""``spherebench sim``: one scenario in lockstep, as fast as possible (summary, trace, plot)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.scenario import ScenarioError, builtin_description, list_builtin, load_scenario
from spherebench.output import finite_json, write_plot_png, write_trace_csv

if TYPE_CHECKING:
    from sim.runner import RunResult


def _progress_bar(total_s: float, enabled: bool) -> tuple[Callable[[float], None] | None, Any]:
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


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``sim`` to the top-level subparsers."""
    s = sub.add_parser("sim", help="run a scenario in lockstep, as fast as possible")
    s.add_argument("scenario", nargs="?", help="scenario TOML file or built-in name")
    s.add_argument("--list", action="store_true", help="list built-in scenarios")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--trace", metavar="FILE.csv", help="write the ground-truth trace as CSV")
    s.add_argument("--plot", metavar="FILE.png", help="write a PNG plot of the run")
    s.add_argument("--seed", type=int, help="override the scenario's seed")
    s.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    s.set_defaults(func=cmd_sim)
