"""For the simavr tests: the firmware's make targets built on demand (the harness itself is
firmware_tools.simavr_pty)."""

from __future__ import annotations

import subprocess

from firmware_tools.simavr_pty import FIRMWARE


def make_firmware(*targets: str) -> None:
    """Build ``targets`` of firmware/Makefile (paths relative to firmware/); fails the test with
    make's output tail when the build fails."""
    r = subprocess.run(
        ["make", "--no-print-directory", "-C", str(FIRMWARE), *targets],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
