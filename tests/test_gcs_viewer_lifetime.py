"""The web viewer server the ground station starts (groundstation/rerun_viewer.py) dies with
it, also when the ground station is killed with SIGKILL and never runs its ``close``: the
kernel's parent-death signal (util-linux ``setpriv --pdeathsig``), so no orphan keeps the two
ports open on 127.0.0.1."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.live

REPO = Path(__file__).resolve().parents[1]
GROUND_STATION = """
import time
from groundstation.rerun_viewer import ViewerProcess
v = ViewerProcess("web")
print(v.proc.pid, v.grpc_port, v.web_port, flush=True)
time.sleep(120)
"""


def alive(pid: int) -> bool:
    """Whether the process exists and is not a zombie (Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != "Z"


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:port."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def test_web_viewer_server_dies_with_a_sigkilled_ground_station() -> None:
    gcs = subprocess.Popen(
        [sys.executable, "-c", GROUND_STATION], cwd=REPO, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    try:
        pid, grpc_port, web_port = map(int, gcs.stdout.readline().split())
        assert alive(pid) and listening(grpc_port) and listening(web_port)
        gcs.kill()  # SIGKILL: no close(), no atexit
        gcs.wait(timeout=10)
        deadline = time.monotonic() + 15.0  # a liveness bound, not a timing figure
        while alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(pid), f"rerun web server {pid} outlived its ground station"
        assert not listening(grpc_port) and not listening(web_port)
    finally:
        gcs.kill()
