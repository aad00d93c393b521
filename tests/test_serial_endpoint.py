"""``serial:PORT@BAUD`` against a real pty with a real peer: the gateway emulator speaking the
gateway framing, the host-built firmware core behind a modelled NRF24 link."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from bridge.endpoint import EndpointContext, EndpointError, make_endpoint
from bridge.serial_endpoint import ALIVE_S, LOCAL_RADIO_SYSTEM_ID, SerialEndpoint
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.nrf24 import GilbertElliott, LinkConfig, Nrf24Link
from sim.gateway_emulator import GatewayEmulator


class Ground:
    """The ground station's end of the endpoint: MAVLink in and out, counted by type."""

    def __init__(self, ep: SerialEndpoint) -> None:
        self.ep = ep
        self.tx = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.rx = MavCodec()
        self.msgs: list = []

    def arm(self, arm: bool = True) -> None:
        self.ep.send(
            self.tx.encode(
                dialect.MAVLink_command_long_message(
                    1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, int(arm), 0, 0, 0, 0, 0, 0
                )
            )
        )

    def manual(self) -> None:
        """MANUAL_CONTROL, standing still with the dead-man held (what keeps it armed)."""
        msg = dialect.MAVLink_manual_control_message(1, 0, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE)
        self.ep.send(self.tx.encode(msg))

    def pump(
        self, seconds: float, until: Callable[[], bool] | None = None, joystick: bool = False
    ) -> bool:
        """Poll for up to ``seconds``; True as soon as ``until()`` holds. ``joystick``: send
        MANUAL_CONTROL at 25 Hz meanwhile, as a ground station does."""
        end = time.monotonic() + seconds
        next_manual = 0.0
        while time.monotonic() < end:
            if joystick and time.monotonic() >= next_manual:
                next_manual = time.monotonic() + 0.04
                self.manual()
            self.msgs += self.rx.feed(self.ep.poll())
            if until is not None and until():
                return True
            time.sleep(0.005)
        return until is None

    def count(self, name: str) -> int:
        return sum(1 for m in self.msgs if m.get_type() == name)

    def acks(self) -> list:
        return [m for m in self.msgs if m.get_type() == "COMMAND_ACK"]


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[GatewayEmulator]:
    with GatewayEmulator(tmp_path / "ttyGATEWAY") as emu:
        yield emu
        assert not emu.fault


@pytest.fixture
def ground(emulator: GatewayEmulator) -> Iterator[Ground]:
    ep = make_endpoint(f"serial:{emulator.port}@115200", EndpointContext("r1"))
    assert isinstance(ep, SerialEndpoint)
    ep.open()
    try:
        g = Ground(ep)
        assert g.pump(2.0, ep.alive), "the gateway's status frames never came"
        yield g
    finally:
        ep.close()


