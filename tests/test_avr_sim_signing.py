"""MAVLink signing on the flashable AVR firmware, end to end in simavr: the key and the signing
timestamp provisioned into the simulated EEPROM by ``spherebench keygen --eeprom`` (Intel HEX,
loaded as avrdude would), the flight image (radio on UART0, rover_core_uart0.elf) on a pty,
the bridge's serial-raw endpoint on that pty carrying our signed ground station and two
strangers (one unsigned, one with another key) byte stream by byte stream.

Flown: the strangers alone cannot arm the rover and SYS_STATUS counts each of their frames; our
signed ground station arms it while the unsigned stranger keeps sending disarm; our disarm; the
EEPROM dumped at exit then holds a newer timestamp record than the one loaded, at or beyond our
disarm frame's timestamp; a second boot from that EEPROM signs its first HEARTBEAT at or beyond
the saved timestamp plus the save interval. A damaged key record boots with signing off.
Timestamps are compared with the EEPROM records as parsed here (test_sign_eeprom's reader and
CRCs), not with the firmware's own report of them.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from bridge.endpoint import EndpointContext, make_endpoint
from firmware_tools import simavr_pty
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, ROVER_UNSIGNED_OK, MavCodec, dialect
from protocol.signing import TIMESTAMP_UNITS_PER_S, SigningClock, load_key_file, timestamp_at
from spherebench.cli import main

from .avr_sim import make_firmware
from .test_sign_eeprom import crc8_by_division, hex_to_image

pytestmark = pytest.mark.avr

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
WAIT_S = 30.0  # generous: waits end as soon as the event is seen; no timing is asserted
SAVE_INTERVAL = 10 * TIMESTAMP_UNITS_PER_S  # drv_sign_store.h SIGN_STORE_SAVE_INTERVAL_US
ARMED_MS = 3000  # rover time armed under the signed uplink and the stranger's disarms
RING, SLOT, SLOTS = 64, 8, 128  # drv_sign_store.h layout
ARM = dialect.MAV_CMD_COMPONENT_ARM_DISARM


def newest_record(image: bytes) -> tuple[int, int] | None:
    """(seq, timestamp) of the ring's newest valid record, parsed here from the layout."""
    best: tuple[int, int] | None = None
    for slot in range(SLOTS):
        rec = image[RING + slot * SLOT : RING + (slot + 1) * SLOT]
        seq, ts6 = rec[7], rec[:6]
        if rec == b"\xff" * SLOT or seq % SLOTS != slot:
            continue
        if rec[6] != crc8_by_division(bytes((seq,)) + ts6):
            continue
        if best is None or 0 < (seq - best[0]) % 256 < 128:
            best = (seq, int.from_bytes(ts6, "little"))
    return best


def signed_ts(msg) -> int | None:
    """The signing timestamp of a received frame, None when it came unsigned."""
    buf = bytes(msg._msgbuf)
    if not buf[2] & 0x01:
        return None
    return int.from_bytes(buf[-12:-6], "little")


