"""``spherebench`` builds only the command it runs: ``--help`` and the ground station's and
keygen's help never import the twin (MuJoCo) or the estimators, and the one-line help of every
command, shown without importing its module, is the module's own."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from spherebench.bench import BENCHES
from spherebench.cli import COMMANDS as MODULE_COMMANDS
from spherebench.cli import build_parser


def _helps(p: argparse.ArgumentParser) -> dict[str, str]:
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return {c.dest: c.help for c in sub._choices_actions}


def test_the_top_level_help_lists_every_command_with_its_modules_own_help():
    full, top = _helps(build_parser()), _helps(build_parser(""))
    assert top == full
    assert set(MODULE_COMMANDS) <= set(full)


def test_bench_help_lists_every_benchmark_with_its_modules_own_help():
    def bench_helps(p: argparse.ArgumentParser) -> dict[str, str]:
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        return _helps(sub.choices["bench"])

    assert bench_helps(build_parser("bench", "")) == bench_helps(build_parser("bench"))
    assert set(bench_helps(build_parser("bench"))) == set(BENCHES)


@pytest.mark.parametrize("command", sorted(MODULE_COMMANDS))
def test_a_command_built_alone_has_its_full_arguments(command: str):
    alone = build_parser(command)
    sub = next(a for a in alone._actions if isinstance(a, argparse._SubParsersAction))
    full = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    mine, theirs = sub.choices[command], full.choices[command]
    assert [a.dest for a in mine._actions] == [a.dest for a in theirs._actions]


_PROBE = """
import json, sys
from spherebench.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
heavy = ("mujoco", "filterpy", "scipy", "rerun", "sim.runner", "sim.twin", "numpy")
print(json.dumps({m: m in sys.modules for m in heavy}))
"""


@pytest.mark.parametrize(
    ("argv", "allowed"),
    [(["--help"], set()), (["keygen", "--help"], set()), (["gcs", "--help"], set())],
)
def test_help_loads_no_simulator_no_estimator_no_viewer(argv: list[str], allowed: set[str]):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, check=True
    )
    loaded = {m for m, yes in json.loads(out.stdout.strip().splitlines()[-1]).items() if yes}
    assert loaded <= allowed, loaded
