"""Faults of the live bench, as the processes a user runs (real Zenoh on loopback, real
``spherebench twin`` / ``bridge`` / ``gcs`` processes, SIGKILL):

- the bridge killed and restarted mid-mission on the same endpoint: the ground station
  reconnects by itself (link lost, then restored) and its mission log has no gap beyond the
  outage plus Zenoh's connect retry; then the twin killed: the ground station says "link lost"
  within 3.5 s;
- the ground station killed while the rover drives: the firmware's failsafe brakes it to a
  stop and disarms it (seen by a second listener on gcs/rx and twin/truth).

Each prints its figure and writes it to the session's fault_figures_dir (pytest's temporary
folder). Times here are wall-clock (these are live processes); the bounds carry the periods they
depend on, the lockstep tests (test_fault_radio_loss.py) hold the exact ones.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bus.session import CONNECT_RETRY_MS, Keys
from bus.session import free_loopback_ports as free_ports
from bus.truth import parse_truth
from groundstation.session import LINK_LOST_S
from protocol.mission_log import MissionLog
from sim.firmware import default_params
from sim.scenario import load_scenario
from spherebench.commands.demo import loopback_twin_and_bridge

from .processes import first_line, spawn
from .zenoh_helpers import Gcs, ep, peer, wait_for

pytestmark = [pytest.mark.live, pytest.mark.slow]

SCRIPT = """
duration = {duration}
reference = [[0.0, 0.0, 0.0], [2.0, {speed}, 0.0]]
enable = [[1.6, {duration}]]
arm = [1.5]
"""


class Lines:
    """The lines a process writes on stderr, each with its monotonic arrival time."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[tuple[float, str]] = []
        self._t = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._t.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip()))

    def first(self, needle: str, after: float = 0.0) -> float | None:
        return next((t for t, s in list(self.lines) if t >= after and needle in s), None)

    def wait(self, needle: str, timeout_s: float, after: float = 0.0) -> float | None:
        wait_for(lambda: self.first(needle, after) is not None, timeout_s)
        return self.first(needle, after)


def _figure(name: str, fig: dict, folder: Path) -> None:
    """Print figure ``name`` and write it as ``folder``/NAME.json."""
    print(f"\n{name}: {json.dumps(fig)}")
    (folder / f"{name}.json").write_text(json.dumps(fig, indent=2) + "\n")


