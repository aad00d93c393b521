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
import sys
from importlib import import_module

COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("spherebench.commands.sim", "run a scenario in lockstep, as fast as possible"),
    "demo": (
        "spherebench.commands.demo",
        "twin + bridge + ground station on loopback (headless)",
    ),
    "targets": (
        "spherebench.commands.targets",
        "closed-loop targets: twin vs thesis vs target",
    ),
    "record-tlog": (
        "spherebench.commands.record_tlog",
        "record a closed-loop scenario's mission log (both ways) as .tlog",
    ),
    "energy": ("spherebench.commands.energy", "chapter 3's power budget: formula vs thesis"),
    "bench": ("spherebench.bench", "benchmarks"),
    "twin": ("spherebench.commands.twin", "the live twin over Zenoh, paced to the wall clock"),
    "bridge": (
        "spherebench.commands.bridge",
        "route the ground station's Zenoh keys to an endpoint",
    ),
    "gcs": ("spherebench.commands.gcs", "the ground station: drive, watch, estimate, log"),
    "replay": (
        "spherebench.commands.replay",
        "a mission log through the ground station, as live",
    ),
    "mission": ("spherebench.commands.resim", "mission tools"),
    "resim": (
        "spherebench.commands.resim",
        "re-fly a mission log's recorded commands in the twin, report the departure",
    ),
    "hil": ("spherebench.commands.hil", "the twin's plant against a controller board on CAN"),
    "router": (
        "spherebench.commands.router",
        "Zenoh router with login and access control (across hosts)",
    ),
    "keygen": (
        "spherebench.commands.keygen",
        "make a MAVLink v2 signing key file (mode 0600), or the rover's EEPROM image of one",
    ),
}
"""Command -> (module, one-line help). ``spherebench --help`` lists every command from here
without importing its module; a command's module is imported only when it runs (so
``spherebench gcs`` on a real rover never loads MuJoCo). tests/test_cli_start.py checks that
each help is the module's own."""


def build_parser(command: str | None = None, bench: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``spherebench``: every command in full (``command`` None), or
    ``command``'s in full and the others as their name and help only (any other string, ""
    for the top level alone: what ``main`` builds, so only the modules it runs are imported).
    ``bench``: under ``bench``, the one benchmark built in full (None: all of them)."""
    p = argparse.ArgumentParser(
        prog="spherebench", description="Bench and twin for the spherical rover."
    )
    sub = p.add_subparsers(dest="command", required=True)
    wanted = {m for n, (m, _) in COMMANDS.items() if command is None or n == command}
    for module in dict.fromkeys(m for m, _ in COMMANDS.values()):  # in order, once each
        if module == "spherebench.bench" and module in wanted:
            import_module(module).add_parsers(sub, only=bench)
        elif module in wanted:
            import_module(module).add_parsers(sub)  # resim.py adds mission and resim
    for name, (_, help_) in COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=help_)  # a stub: its module is imported when it runs
    return p


def _first_command(argv: list[str]) -> str:
    """The subcommand named in ``argv`` ("" when none is: then only the top level is built)."""
    return next((a for a in argv if not a.startswith("-")), "")


def _bench_name(argv: list[str]) -> str:
    """The benchmark named after ``bench`` in ``argv`` ("" when none is)."""
    words = [a for a in argv if not a.startswith("-")]
    return words[1] if len(words) > 1 and words[0] == "bench" else ""


def _is_error(exc: BaseException, module: str, name: str) -> bool:
    """Whether ``exc`` is ``module.name``, without importing ``module`` (not imported: the
    command never ran its code, so it cannot be one of its errors)."""
    m = sys.modules.get(module)
    return m is not None and isinstance(exc, getattr(m, name))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spherebench`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_first_command(argv), _bench_name(argv)).parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("spherebench: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if _is_error(exc, "sim.scenario", "ScenarioError"):
            for line in str(exc).splitlines():  # one line per error, all of them at once
                print(f"spherebench: error: {line}", file=sys.stderr)
            return 2
        if _is_error(exc, "sim.firmware", "FirmwareError"):
            print(f"spherebench: firmware: {exc}", file=sys.stderr)
            return 2
        if _is_error(exc, "sim.runner", "SimulationError"):
            print(f"spherebench: simulation failed: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
