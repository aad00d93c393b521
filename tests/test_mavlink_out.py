"""``--mavlink-out udpout:HOST:PORT`` (groundstation.mavlink_out): an outside GCS, here a real
pymavlink client with only the standard dialect, sees the rover the real firmware core
flew."""

from __future__ import annotations

import socket
from collections import Counter
from pathlib import Path

import pytest

from groundstation.mavlink_out import (
    MavlinkOut,
    MavlinkOutError,
    is_standard,
    parse_mavlink_out,
)
from protocol.codec import dialect
from protocol.tlog import read_tlog

GOLDEN = Path(__file__).parent / "data" / "demo_4s.tlog"
"""The firmware core's downlink in the offline SIL (spherebench record-tlog, 4 s of demo)."""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def outside_gcs():
    """A pymavlink udpin connection with the common dialect (what MAVProxy runs)."""
    from pymavlink import mavutil

    saved = mavutil.mavlink, mavutil.current_dialect
    port = _free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    try:
        yield conn, port
    finally:
        conn.close()
        mavutil.mavlink, mavutil.current_dialect = saved


def test_an_outside_gcs_sees_the_rovers_heartbeat_and_attitude_and_no_dialect_frames(outside_gcs):
    conn, port = outside_gcs
    frames = [r.frame for r in read_tlog(GOLDEN.read_bytes())[0]]
    got: list = []
    with MavlinkOut(f"udpout:127.0.0.1:{port}") as out:
        for f in frames:
            if out.forward(f):  # one at a time, so no datagram waits in a full socket buffer
                msg = conn.recv_match(blocking=True, timeout=5)
                assert msg is not None
                got.append(msg)
        stats = out.stats()
    names = Counter(m.get_type() for m in got)
    sb_ids = set(range(52500, 52506))
    assert stats["frames_sent"] == len(got) == sum(f[7] | f[8] << 8 | f[9] << 16 not in sb_ids
                                                   for f in frames)  # fmt: skip
    assert stats["frames_skipped"] == len(frames) - len(got) > 0 and stats["send_errors"] == 0
    assert not any(n.startswith(("SB_", "UNKNOWN")) for n in names)
    assert {"HEARTBEAT", "ATTITUDE", "SYS_STATUS", "BATTERY_STATUS", "COMMAND_ACK"} <= set(names)
    # unchanged: the same bytes, the rover's ids, and the client's vehicle state follows it
    standard = [f for f in frames if is_standard(f)]
    assert [bytes(m.get_msgbuf()) for m in got] == standard
    hb = next(m for m in got if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1)
    assert hb.get_srcSystem() == 1 and hb.type == dialect.MAV_TYPE_GROUND_ROVER
    assert conn.target_system == 1 and conn.sysid_state[1].mav_type == dialect.MAV_TYPE_GROUND_ROVER
    att = [m for m in got if m.get_type() == "ATTITUDE"]
    assert len(att) == names["ATTITUDE"] > 30 and all(m.get_srcSystem() == 1 for m in att)


def test_the_grounds_position_estimate_arrives_as_local_position_ned(outside_gcs):
    conn, port = outside_gcs
    with MavlinkOut(f"udpout:127.0.0.1:{port}") as out:
        assert out.send_local_position(12_340, 1.5, -2.25, 0.0, 0.5, 0.25, 0.0)
    msg = conn.recv_match(blocking=True, timeout=5)
    assert msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1
    assert msg.get_srcComponent() != 1  # not the autopilot's sequence numbers
    assert (msg.time_boot_ms, msg.x, msg.y, msg.vx, msg.vy) == (12_340, 1.5, -2.25, 0.5, 0.25)


@pytest.mark.parametrize(
    "text",
    [
        "udp:127.0.0.1:14550",
        "udpin:127.0.0.1:14550",
        "tcp:127.0.0.1:5760",
        "udpout:127.0.0.1",
        "udpout::14550",
        "udpout:127.0.0.1:0",
        "udpout:127.0.0.1:70000",
        "udpout:127.0.0.1:14550:1",
        "udpout:127.0.0.1:port",
        " udpout:127.0.0.1:14550",
        "/dev/ttyUSB0",
    ],
)
def test_only_udpout_host_port_is_accepted_in_one_line(text):
    with pytest.raises(MavlinkOutError, match="udpout:HOST:PORT") as err:
        MavlinkOut(text)
    assert "\n" not in str(err.value) and repr(text) in str(err.value)


def test_a_good_endpoint_string_parses():
    assert parse_mavlink_out("udpout:127.0.0.1:14550") == ("127.0.0.1", 14550)
    assert parse_mavlink_out("udpout:localhost:1") == ("localhost", 1)