def _kill(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate()


def test_bridge_restart_is_survived_and_a_killed_twin_shows_link_lost(
    tmp_path: Path, fault_figures_dir: Path
) -> None:
    rover = "fault1"
    p_twin, p_bridge = free_ports(2)
    bridge_args = ("bridge", "--rover", rover, "--endpoint", "twin",
                   "--listen", ep(p_bridge), "--connect", ep(p_twin))  # fmt: skip
    twin = spawn("twin", "--rover", rover, "--rate", "1", "--listen", ep(p_twin))
    bridge = spawn(*bridge_args)
    procs = [twin, bridge]
    try:
        first_line(twin)
        first_line(bridge)
        (tmp_path / "s.toml").write_text(SCRIPT.format(duration=60.0, speed=0.5))
        log_path = tmp_path / "m.tlog"
        gcs = spawn("gcs", "--rover", rover, "--connect", ep(p_bridge), "--script",
                    str(tmp_path / "s.toml"), "--viewer", "none", "--log", str(log_path),
                    cwd=tmp_path)  # fmt: skip
        procs.append(gcs)
        out = Lines(gcs)
        assert out.wait("rover armed", 30.0) is not None, out.lines[-5:]
        time.sleep(1.0)

        t_kill = time.monotonic()
        kill_unix = time.time()
        bridge.kill()  # SIGKILL: no goodbye
        bridge.communicate()
        bridge = spawn(*bridge_args)  # the same endpoint, straight away
        procs.append(bridge)
        first_line(bridge)
        t_back = time.monotonic()
        outage_s = t_back - t_kill
        # the link is judged lost LINK_LOST_S after the last HEARTBEAT: a shorter outage is
        # never declared (and needs no restoring)
        wait_s = max(0.0, t_kill + LINK_LOST_S + 1.0 - time.monotonic())
        lost = out.wait("link lost", wait_s, after=t_kill)
        restored = out.wait("link restored", 10.0, after=lost) if lost is not None else t_back
        assert lost is not None or outage_s < LINK_LOST_S + 1.0
        assert restored is not None, "the ground station did not reconnect by itself"
        time.sleep(1.0)  # frames flow again before the next fault

        t_twin = time.monotonic()
        twin.kill()
        twin.communicate()
        twin_lost = out.wait("link lost", LINK_LOST_S + 3.0, after=t_twin)
        assert twin_lost is not None, "no link lost after the twin was killed"
        gcs.send_signal(signal.SIGINT)
        gcs.wait(10)
    finally:
        _kill(procs)

    log = MissionLog.open(log_path)
    down = np.array([r.t_us * 1e-6 for r in log.downlink])
    kill_s = kill_unix
    during = (down >= kill_s - 5.0) & (down <= kill_s + outage_s + 10.0)
    gaps = np.diff(down[during])
    k = int(np.argmax(gaps))
    retry_s = CONNECT_RETRY_MS[1] / 1000.0
    fig = {
        "bridge_outage_s": outage_s,
        "log_largest_gap_s": float(gaps[k]),
        "gcs_link_lost_after_bridge_kill_s": None if lost is None else lost - t_kill,
        "gcs_link_restored_after_bridge_back_s": restored - t_back,
        "gcs_link_lost_after_twin_kill_s": twin_lost - t_twin,
    }
    _figure("bridge_restart_twin_kill", fig, fault_figures_dir)
    # the log's hole is the outage: it starts at the kill, and is no longer than the outage,
    # Zenoh's connect retry period and a second
    assert abs(down[during][k] - kill_s) < 1.0
    assert gaps[k] <= outage_s + retry_s + 1.0
    assert down[-1] > kill_s + outage_s + 1.0  # and the log goes on after it
    # QGroundControl's rule: no rover HEARTBEAT (1 Hz) for LINK_LOST_S; the last one came at
    # most a period before the kill, the ground station ticks every 40 ms
    assert fig["gcs_link_lost_after_twin_kill_s"] <= LINK_LOST_S + 0.5


def test_a_killed_ground_station_leaves_the_rover_stopped_by_its_failsafe(
    tmp_path: Path, fault_figures_dir: Path
) -> None:
    rover = "fault2"
    speed = 1.0
    (tmp_path / "s.toml").write_text(SCRIPT.format(duration=60.0, speed=speed))
    with loopback_twin_and_bridge(rover, load_scenario("demo")) as (_, _, bridge_ep):
        ls = peer(connect=(bridge_ep,))
        listener = Gcs(ls, rover)
        truth: list[tuple[float, dict]] = []
        sub = ls.declare_subscriber(
            Keys(rover).twin_truth,
            lambda s: truth.append((time.monotonic(), parse_truth(s.payload.to_bytes()))),
        )
        gcs = spawn("gcs", "--rover", rover, "--connect", bridge_ep, "--script",
                    str(tmp_path / "s.toml"), "--viewer", "none", "--no-log",
                    cwd=tmp_path)  # fmt: skip
        try:
            out = Lines(gcs)
            assert out.wait("rover armed", 30.0) is not None, out.lines[-5:]
            assert wait_for(lambda: truth and truth[-1][1]["speed"] > 0.9 * speed, 15.0)
            t_kill = time.monotonic()
            os.kill(gcs.pid, signal.SIGKILL)
            gcs.wait(10)
            p = default_params()
            bound_s = p["failsafe_timeout_s"] + speed / p["accel_max_mps2"] + 6.0 + 1.0

            def mode_after(mode: int) -> float | None:
                with listener.lock:
                    rx = list(listener.rx)
                hits = [t for t, m in rx if t > t_kill and m.get_type() == "HEARTBEAT"
                        and m.get_srcSystem() == 1 and m.custom_mode == mode]  # fmt: skip
                return hits[0] - t_kill if hits else None

            assert wait_for(lambda: mode_after(1) is not None, bound_s + 2.0)
            failsafe_s, disarmed_s = mode_after(3), mode_after(1)
            moving = [t for t, s in truth if t > t_kill and abs(s["speed"]) >= p["still_speed_mps"]]
            still_s = (moving[-1] - t_kill) if moving else 0.0
            x = [(s["x"], s["y"]) for t, s in truth if t >= t_kill]
            dist = float(np.sum(np.hypot(*np.diff(np.array(x), axis=0).T)))
        finally:
            if gcs.poll() is None:
                gcs.kill()
            gcs.communicate()
            sub.undeclare()
            listener.close()
            ls.close()
    fig = {"speed_at_kill_mps": speed, "failsafe_heartbeat_after_s": failsafe_s,
           "still_after_s": still_s, "disarmed_heartbeat_after_s": disarmed_s,
           "distance_m": dist}  # fmt: skip
    _figure("gcs_killed", fig, fault_figures_dir)
    # the rover's own HEARTBEAT (1 Hz) said failsafe, then disarmed; it stood still before
    assert failsafe_s is not None and failsafe_s < disarmed_s
    assert still_s < disarmed_s <= bound_s + 1.0
    assert all(abs(s["speed"]) < 0.05 for t, s in truth if t > t_kill + disarmed_s)
