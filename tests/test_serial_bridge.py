"""The serial endpoint behind the real bridge (bridge.core over loopback Zenoh): a ground
station on gcs/tx arms the firmware behind the gateway emulator's pty, and the bridge reports
the gateway going away and coming back; a missing port stops `spherebench bridge` in one
line."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from bridge.core import Bridge
from bus.session import free_loopback_ports as free_ports
from sim.gateway_emulator import GatewayEmulator

from .zenoh_helpers import Gcs, ep, peer, wait_for

pytestmark = pytest.mark.live

ROVER = "field1"


@pytest.fixture
def field(tmp_path: Path):
    """emulated gateway (pty) <- bridge (serial endpoint, listens) <- ground station."""
    (port,) = free_ports(1)
    with GatewayEmulator(tmp_path / "ttyGATEWAY") as emu:
        bs = peer(listen=(ep(port),))
        gs = peer(connect=(ep(port),))
        bridge = Bridge(bs, ROVER, f"serial:{emu.port}@115200")
        bridge.start()
        gcs = Gcs(gs, ROVER)
        try:
            assert gcs.wait_status(lambda s: s["peer_alive"], 3.0), "the bridge never saw it"
            yield emu, bridge, gcs
        finally:
            gcs.close()
            bridge.stop()
            gs.close()
            bs.close()
        assert not emu.fault


def test_a_ground_station_arms_the_rover_through_the_bridge_and_the_serial_gateway(field):
    _, _, gcs = field
    assert gcs.arm() is not None, "no COMMAND_ACK ACCEPTED through bridge + gateway"
    t = time.monotonic()
    time.sleep(1.2)
    c = gcs.counts(since_s=t)
    assert c["HEARTBEAT"] >= 1 and c["ATTITUDE"] >= 8 and c["RADIO_STATUS"] >= 1, c
    _, st = gcs.wait_status(lambda s: s["endpoint_status"].get("status_frames", 0) > 10, 2.0)
    assert st["kind"] == "serial" and st["down"]["garbage_bytes"] <= 60  # the cut first frame
    assert st["endpoint_status"]["gateway"]["rx_packets"] > 50


def test_the_bridge_reports_an_unplugged_gateway_within_a_second_and_its_return(field):
    emu, _, gcs = field
    assert gcs.arm() is not None  # calibrated and armed first
    t0 = time.monotonic()
    emu.unplug()
    hit = gcs.wait_status(lambda s: not s["peer_alive"], 2.0, after_s=t0)
    assert hit is not None and hit[0] - t0 <= 1.1
    assert "port lost" in hit[1]["endpoint_status"]["error"]
    t1 = time.monotonic()
    emu.replug()
    back = gcs.wait_status(lambda s: s["peer_alive"], 3.0, after_s=t1)
    assert back is not None, "the bridge never picked the gateway up again"
    assert back[1]["endpoint_status"]["reconnects"] == 1
    assert back[1]["errors"] == 0  # nothing the endpoint did ever raised into the bridge
    # commands get through again: the rover went to failsafe meanwhile, so disarm, then arm
    n0 = len(gcs.rx)
    gcs.send(gcs.heartbeat(), gcs.arm_msg(False))
    assert wait_for(lambda: gcs.acks(since_index=n0, accepted=True), 2.0)
    assert gcs.arm() is not None


def test_spherebench_bridge_on_a_missing_port_is_one_line_and_exit_2(tmp_path):
    (port,) = free_ports(1)
    missing = tmp_path / "ttyUSB9"
    r = subprocess.run(
        [sys.executable, "-m", "spherebench", "bridge", "--rover", ROVER,
         "--endpoint", f"serial:{missing}", "--listen", ep(port), "--connect", ep(port + 1)],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert str(missing) in lines[0] and "plug the radio gateway in" in lines[0]
