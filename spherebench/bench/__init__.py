"""``spherebench bench …``: the benchmarks, one module each (its name is the benchmark's), each
printing its figures as ratios against a baseline measured in the same run. A benchmark's
module is imported only when it runs; ``spherebench bench --help`` lists them all from
``BENCHES`` without importing any."""

from __future__ import annotations

import argparse
from importlib import import_module

BENCHES: dict[str, tuple[str, str]] = {
    "sim": ("spherebench.bench.sim", "twin speed against bare mj_step on the same model"),
    "link": ("spherebench.bench.link", "default telemetry against each NRF24 air rate"),
    "bridge": (
        "spherebench.bench.bridge",
        "command latency and frames/s through the Zenoh bridge",
    ),
    "battery": (
        "spherebench.bench.battery",
        "battery estimator against the twin on a mission",
    ),
    "estimator": (
        "spherebench.bench.estimator",
        "pendulum-angle filters against the twin's truth",
    ),
    "replay": ("spherebench.bench.replay", "replay --fast of a long mission against real time"),
    "soak": (
        "spherebench.bench.soak",
        "long full-speed mission through 10 %% bursty loss, then cut",
    ),
}
"""Benchmark name -> (module, one-line help); tests/test_cli_start.py checks each help is the
module's own."""


def add_parsers(sub: argparse._SubParsersAction, only: str | None = None) -> None:
    """Add ``bench`` and its benchmarks to the top-level subparsers: every benchmark in full
    (``only`` None), or ``only``'s in full and the others as name and help ("" for none)."""
    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="bench", required=True)
    for name, (module, help_) in BENCHES.items():
        if only is None or name == only:
            import_module(module).add_parsers(bsub)
        else:
            bsub.add_parser(name, help=help_)
