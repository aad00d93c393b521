"""Fault: the serial gateway unplugged (its pty closed) and plugged back, behind the real bridge
on loopback Zenoh: the bridge's status says the peer is gone, then picks the gateway up again
by itself. The figure: how long each took. The mechanism and its finer checks (reconnect
counters, commands after the return) are tested in test_serial_bridge.py and
test_serial_endpoint.py; this adds the figure, on the same fixture."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from bridge.serial_endpoint import ALIVE_S

from .test_serial_bridge import field  # noqa: F401  (the fixture: gateway pty <- bridge <- gcs)

pytestmark = pytest.mark.live


def test_unplugged_gateway_is_picked_up_again_and_the_times_are_reported(
    field,  # noqa: F811
    fault_figures_dir: Path,
) -> None:
    emu, _, gcs = field
    t0 = time.monotonic()
    emu.unplug()
    gone = gcs.wait_status(lambda s: not s["peer_alive"], 2.0, after_s=t0)
    assert gone is not None, "the bridge never said the gateway was gone"
    time.sleep(1.0)  # unplugged for a while: the bridge keeps trying the missing name
    t1 = time.monotonic()
    emu.replug()
    back = gcs.wait_status(lambda s: s["peer_alive"], 5.0, after_s=t1)
    assert back is not None, "the bridge never picked the gateway up again"
    fig = {
        "reported_gone_after_s": gone[0] - t0,
        "picked_up_after_replug_s": back[0] - t1,
        "reconnects": back[1]["endpoint_status"]["reconnects"],
    }
    print(f"\nserial gateway: {json.dumps(fig)}")
    (fault_figures_dir / "serial_gateway.json").write_text(json.dumps(fig, indent=2) + "\n")
    assert fig["reconnects"] == 1
    # alive means CRC-valid frames within ALIVE_S: that is as late as "gone" can be said
    assert fig["reported_gone_after_s"] <= ALIVE_S + 0.5
