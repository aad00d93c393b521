"""The bridge routing a ground station to the live twin, over real Zenoh peer sessions on
loopback (explicit endpoints, multicast scouting off). The twin runs in-process, in a thread,
paced at RATE x real time; the ground station is tests.zenoh_helpers.Gcs."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bridge.core import Bridge
from bridge.endpoint import ACCEPTED_FORMS
from bus.session import free_loopback_ports as free_ports
from protocol.codec import dialect
from sim.scenario import load_scenario
from spherebench.commands.twin import LiveTwin

from .zenoh_helpers import Gcs, ep, peer, wait_for

pytestmark = pytest.mark.live

ROVER = "bench1"
RATE = 10.0  # x real time: the firmware's 1 s calibration takes 0.1 s of the test


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("demo")


def _alive(gcs: Gcs) -> bool:
    kind, st = gcs.query()
    return kind == "ok" and st["peer_alive"]


@pytest.fixture
def net(request, scenario):
    """twin session (listens) <- bridge session (listens, connects) <- ground station.
    Indirect parameters: keyword arguments of the Bridge."""
    p_twin, p_bridge = free_ports(2)
    ts = peer(listen=(ep(p_twin),))
    bs = peer(listen=(ep(p_bridge),), connect=(ep(p_twin),))
    gs = peer(connect=(ep(p_bridge),))
    twin = LiveTwin(ts, ROVER, scenario, rate=RATE)
    twin.start()
    bridge = Bridge(bs, ROVER, "twin", **getattr(request, "param", {}))
    bridge.start()
    gcs = Gcs(gs, ROVER)
    n = SimpleNamespace(p_twin=p_twin, ts=ts, bs=bs, gs=gs, twin=twin, bridge=bridge, gcs=gcs)
    n.extra = []  # (twin, session) started by a test, stopped here
    assert wait_for(lambda: _alive(gcs), 3.0), "the bridge never saw the twin"
    yield n
    gcs.close()
    bridge.stop()
    for t, s in [(twin, ts), *n.extra]:
        t.stop()
        s.close()
    for s in (bs, gs, ts):
        s.close()
    assert twin.error is None, twin.error


def test_arm_gets_its_ack_and_telemetry_keeps_coming(net):
    took = net.gcs.arm()
    assert took is not None, "no COMMAND_ACK ACCEPTED for the arm command"
    windows = []
    for _ in range(2):
        t = time.monotonic()
        time.sleep(0.4)  # 4 s simulated at RATE
        windows.append(net.gcs.counts(since_s=t))
    for c in windows:
        assert c["HEARTBEAT"] >= 2, c
        assert c["RADIO_STATUS"] >= 2, c  # the NRF24 model's link report rides along
        assert c["SB_IMU_PENDULUM"] >= 20, c
        assert c["SB_ENCODERS"] >= 20, c
        assert c["ATTITUDE"] >= 10, c
    kind, st = net.gcs.query()
    assert kind == "ok"
    assert st["endpoint"] == "twin" and st["peer_alive"]
    assert st["up"]["frames"] >= 2 and st["up"]["garbage_bytes"] == 0
    assert st["down"]["frames"] > 500 and st["down"]["garbage_bytes"] == 0
    assert st["down"]["frame_bytes"] == st["down"]["bytes_in"]
    # the periodic status keeps coming too (1 Hz)
    t = time.monotonic()
    assert net.gcs.wait_status(lambda s: s["down"]["frames"] > 0, 1.5, after_s=t)


def _corrupted_arm_frames(gcs: Gcs, rng: np.random.Generator) -> list[bytes]:
    frame = gcs.enc.encode(gcs.arm_msg())
    flipped = bytearray(frame)
    flipped[12] ^= 0x01  # a payload byte: the CRC no longer matches
    unknown = bytearray(frame)
    unknown[7:10] = (0xFFFFFF).to_bytes(3, "little")  # no such message id
    return [
        rng.integers(0, 256, 300, dtype=np.uint8).tobytes(),
        frame[:-3],  # truncated: the rest never comes in this sample
        bytes(flipped),
        bytes(unknown),
        b"\xfd" * 40,
        frame[:20] + frame[24:],  # four bytes cut out of the middle
    ]


def test_garbage_on_gcs_tx_is_counted_and_dropped_never_reaching_the_rover(net):
    rng = np.random.default_rng(4)
    sent = n_samples = 0
    for _ in range(3):
        for sample in _corrupted_arm_frames(net.gcs, rng):
            net.gcs.pub.put(sample)
            sent += len(sample)
            n_samples += 1
        time.sleep(0.1)
    st = wait_for(lambda: (s := net.gcs.query()[1])["up"]["bytes_in"] >= sent and s, 2.0)
    assert st, "the bridge did not see every byte"
    up = st["up"]
    assert up["bytes_in"] == sent
    assert up["garbage_bytes"] == sent
    assert up["garbage_samples"] == n_samples
    assert up["frames"] == 0
    assert up["bad_crc"] >= 3 and up["unknown_msgid"] >= 3
    time.sleep(0.2)  # 2 s simulated: an arm command that got through would be acked by now
    assert net.twin.link.samples_up == 0, "garbage reached the twin"
    assert net.gcs.acks() == []
    # one good frame between garbage in the same sample: exactly that frame goes through
    frame = net.gcs.enc.encode(net.gcs.arm_msg())
    net.gcs.pub.put(b"junk\x00" + frame + b"\xfd\x09tail")
    assert wait_for(lambda: net.twin.link.bytes_up >= len(frame), 2.0)
    time.sleep(0.05)
    assert net.twin.link.bytes_up == len(frame)
    assert net.twin.link.samples_up == 1
    assert wait_for(net.gcs.acks, 2.0), "the good frame was not acked"
    _, st = net.gcs.query()
    assert st["up"]["frames"] == 1
    assert st["up"]["garbage_bytes"] == sent + 5 + 6


# a 10 s status period: what reports the change within 1 s is the status sent on change
@pytest.mark.parametrize("net", [{"status_period_s": 10.0}], indirect=True)
def test_a_dead_twin_is_reported_within_1s_and_its_return_picked_up(net, scenario):
    t0 = time.monotonic()
    net.twin.stop()
    net.ts.close()  # the twin's process is gone: its session, token and sockets with it
    dead = net.gcs.wait_status(lambda s: not s["peer_alive"], 1.0, after_s=t0)
    assert dead is not None, "no status with peer_alive false within 1 s"
    assert dead[0] - t0 < 1.0
    # commands while the twin is away are dropped at the bridge, and counted
    net.gcs.send(net.gcs.heartbeat())
    kind, st = wait_for(lambda: (q := net.gcs.query())[1]["endpoint_status"]["dropped_up_bytes"]
                        and q, 2.0) or (None, None)  # fmt: skip
    assert kind == "ok" and st["endpoint_status"]["dropped_up_bytes"] > 0
    # the twin comes back on the same port
    t1 = time.monotonic()
    ts2 = peer(listen=(ep(net.p_twin),))
    twin2 = LiveTwin(ts2, ROVER, scenario, rate=RATE)
    net.extra.append((twin2, ts2))
    twin2.start()
    back = net.gcs.wait_status(lambda s: s["peer_alive"], 3.0, after_s=t1)
    assert back is not None, "the bridge did not pick the twin up again"
    assert back[1]["peer_since"] > dead[1]["peer_since"]
    assert net.gcs.arm() is not None, "no COMMAND_ACK from the twin that came back"
    assert twin2.link.samples_up > 0


def test_the_endpoint_switches_live_and_bad_switches_change_nothing(net, scenario):
    kind, st = net.gcs.query()
    assert (kind, st["endpoint"], st["switches"]) == ("ok", "twin", 0)
    twin2 = LiveTwin(net.ts, "bench2", scenario, rate=RATE)
    net.extra.append((twin2, net.ts))
    twin2.start()
    kind, st = net.gcs.query("twin:bench2")
    assert kind == "ok", st
    assert (st["endpoint"], st["switches"]) == ("twin:bench2", 1)
    assert st["endpoint_status"]["rover"] == "bench2"
    assert wait_for(lambda: _alive(net.gcs), 2.0)
    before = net.twin.link.samples_up
    assert net.gcs.arm() is not None, "no COMMAND_ACK through the second twin"
    assert twin2.link.samples_up > 0
    assert net.twin.link.samples_up == before, "the first twin still got commands"
    # bad switches: one line each, nothing changes
    for bad, needle in [
        ("nonsense", f"accepted: {ACCEPTED_FORMS}"),
        ("serial:/dev/spherebench-no-such-port", "spherebench-no-such-port"),
        ("twin:bad/name", "accepted"),
    ]:
        kind, msg = net.gcs.query(bad)
        assert kind == "err", (bad, msg)
        assert needle in msg and "\n" not in msg
    kind, st = net.gcs.query()
    assert (st["endpoint"], st["switches"]) == ("twin:bench2", 1)
    # and back: the canonical "twin" is this bridge's own rover
    kind, st = net.gcs.query("twin")
    assert (kind, st["endpoint"], st["switches"]) == ("ok", "twin", 2)
    n1 = net.twin.link.samples_up
    net.gcs.send(net.gcs.heartbeat(), dialect.MAVLink_param_request_list_message(1, 1))
    assert wait_for(lambda: net.twin.link.samples_up > n1, 2.0)


def test_twin_to_replay_and_back(net):
    log = Path(__file__).parent / "data" / "demo_4s.tlog"
    kind, st = net.gcs.query(f"replay:{log}@10")
    assert kind == "ok", st
    assert (st["endpoint"], st["kind"]) == (f"replay:{log}@10", "replay")
    t = time.monotonic()
    assert wait_for(lambda: net.gcs.counts(since_s=t)["SB_ENCODERS"] >= 20, 3.0)
    n = net.twin.link.samples_up
    net.gcs.send(net.gcs.heartbeat())  # goes to the replay (nowhere), not to the twin
    time.sleep(0.1)
    assert net.twin.link.samples_up == n
    kind, msg = net.gcs.query("replay:/spherebench/no/such.tlog")
    assert kind == "err" and "such.tlog" in msg and "\n" not in msg
    kind, st = net.gcs.query("twin")
    assert (kind, st["endpoint"]) == ("ok", "twin")
    assert net.gcs.arm() is not None, "no COMMAND_ACK from the twin after the replay"
