"""For the simavr tests: firmware/avr/run_sim.py loaded as a module (it is a script in the
firmware tree, not a package), and the firmware's make targets built on demand."""

from __future__ import annotations

import importlib.util
import subprocess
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


def make_firmware(*targets: str) -> None:
    """Build ``targets`` of firmware/Makefile (paths relative to firmware/); fails the test with
    make's output tail when the build fails."""
    r = subprocess.run(
        ["make", "--no-print-directory", "-C", str(FIRMWARE), *targets],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