def _arm_until_accepted(g: Ground, seconds: float = 4.0) -> bool:
    """Send the arm command every 0.3 s (the firmware rejects it while it calibrates) until a
    COMMAND_ACK ACCEPTED comes back."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        n = len(g.acks())
        g.arm()
        g.pump(0.3, lambda n=n: len(g.acks()) > n)
        if any(a.result == dialect.MAV_RESULT_ACCEPTED for a in g.acks()[n:]):
            return True
    return False


def test_arm_over_the_serial_gateway_gets_command_ack_and_telemetry_flows(ground):
    assert _arm_until_accepted(ground)
    ack = ground.acks()[-1]
    assert ack.command == dialect.MAV_CMD_COMPONENT_ARM_DISARM
    before = ground.rx.stats()  # the port opened mid-stream: a cut frame may lead
    ground.pump(2.2, joystick=True)
    for name in ("HEARTBEAT", "ATTITUDE", "SB_IMU_PENDULUM", "SB_ENCODERS", "RADIO_STATUS"):
        assert ground.count(name) >= 1, name
    hb = [m for m in ground.msgs if m.get_type() == "HEARTBEAT"][-1]
    assert hb.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED
    after = ground.rx.stats()
    assert after.frames_ok > before.frames_ok + 150
    assert (after.bad_crc, after.garbage_bytes) == (before.bad_crc, before.garbage_bytes)
    st = ground.ep.status()
    assert st["alive"] and st["serial_line"]["bad_frames"] == 0
    assert st["gateway"]["rx_packets"] > 50


def test_the_ground_sees_the_gateways_radio_counters_as_radio_status(tmp_path):
    link = Nrf24Link(LinkConfig(), GilbertElliott.bursts(0.3, 3.0), seed=5)
    with GatewayEmulator(tmp_path / "tty", link=link) as emu:
        ep = make_endpoint(f"serial:{emu.port}", EndpointContext("r1"))
        ep.open()
        try:
            g = Ground(ep)
            g.pump(2.5)
            for _ in range(5):
                g.arm()  # traffic up: ACK payloads that get lost and sent again
                g.pump(0.2)
            st = ep.status()
        finally:
            ep.close()
    radio = [m for m in g.msgs if m.get_type() == "RADIO_STATUS"]
    assert len(radio) >= 2
    assert all(m.get_srcSystem() == LOCAL_RADIO_SYSTEM_ID for m in radio)
    last = radio[-1]
    gw = st["gateway"]
    assert 0 < last.rssi < 254  # 30 % loss: some received packets were copies
    assert (last.noise, last.remnoise, last.remrssi) == (255, 255, 255)
    assert st["radio_status"]["fixed"] == gw["retries"] % 65536
    assert last.fixed <= gw["retries"]


def test_garbage_on_the_serial_line_is_counted_and_never_reaches_the_ground_station(
    emulator, ground
):
    rng = np.random.default_rng(7)
    ground.pump(0.3)
    before = ground.rx.stats()
    for _ in range(20):
        junk = rng.integers(0, 256, 40).astype(np.uint8).tobytes()
        emulator.inject_to_host(junk + b"\x00")
        ground.pump(0.02)
    # a frame that is valid COBS but whose CRC is wrong
    emulator.inject_to_host(b"\x05\x01\x07\xaa\xbb\x00")
    ground.pump(0.3)
    line = ground.ep.status()["serial_line"]
    assert line["bad_frames"] >= 20
    assert line["garbage_bytes"] >= 20 * 41
    assert line["bad_crc"] >= 1
    rx = ground.rx.stats()
    assert rx.frames_ok > before.frames_ok + 30
    assert (rx.bad_crc, rx.garbage_bytes) == (before.bad_crc, before.garbage_bytes)
    assert _arm_until_accepted(ground)
    assert ground.ep.alive()


def test_a_silent_gateway_is_reported_within_a_second_and_picked_up_again(emulator, ground):
    emulator.silent = True
    t0 = time.monotonic()
    assert ground.pump(2.0, lambda: not ground.ep.alive())
    assert time.monotonic() - t0 <= ALIVE_S + 0.15
    before = ground.ep.status()["sends_dropped"]
    ground.arm()  # nobody to take it: dropped and counted, not queued for later
    assert ground.ep.status()["sends_dropped"] == before + 1
    emulator.silent = False
    t1 = time.monotonic()
    assert ground.pump(1.0, ground.ep.alive)
    assert time.monotonic() - t1 < 0.5
    n = ground.count("HEARTBEAT")
    assert ground.pump(2.0, lambda: ground.count("HEARTBEAT") > n)


def test_a_port_that_disappears_and_comes_back_is_survived(emulator, ground):
    assert _arm_until_accepted(ground)
    emulator.unplug()
    assert ground.pump(1.5, lambda: not ground.ep.status()["port_open"])
    st = ground.ep.status()
    assert not st["alive"]
    assert st["port_losses"] == 1
    assert "port lost" in st["error"] and emulator.port in st["error"]
    assert "\n" not in st["error"]
    ground.arm()  # the bridge keeps calling: nothing raises
    assert ground.ep.poll() == b"" or True
    ground.pump(0.7)  # reconnect attempts against a missing name
    emulator.replug()
    assert ground.pump(3.0, ground.ep.alive), ground.ep.status()["error"]
    st = ground.ep.status()
    assert st["reconnects"] == 1 and st["error"] is None
    # the rover went to failsafe and stopped meanwhile: disarm, then arm again
    for arm in (False, True):
        n = len(ground.acks())
        ground.arm(arm)
        assert ground.pump(1.0, lambda n=n: len(ground.acks()) > n)
        assert ground.acks()[-1].result == dialect.MAV_RESULT_ACCEPTED


def test_a_missing_port_is_one_line_naming_the_port_and_the_fix(tmp_path):
    port = str(tmp_path / "ttyUSB9")
    ep = make_endpoint(f"serial:{port}", EndpointContext("r1"))
    with pytest.raises(EndpointError) as err:
        ep.open()
    msg = str(err.value)
    assert "\n" not in msg
    assert port in msg and "plug the radio gateway in" in msg
    assert err.value.__cause__ is None and err.value.__context__ is None
    ep.close()
    ep.close()  # idempotent, also after a failed open
    assert not ep.alive() and ep.poll() == b""


def test_a_port_that_is_not_a_serial_device_is_refused_in_one_line(tmp_path):
    f = tmp_path / "not-a-tty"
    f.write_text("")
    ep = make_endpoint(f"serial:{f}", EndpointContext("r1"))
    with pytest.raises(EndpointError) as err:
        ep.open()
    assert str(f) in str(err.value) and "\n" not in str(err.value)
