"""``spherebench twin`` and ``spherebench bridge`` as the processes a user runs: real Zenoh on
loopback, the ground station in this process, the twin killed and brought back, SIGINT and
SIGTERM."""

from __future__ import annotations

import signal
import socket
import subprocess
import time

import pytest

from bus.session import free_loopback_ports as free_ports

from .processes import first_line, spawn
from .zenoh_helpers import Gcs, ep, peer, wait_for

pytestmark = pytest.mark.live

ROVER = "cli1"
FIRST_LINE_S = 10.0
"""How long a process may take to print its first line (s)."""


def stop(proc: subprocess.Popen, sig: int, timeout_s: float = 2.0) -> tuple[int, float, str]:
    """Send ``sig``; (exit code, seconds it took, the rest of stdout+stderr)."""
    t = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, time.monotonic() - t, out + err


@pytest.fixture
def procs():
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
            p.communicate()


def test_twin_and_bridge_processes_route_survive_a_killed_twin_and_stop_cleanly(procs):
    p_twin, p_bridge = free_ports(2)
    twin_args = ("twin", "--rover", ROVER, "--rate", "10", "--listen", ep(p_twin))
    twin = spawn(*twin_args)
    bridge = spawn(
        "bridge", "--rover", ROVER, "--endpoint", "twin",
        "--listen", ep(p_bridge), "--connect", ep(p_twin),
    )  # fmt: skip
    procs += [twin, bridge]
    line = first_line(twin, FIRST_LINE_S)
    assert f"rover {ROVER}" in line and f"listening on {ep(p_twin)}" in line, line
    assert "multicast scouting off" in line
    line = first_line(bridge, FIRST_LINE_S)
    assert "endpoint twin" in line and ep(p_bridge) in line and ep(p_twin) in line, line
    gs = peer(connect=(ep(p_bridge),))
    try:
        gcs = Gcs(gs, ROVER)
        assert wait_for(lambda: gcs.query()[1].get("peer_alive"), 5.0)
        assert gcs.arm() is not None, "no COMMAND_ACK through the processes"
        t = time.monotonic()
        time.sleep(0.3)
        c = gcs.counts(since_s=t)
        assert c["HEARTBEAT"] >= 1 and c["SB_ENCODERS"] >= 10, c

        t0 = time.monotonic()
        twin.kill()  # SIGKILL: no goodbye
        twin.communicate()
        dead = gcs.wait_status(lambda s: not s["peer_alive"], 1.0, after_s=t0)
        assert dead is not None, "the killed twin was not reported within 1 s"

        twin = spawn(*twin_args)
        procs.append(twin)
        first_line(twin, FIRST_LINE_S)
        t1 = time.monotonic()
        back = gcs.wait_status(lambda s: s["peer_alive"], 3.0, after_s=t1)
        assert back is not None, "the bridge did not pick the new twin up"
        assert gcs.arm() is not None, "no COMMAND_ACK from the twin that came back"
        gcs.close()
    finally:
        gs.close()

    rc, took, rest = stop(bridge, signal.SIGINT)
    assert (rc, took < 2.0) == (0, True), (rc, took, rest)
    assert "stopped" in rest and "Traceback" not in rest
    # it said what happened, as it happened
    for said in ("ground station joined", "twin is silent", "twin is answering"):
        assert f"spherebench bridge: {said}" in rest, rest
    rc, took, rest = stop(twin, signal.SIGTERM)
    assert (rc, took < 2.0) == (0, True), (rc, took, rest)
    assert "stopped after" in rest and "Traceback" not in rest
    assert "spherebench twin: commands arriving" in rest, rest


def test_a_port_in_use_is_one_line_and_exit_2(procs):
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = spawn("twin", "--rover", ROVER, "--listen", ep(port))
        procs.append(p)
        out, err = p.communicate(timeout=20)
    assert p.returncode == 2, (out, err)
    assert err.count("\n") == 1 and "in use" in err and ep(port) in err, err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("bridge", "--rover", ROVER, "--endpoint", "serial"), "accepted: twin[:ROVER]"),
        (("bridge", "--rover", ROVER, "--endpoint", "twin", "--connect", "127.0.0.1:1"),
         "bad Zenoh endpoint"),
        (("twin", "--rover", "a/b"), "bad rover name"),
    ],
)  # fmt: skip
def test_bad_arguments_are_one_line_and_exit_2(procs, args, needle):
    p = spawn(*args)
    procs.append(p)
    out, err = p.communicate(timeout=20)
    assert p.returncode == 2, (out, err)
    assert err.count("\n") == 1 and needle in err, err


def test_sigint_before_the_twin_is_built_still_exits_0(procs):
    (port,) = free_ports(1)
    p = spawn("twin", "--rover", ROVER, "--listen", ep(port))
    procs.append(p)
    first_line(p, FIRST_LINE_S)
    rc, took, rest = stop(p, signal.SIGINT)
    assert rc == 0 and took < 2.0, (rc, took, rest)
