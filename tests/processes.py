"""``spherebench`` commands as the processes a user runs: start one, read its first line."""

from __future__ import annotations

import select
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
"""The repository's root: the working folder of the processes unless a test gives another."""


def spawn(*args: str, cwd: Path = REPO_ROOT, netns: str | None = None) -> subprocess.Popen:
    """Start ``python -m spherebench ARGS...`` in ``cwd`` (inside network namespace ``netns``
    through ``ip netns exec`` when given), stdout and stderr piped as text."""
    prefix = ["ip", "netns", "exec", netns] if netns else []
    return subprocess.Popen(
        [*prefix, sys.executable, "-m", "spherebench", *args],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def first_line(proc: subprocess.Popen, timeout_s: float = 15.0) -> str:
    """The first line ``proc`` writes on stdout; fails the test when none comes within
    ``timeout_s`` (s)."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    assert ready, f"no output within {timeout_s} s: {proc.args}"
    return proc.stdout.readline()
