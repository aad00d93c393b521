"""``serial-raw:PORT[@BAUD]`` against a real pty with a peer that speaks raw MAVLink v2 (a rover
on a USB-serial cable): parsing, liveness from CRC-valid frames only, bytes passed through
unchanged both ways, drops while the rover is not there, one-line errors."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from bridge.endpoint import (
    ACCEPTED_FORMS,
    EndpointContext,
    EndpointError,
    make_endpoint,
    parse_endpoint,
)
from bridge.raw_serial_endpoint import RawSerialEndpoint
from bridge.serial_endpoint import ALIVE_S
from bus.session import free_loopback_ports as free_ports
from protocol.codec import MavCodec, dialect

from .zenoh_helpers import ep, wait_for

ROOT = Path(__file__).resolve().parents[1]


class FakeClock:
    """Monotonic seconds the test moves by hand (liveness without timed waits)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Rover:
    """The far end of a pty: what a rover's UART sees."""

    def __init__(self, link: Path) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        link.symlink_to(os.ttyname(self.slave))
        self.codec = MavCodec()  # the rover: system 1
        self.got = bytearray()

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def read(self) -> bytes:
        with contextlib.suppress(BlockingIOError):
            self.got += os.read(self.master, 65536)
        return bytes(self.got)

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def cable(tmp_path: Path) -> Iterator[tuple[Rover, RawSerialEndpoint, FakeClock]]:
    link = tmp_path / "ttyACM0"
    rover = Rover(link)
    clock = FakeClock()
    spec = parse_endpoint(f"serial-raw:{link}")
    endpoint = RawSerialEndpoint(spec, EndpointContext("r1"), clock=clock)
    endpoint.open()
    try:
        yield rover, endpoint, clock
    finally:
        endpoint.close()
        rover.close()


def _heartbeat(codec: MavCodec) -> bytes:
    return codec.encode(
        dialect.MAVLink_heartbeat_message(
            dialect.MAV_TYPE_GROUND_ROVER, dialect.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 4
        )
    )


@pytest.mark.parametrize(
    ("text", "port", "baud", "canonical"),
    [
        ("serial-raw:/dev/ttyACM0", "/dev/ttyACM0", 115200, "serial-raw:/dev/ttyACM0@115200"),
        ("serial-raw:/dev/ttyUSB1@57600", "/dev/ttyUSB1", 57600, "serial-raw:/dev/ttyUSB1@57600"),
    ],
)
def test_serial_raw_endpoint_strings_parse_like_serial_ones(text, port, baud, canonical):
    spec = parse_endpoint(text)
    assert spec.kind == "serial-raw" and spec.args == {"port": port, "baud": baud}
    assert spec.text == canonical
    assert "serial-raw:PORT[@BAUD]" in ACCEPTED_FORMS
    assert isinstance(make_endpoint(spec, EndpointContext("r1")), RawSerialEndpoint)


@pytest.mark.parametrize("text", ["serial-raw:", "serial-raw:/dev/x@", "serial-raw:/dev/x@fast"])
def test_a_bad_serial_raw_string_is_one_line_naming_the_accepted_forms(text):
    with pytest.raises(ValueError) as err:
        parse_endpoint(text)
    assert "\n" not in str(err.value) and ACCEPTED_FORMS in str(err.value)


def test_the_rover_is_alive_on_a_valid_frame_only_and_dead_after_a_silent_second(cable):
    rover, endpoint, clock = cable
    assert not endpoint.alive()
    junk = b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" + bytes(11)  # a header, a bad CRC
    rover.write(b"hello" + junk)
    assert wait_for(lambda: endpoint.status()["bytes_in"] == 5 + len(junk), 5.0)
    assert not endpoint.alive() and endpoint.status()["serial_line"]["frames_ok"] == 0
    rover.write(_heartbeat(rover.codec))
    assert wait_for(endpoint.alive, 5.0)
    clock.t += ALIVE_S + 0.01
    assert not endpoint.alive()
    st = endpoint.status()
    assert st["kind"] == "serial-raw" and st["frames_in"] == 1 and st["port_open"]


def test_bytes_pass_unchanged_both_ways_once_the_rover_is_heard(cable):
    rover, endpoint, _ = cable
    gcs = MavCodec(255, 190)
    early = gcs.encode(dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    endpoint.send(early)  # nobody heard yet: dropped, not queued
    assert endpoint.status()["sends_dropped"] == 1
    down = _heartbeat(rover.codec) + b"\x00\x01" + _heartbeat(rover.codec)
    rover.write(down)
    got = bytearray()
    assert wait_for(lambda: (got.extend(endpoint.poll()), len(got) >= len(down))[1], 5.0)
    assert bytes(got) == down  # garbage between frames too: the bridge's parser counts it
    cmd = gcs.encode(
        dialect.MAVLink_command_long_message(
            1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
        )
    )
    endpoint.send(cmd)
    assert wait_for(lambda: rover.read() == cmd, 5.0)  # no framing added, the early frame gone
    assert endpoint.status()["bytes_out"] == len(cmd)


def test_a_missing_port_is_one_line_naming_the_kind_the_port_and_the_fix(tmp_path):
    port = str(tmp_path / "ttyACM9")
    endpoint = make_endpoint(f"serial-raw:{port}", EndpointContext("r1"))
    with pytest.raises(EndpointError) as err:
        endpoint.open()
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"serial-raw:{port}:")
    assert "plug the rover's USB-serial cable in" in msg
    endpoint.close()
    assert not endpoint.alive() and endpoint.poll() == b""


@pytest.mark.live
def test_spherebench_bridge_on_a_missing_raw_port_is_one_line_and_exit_2(tmp_path):
    (port,) = free_ports(1)
    missing = tmp_path / "ttyACM9"
    r = subprocess.run(
        [sys.executable, "-m", "spherebench", "bridge", "--rover", "raw1",
         "--endpoint", f"serial-raw:{missing}", "--listen", ep(port), "--connect", ep(port + 1)],
        capture_output=True, text=True, timeout=30, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert f"serial-raw:{missing}" in lines[0] and "USB-serial cable" in lines[0]
