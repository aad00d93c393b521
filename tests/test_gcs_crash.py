"""A ground station killed with SIGKILL mid-mission leaves a readable mission log that ends at
most 1 s before the kill: the real ``spherebench gcs`` process, the live twin and the bridge on
loopback Zenoh."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from protocol.mission_log import MissionLog
from sim.scenario import load_scenario
from spherebench.commands.demo import loopback_twin_and_bridge

pytestmark = pytest.mark.live

ROVER = "crash1"
SCRIPT = """
duration = 60.0
reference = [[0.0, 0.0, 0.0], [1.5, 0.5, 0.0]]
enable = [[1.2, 60.0]]
arm = [1.0]
"""


def test_a_killed_ground_station_leaves_a_readable_log_missing_at_most_1s(tmp_path):
    script = tmp_path / "s.toml"
    script.write_text(SCRIPT)
    log_path = tmp_path / "m.tlog"
    with loopback_twin_and_bridge(ROVER, load_scenario("demo")) as (_, _, bridge_ep):
        cmd = [
            *(sys.executable, "-m", "spherebench", "gcs", "--rover", ROVER),
            *("--connect", bridge_ep, "--script", str(script)),
            *("--viewer", "none", "--log", str(log_path)),
        ]
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:  # wait until it drives
                line = proc.stderr.readline()
                if "rover armed" in line or not line:
                    break
            assert "rover armed" in line, "the ground station never armed the rover"
            time.sleep(2.5)
            killed_unix = time.time()
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.stderr.close()
    log = MissionLog.open(log_path)
    assert not log.complete  # the sidecar says the mission did not end cleanly
    last_s = log.records[-1].t_us * 1e-6
    assert killed_unix - last_s <= 1.0
    assert len(log.uplink) > 50 and len(log.downlink) > 200  # both ways, up to the end
