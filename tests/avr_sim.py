"""firmware/avr/run_sim.py loaded as a module for the simavr tests (it is a script in the
firmware tree, not a package): ``from .avr_sim import run_sim``."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"


def _load():
    spec = importlib.util.spec_from_file_location("avr_run_sim", FIRMWARE / "avr/run_sim.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["avr_run_sim"] = mod
    spec.loader.exec_module(mod)
    return mod


run_sim = _load()
