"""``spherebench resim``: a mission log's recorded commands flown again in the twin.

spherebench resim FILE.tlog [--json] [--firmware-param NAME=VALUE ...] [--threshold NAME=RMS ...]

Exit 0 when the new telemetry stays within the thresholds of the recorded one, 1 when it
departs (a regression check for firmware changes), 2 with one line for a bad log or argument.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from groundstation.mission_log import MissionLog, MissionLogError
from groundstation.resim import THRESHOLDS, ResimError, format_resim, parse_overrides, resim


def cmd_resim(args: argparse.Namespace) -> int:
    """``spherebench resim``: re-fly FILE.tlog, report the departure; exit 1 when it departs."""
    from sim.firmware import PARAM_NAMES, FirmwareError
    from sim.runner import SimulationError
    from sim.scenario import ScenarioError
    from spherebench.output import finite_json

    try:
        params = parse_overrides(
            args.firmware_param,
            "--firmware-param",
            PARAM_NAMES,
            "see sim/firmware.py",
        )
        limits = parse_overrides(args.threshold, "--threshold", THRESHOLDS)
        bad = [k for k, v in limits.items() if v < 0]
        if bad:
            raise ResimError(f"--threshold {bad[0]}: must be >= 0")
        report: dict[str, Any] = resim(MissionLog.open(Path(args.log)), params, limits)
    except (MissionLogError, ResimError, ScenarioError, FirmwareError) as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"spherebench: simulation failed: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(finite_json(report), indent=2))
    else:
        print("\n".join(format_resim(report)))
    return 0 if report["ok"] else 1


def add_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``resim`` on the ``spherebench`` subcommand parser."""
    r = sub.add_parser(
        "resim", help="re-fly a mission log's recorded commands in the twin, report the departure"
    )
    r.add_argument("log", metavar="FILE.tlog", help="mission log (with its FILE.tlog.json)")
    r.add_argument("--json", action="store_true", help="print the report as JSON")
    r.add_argument(
        "--firmware-param", action="append", default=[], metavar="NAME=VALUE",
        help="override a firmware parameter (sim/firmware.py PARAM_NAMES), repeatable",
    )  # fmt: skip
    r.add_argument(
        "--threshold", action="append", default=[], metavar="SIGNAL=RMS",
        help=f"RMS departure allowed for a signal ({', '.join(THRESHOLDS)}), repeatable",
    )  # fmt: skip
    r.set_defaults(func=cmd_resim)