class Pty:
    """One serial-raw endpoint on the simulator's pty: what each sender encodes goes out on it,
    what the rover sends is parsed by a ground-station receiver holding the key (the high-rate
    streams taken unsigned, as GcsSession)."""

    def __init__(self, port: str, key: bytes) -> None:
        self.ep = make_endpoint(f"serial-raw:{port}", EndpointContext("avr-sign-test"))
        self.ep.open()
        self.rx = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.rx.enable_signing(key, allow_unsigned=ROVER_UNSIGNED_OK)
        self.got: list = []

    def send(self, codec: MavCodec, *msgs) -> bytes:
        data = b"".join(codec.encode(m) for m in msgs)
        self.ep.send(data)
        return data

    def pump(self, pred, timeout_s: float, every=None, period_s: float = 0.04):
        """Poll the rover's bytes (``every()`` each ``period_s``) until ``pred()`` is truthy:
        returns its value, or None after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        next_send = 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_send:
                next_send = time.monotonic() + period_s
                every()
            self.got += self.rx.feed(self.ep.poll())
            v = pred()
            if v:
                return v
            time.sleep(0.005)
        return None

    def of(self, name: str, since: int = 0) -> list:
        return [m for m in self.got[since:] if m.get_type() == name and m.get_srcSystem() == 1]

    def close(self) -> None:
        self.ep.close()


def _heartbeat():
    return dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )


def _manual():
    return dialect.MAVLink_manual_control_message(1, 0, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE)


def _arm(on: bool):
    return dialect.MAVLink_command_long_message(1, 1, ARM, 0, 1 if on else 0, 0, 0, 0, 0, 0, 0)


def _acks(pty: Pty, since: int = 0) -> list:
    return [m for m in pty.of("COMMAND_ACK", since) if m.command == ARM]


@pytest.fixture(scope="module")
def build():
    make_firmware("build/avr/rover_core_uart0.elf", "build/host/simavr_pty")


@pytest.fixture(scope="module")
def provisioned(build, tmp_path_factory):
    """A key file and its EEPROM image from keygen, as the raw bytes avrdude leaves."""
    d = tmp_path_factory.mktemp("sign")
    key_file, eep = d / "bench.key", d / "rover.eep"
    assert main(["keygen", str(key_file)]) == 0
    assert main(["keygen", "--eeprom", str(eep), str(key_file)]) == 0
    image = hex_to_image(eep.read_text())
    (d / "eeprom.bin").write_bytes(image)
    return d, load_key_file(key_file), image


@pytest.fixture(scope="module")
def flown(provisioned):
    """Boot 1 from the provisioned EEPROM: strangers, then our arm and disarm; the EEPROM
    dumped at exit; what was sent and seen."""
    d, key, _ = provisioned
    sim = simavr_pty.SimavrPty(
        speed=1.0, stats_period_s=0.25, eeprom_in=d / "eeprom.bin", eeprom_out=d / "after.bin"
    ).start()
    pty = Pty(sim.pty, key)
    ours = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    ours.enable_signing(key, timestamp=timestamp_at(time.time()))
    clock = SigningClock(ours.signing)
    unsigned = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    other = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    other.enable_signing(os.urandom(32), timestamp=timestamp_at(time.time()))
    sent = {"unsigned": 0, "other": 0}
    rec: dict = {"sent": sent}
    other_cycle = [_arm(True), _heartbeat(), _manual()]
    try:
        # the firmware's UART is up once it talks: from then on every byte sent is counted
        assert pty.pump(lambda: pty.of("HEARTBEAT"), WAIT_S), "no HEARTBEAT from the AVR"

        # Phase A: only the strangers, through calibration and a second of the disarmed rover.
        def strangers():
            pty.send(unsigned, _heartbeat(), _arm(True), _manual())
            sent["unsigned"] += 3
            pty.send(other, other_cycle[sent["other"] % 3])  # one a tick at most: all checked
            sent["other"] += 1

        calibrated = pty.pump(
            lambda: [
                m for m in pty.of("HEARTBEAT") if m.custom_mode == dialect.SB_FIRMWARE_MODE_DISARMED
            ],
            WAIT_S,
            strangers,
        )
        assert calibrated, "no signed HEARTBEAT saying disarmed (calibration over)"
        n = len(pty.got)
        pty.pump(lambda: len(pty.of("SYS_STATUS", n)) >= 2, WAIT_S, strangers)
        rec["sent_a"] = dict(sent)
        n = len(pty.got)
        pty.pump(lambda: len(pty.of("SYS_STATUS", n)) >= 2, WAIT_S)  # quiet: all counted
        rec["status_a"] = pty.of("SYS_STATUS", n)[-1]
        rec["phase_a"] = list(pty.got)

        # Phase B: our signed ground station arms it; the unsigned stranger keeps disarming.
        # Ours: one signed frame per 40 ms (a HEARTBEAT a second, else MANUAL_CONTROL), the arm
        # beside it: two in a tick at most, the command held for the next (docs/signing.md budget).
        beat = [0]

        def ours_and_unsigned():
            clock.tick(time.monotonic())
            pty.send(ours, _heartbeat() if beat[0] % 25 == 0 else _manual())
            beat[0] += 1
            pty.send(unsigned, _arm(False), _manual())
            sent["unsigned"] += 2

        n_b = len(pty.got)
        end_arm = time.monotonic() + WAIT_S
        while time.monotonic() < end_arm and not [
            m for m in _acks(pty, n_b) if m.result == dialect.MAV_RESULT_ACCEPTED
        ]:
            clock.tick(time.monotonic())
            pty.send(ours, _arm(True))
            pty.pump(lambda: _acks(pty, n_b), 0.5, ours_and_unsigned)
        rec["arm_acks"] = _acks(pty, n_b)
        i_armed = len(pty.got)
        # 3 s of rover time armed (SB_MOTORS' time_boot_ms), disarms arriving unsigned: every
        # check and signature between the ticks keeps up (a starved one would end in failsafe)
        first = pty.pump(lambda: pty.of("SB_MOTORS", i_armed), WAIT_S, ours_and_unsigned)
        t0 = first[0].time_boot_ms if first else 0
        pty.pump(
            lambda: any(m.time_boot_ms >= t0 + ARMED_MS for m in pty.of("SB_MOTORS", i_armed)),
            WAIT_S,
            ours_and_unsigned,
        )
        rec["armed_motors"] = pty.of("SB_MOTORS", i_armed)

        # Phase C: our disarm until accepted; then silence until the strangers' last frames
        # are in two SYS_STATUS reports later and the harness saw the save complete.
        n_c = len(pty.got)
        disarm_ts = []
        end_disarm = time.monotonic() + WAIT_S
        while time.monotonic() < end_disarm and not [
            m for m in _acks(pty, n_c) if m.result == dialect.MAV_RESULT_ACCEPTED
        ]:
            clock.tick(time.monotonic())
            frame = pty.send(ours, _arm(False))
            disarm_ts.append(int.from_bytes(frame[-12:-6], "little"))
            pty.pump(lambda: _acks(pty, n_c), 0.5)
        rec["disarm_ts"] = disarm_ts
        n_d = len(pty.got)
        pty.pump(lambda: len(pty.of("SYS_STATUS", n_d)) >= 2, WAIT_S)
        rec["sys_status"] = pty.of("SYS_STATUS", n_d)[-1]
        rec["saved"] = sim.wait(lambda s: (s.get("sign_store") or {}).get("saves", 0) >= 1, WAIT_S)
        rec["rx_rejects"] = pty.rx.signature_rejects
    finally:
        pty.close()
        rec["final"] = sim.stop()
    rec["after"] = (d / "after.bin").read_bytes()
    return rec


def test_the_provisioned_image_boots_with_its_key(provisioned, flown):
    _, _, image = provisioned
    store = flown["final"]["sign_store"]
    assert store["key"] == "ok"
    assert (store["boot_seq"], store["boot_ts"]) == newest_record(image)


def test_strangers_alone_cannot_arm_the_rover(flown):
    phase_a = flown["phase_a"]
    assert not [m for m in phase_a if m.get_type() == "COMMAND_ACK"]
    hbs = [m for m in phase_a if m.get_type() == "HEARTBEAT"]
    assert hbs and not [m for m in hbs if m.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED]
    # the rover's status frames came signed with our key (the receiver refuses anything else)
    assert all(signed_ts(m) is not None for m in hbs)


def test_our_signed_ground_station_arms_it_and_the_unsigned_disarms_do_nothing(flown):
    accepted = [m for m in flown["arm_acks"] if m.result == dialect.MAV_RESULT_ACCEPTED]
    assert accepted, "our signed arm command was never accepted"
    motors = flown["armed_motors"]
    assert motors and motors[-1].time_boot_ms - motors[0].time_boot_ms >= ARMED_MS
    assert all(m.mode == dialect.SB_FIRMWARE_MODE_ARMED for m in motors)


def test_sys_status_counts_every_stranger_frame_by_reason(flown):
    a, sent_a = flown["status_a"], flown["sent_a"]
    assert a.errors_count1 == sent_a["unsigned"]  # unsigned
    # another key's: each checked and refused, unless a host stall bunched more than two
    # into one tick (then skipped unchecked, errors_count4)
    assert a.errors_count2 + a.errors_count4 == sent_a["other"] and a.errors_count2 > 0
    st = flown["sys_status"]
    assert st.errors_count1 == flown["sent"]["unsigned"]  # all of them, to the end
    assert st.errors_count2 == a.errors_count2  # none of ours ever refused as another key's
    assert st.errors_count3 == 0  # replay: none
    assert flown["rx_rejects"] == {"unsigned": 0, "bad_signature": 0, "replay": 0}


def test_after_the_disarm_the_eeprom_holds_a_newer_timestamp_than_loaded(provisioned, flown):
    _, _, image = provisioned
    assert flown["disarm_ts"], "no disarm sent"
    assert flown["saved"] is not None, "the firmware never completed a save"
    assert flown["after"][:64] == image[:64]  # the key record untouched
    loaded, saved = newest_record(image), newest_record(flown["after"])
    assert loaded is not None and saved is not None
    assert (saved[0] - loaded[0]) % 256 >= 1
    assert saved[1] > loaded[1]
    # the rover accepted our disarm, so its timestamp had reached that frame's
    assert saved[1] >= min(flown["disarm_ts"])


def test_a_reboot_from_the_saved_eeprom_signs_beyond_the_saved_timestamp(provisioned, flown):
    d, key, _ = provisioned
    saved = newest_record(flown["after"])
    assert saved is not None
    (d / "reboot.bin").write_bytes(flown["after"])
    sim = simavr_pty.SimavrPty(speed=1.0, stats_period_s=0.25, eeprom_in=d / "reboot.bin").start()
    pty = Pty(sim.pty, key)
    try:
        hb = pty.pump(lambda: pty.of("HEARTBEAT"), WAIT_S)  # nothing sent: the rover's own clock
    finally:
        pty.close()
        final = sim.stop()
    assert hb, "no signed HEARTBEAT after the reboot"
    ts = signed_ts(hb[0])
    assert ts is not None
    # the saved timestamp plus the save interval (and the 80 ms a record takes), then the
    # rover's own tick clock: its first HEARTBEAT comes within its first 2 s
    assert ts >= saved[1] + SAVE_INTERVAL
    assert ts <= saved[1] + SAVE_INTERVAL + 8000 + 2 * TIMESTAMP_UNITS_PER_S
    assert final["sign_store"]["boot_ts"] == saved[1]


def test_a_damaged_key_record_boots_with_signing_off(provisioned):
    d, _, image = provisioned
    bad = bytearray(image)
    bad[10] ^= 0x01  # one key bit: the CRC no longer matches
    (d / "bad.bin").write_bytes(bytes(bad))
    sim = simavr_pty.SimavrPty(speed=1.0, stats_period_s=0.25, eeprom_in=d / "bad.bin").start()
    ep = make_endpoint(f"serial-raw:{sim.pty}", EndpointContext("avr-sign-test"))
    ep.open()
    rx = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    got: list = []
    try:
        end = time.monotonic() + WAIT_S
        while time.monotonic() < end and not [m for m in got if m.get_type() == "HEARTBEAT"]:
            got += rx.feed(ep.poll())
            time.sleep(0.01)
    finally:
        ep.close()
        final = sim.stop()
    hbs = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert hbs and signed_ts(hbs[0]) is None  # what the ground station sees: unsigned
    assert final["sign_store"]["key"] == "bad"


def test_the_harness_refuses_a_bad_eeprom_image_in_one_line(build, tmp_path):
    big = tmp_path / "big.bin"
    big.write_bytes(b"\xff" * 4097)
    for args, needle in (
        (["--eeprom-in", str(tmp_path / "nope.bin")], "cannot read the EEPROM image"),
        (["--eeprom-in", str(big)], "4097 bytes"),
        (["--eeprom-in"], "without its value"),
    ):
        r = subprocess.run(
            [str(simavr_pty.HARNESS), str(simavr_pty.ELF), *args],  # getopt_long permutes
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
        assert r.returncode == 2, (args, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)
        assert "SIMAVR_PTY" not in r.stdout
