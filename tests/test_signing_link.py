"""MAVLink v2 signing between the ground station (GcsSession) and the real C firmware core
(sim.firmware), with foreign senders on the same byte stream: an unsigned one, one signing
with another key, and one replaying our own earlier signed frames. The rover must follow only
ours and count the others by reason; the ground station must refuse a fake rover."""

from __future__ import annotations

import numpy as np

from groundstation.input.base import OperatorInput
from groundstation.session import FORCE_DISARM, GcsSession
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.signing import TIMESTAMP_UNITS_PER_S, timestamp_at
from sim.firmware import FirmwareCore, default_params

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
T0 = timestamp_at(1.8e9)  # the ground station's wall clock at its first tick (2027)
TICK = 0.01
AT_REST = [0, 0, 0, 0, 0, 8192, 0, 0, 0, 0, 0, 8192]  # raw IMU counts: 1 g on z, no rotation
ADC_30V_0A = [767, 512]
T_ARM = 1.5  # after the core's 1 s calibration
T_DISARM = 5.0
STILL_TIME_S = default_params()["still_time_s"]  # a disarm brakes until still this long
SPEED = 1.0


def _operator(t: float) -> OperatorInput:
    if abs(t - T_ARM) < TICK / 2:
        return OperatorInput(SPEED, 0.0, True, arm=True, source="test")
    if abs(t - T_DISARM) < TICK / 2:
        return OperatorInput(0.0, 0.0, False, disarm=True, source="test")
    return OperatorInput(SPEED, 0.0, t < T_DISARM, source="test")


def _hostile_frames(codec: MavCodec, k: int) -> list[bytes]:
    """What a stranger sends on tick k: full reverse every 0.1 s, a forced disarm every 0.5 s,
    a parameter change every second (all addressed to our rover, as our ground station)."""
    out = []
    if k % 10 == 3:
        out.append(
            codec.encode(
                dialect.MAVLink_manual_control_message(
                    1, -1000, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE
                )
            )
        )
    if k % 50 == 7:
        out.append(
            codec.encode(
                dialect.MAVLink_command_long_message(
                    1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, FORCE_DISARM, 0, 0, 0, 0, 0
                )
            )
        )
    if k % 100 == 11:
        out.append(codec.encode(dialect.MAVLink_param_set_message(1, 1, b"SPD_MAX", 0.1, 9)))
    return out


class Link:
    """GcsSession and firmware core ticked together every 10 ms; the rover's radio receives the
    ground station's bytes with ``extra(k, ours)``'s frames mixed in between ours."""

    def __init__(
        self,
        rover_key: bytes | None,
        gcs_key: bytes | None,
        checks_per_tick: int = 0,
        sign_all: bool = False,
    ) -> None:
        self.core = FirmwareCore(system_id=1, component_id=1)
        if rover_key is not None:
            self.core.enable_signing(
                rover_key, 1, 0, checks_per_tick=checks_per_tick, sign_all=sign_all
            )
        self.session = GcsSession(
            lateral_limit_rad=float(self.core.params.lateral_max_rad),
            signing_key=gcs_key,
            signing_link_id=0,
            signing_timestamp=T0,
        )
        self.rover_view = MavCodec(1, 1)  # the test's own decoder, to split our uplink into frames
        self.rng = np.random.default_rng(5)
        self.k = 0
        self.modes: list[str] = []
        self.speed_refs: list[float] = []
        self.downlink = bytearray()
        self.counters_at_tx: list[dict[str, int]] = []
        self.sys_status: list[tuple[int, object]] = []

    def step(self, extra: list[bytes], inp: OperatorInput) -> list[bytes]:
        """One tick; returns our ground station's frames of this tick (as bytes)."""
        t = self.k * TICK
        t_us = round(t * 1e6)
        ours = [bytes(m.get_msgbuf()) for m in self.rover_view.feed(self.session.tick(t, inp))]
        frames = list(ours)
        for f in extra:  # the strangers' frames anywhere among ours (ours stay in order)
            frames.insert(int(self.rng.integers(0, len(frames) + 1)), f)
        core = self.core
        core.t_us[0] = t_us
        core.inputs_i16[:] = AT_REST
        core.adc[:] = ADC_30V_0A
        core.link_rx(b"".join(frames), t_us)
        core.tick(True)
        self.counters_at_tx.append(core.link_counters())
        down = core.link_tx(t_us)
        self.downlink += down
        for m in self.session.feed(down, t):
            if m.get_type() == "SYS_STATUS":
                self.sys_status.append((self.k, m))
        self.modes.append(core.mode)
        self.speed_refs.append(float(core.outputs.speed_ref_mps))
        self.k += 1
        return ours


def _run_with_strangers(link: Link, t_end: float) -> dict[str, int]:
    unsigned = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    keyed = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    # another key, and a timestamp an hour ahead of ours: newness alone gets it nowhere
    keyed.enable_signing(OTHER_KEY, link_id=0, timestamp=T0 + 3600 * TIMESTAMP_UNITS_PER_S)
    other_sys = MavCodec(77, 1)  # a second ground station id, unsigned
    captured: list[bytes] = []
    sent = {"unsigned": 0, "bad": 0, "replay": 0}
    while link.k * TICK < t_end - 1e-9:
        k, t = link.k, link.k * TICK
        extra = _hostile_frames(unsigned, k) + _hostile_frames(other_sys, k)
        sent["unsigned"] += len(extra)
        bad = _hostile_frames(keyed, k)
        sent["bad"] += len(bad)
        replay = []
        if t > T_DISARM + 1.0 and k % 7 == 0 and captured:
            replay = [captured[(k // 7) % len(captured)]]  # our own arm and drive, re-sent
        sent["replay"] += len(replay)
        ours = link.step(extra + bad + replay, _operator(t))
        if T_ARM <= t < T_ARM + 1.0:
            captured += [f for f in ours if f[7] in (69, 76)]  # MANUAL_CONTROL, COMMAND_LONG
    return sent


def test_rover_follows_only_the_signed_ground_station_and_counts_strangers_by_reason():
    link = Link(KEY, KEY)
    sent = _run_with_strangers(link, 8.0)
    k_arm, k_disarm = round(T_ARM / TICK), round(T_DISARM / TICK)
    # armed within a tick of our arm press, and never disarmed by the strangers' forced disarms
    assert link.modes[k_arm] == "armed"
    assert set(link.modes[k_arm:k_disarm]) == {"armed"}
    # our disarm is a controlled stop: braking (at rest here), then disarmed once still
    k_off = k_disarm + round(STILL_TIME_S / TICK) + 2
    assert link.modes[k_disarm] == "failsafe"
    assert link.modes[k_off] == "disarmed"
    # the shaped reference climbs steadily to our 1 m/s, never bent by the strangers' full
    # reverse (-2.5 m/s)
    refs = np.array(link.speed_refs[k_arm:k_disarm])
    assert refs.min() >= 0.0
    assert np.all(np.diff(refs) >= 0.0)
    assert abs(refs[-1] - SPEED) < 0.01
    # the replayed arm commands and drive frames never re-arm it
    assert "armed" not in link.modes[k_disarm:]
    assert set(link.modes[k_off:]) == {"disarmed"}
    c = link.core.link_counters()
    assert sent["replay"] > 0 and sent["bad"] > 0 and sent["unsigned"] > 0
    assert (c["sign_unsigned"], c["sign_bad"], c["sign_replay"]) == (
        sent["unsigned"],
        sent["bad"],
        sent["replay"],
    )
    assert c["frames_bad"] == 0
    # the counters reach the ground in SYS_STATUS errors_count1..3, as of the tick it went out
    assert len(link.sys_status) >= 7
    for k, m in link.sys_status:
        at = link.counters_at_tx[k]
        got = (m.errors_count1, m.errors_count2, m.errors_count3, m.errors_count4)
        assert got == (at["sign_unsigned"], at["sign_bad"], at["sign_replay"], 0)
    # and the ground station took every rover frame: all signed with our key and fresh
    assert link.session.signature_rejected == {"unsigned": 0, "bad_signature": 0, "replay": 0}
    assert link.session.link_state == "connected"
    assert link.session.summary()["signature_rejected"]["replay"] == 0


def test_without_signing_the_same_stranger_disarms_and_reverses_the_rover():
    """The threat is real: the identical run on an unsigned link obeys the strangers."""
    link = Link(None, None)
    _run_with_strangers(link, T_DISARM)
    k_arm = round(T_ARM / TICK)
    # what the signed run asserts fails here: the strangers' forced disarms and full reverse
    # get in (the rover is kept from staying armed at our reference)
    followed = set(link.modes[k_arm:]) == {"armed"} and min(link.speed_refs[k_arm:]) >= 0.0
    assert not followed
    assert link.core.link_counters()["sign_unsigned"] == 0


LOW_RATE = {"HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS", "COMMAND_ACK", "PARAM_VALUE"}


def _downlink_checked_by_pymavlink(sign_all: bool) -> tuple[list, object]:
    """3 s of the rover's telemetry (with a parameter list), parsed by pymavlink with its own
    signature check (independent of protocol.signing), unsigned frames let through."""
    link = Link(KEY, KEY, sign_all=sign_all)
    tool = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)  # a parameter tool of ours: its own stream
    tool.enable_signing(KEY, link_id=2, timestamp=T0 + TIMESTAMP_UNITS_PER_S)
    request = tool.encode(dialect.MAVLink_param_request_list_message(1, 1))
    for k in range(300):
        link.step([request] if k == 150 else [], _operator(link.k * TICK))
    checker = dialect.MAVLink(None, 255, 190)
    checker.signing.secret_key = KEY
    checker.signing.allow_unsigned_callback = lambda mav, msgid: True
    msgs = checker.parse_buffer(bytes(link.downlink)) or []
    return msgs, checker.signing


def test_rover_signs_its_low_rate_telemetry_and_pymavlinks_own_check_accepts_it():
    msgs, signing = _downlink_checked_by_pymavlink(sign_all=False)
    assert len(msgs) > 300
    signed = [m for m in msgs if m.get_signed()]
    assert {m.get_type() for m in signed} == LOW_RATE  # the arm's ack, the parameter list
    # the whole list, each index once at least (the session also reads its ACC_* itself)
    indices = {m.param_index for m in signed if m.get_type() == "PARAM_VALUE"}
    assert indices == set(range(len(default_params())))
    assert signing.goodsig_count == len(signed) and signing.badsig_count == 0
    # the 5-25 Hz streams unsigned: about 140 frames/s, against ~3/s of status + parameters
    unsigned_types = {m.get_type() for m in msgs if not m.get_signed()}
    assert unsigned_types == {
        "ATTITUDE", "SB_IMU_PENDULUM", "SB_IMU_DIFFERENTIAL", "SB_ENCODERS", "SB_MOTORS",
        "SB_PENDULUM", "SB_CONTROL",
    }  # fmt: skip
    # the rover's timestamps run on from ours (it has no clock of its own but the tick)
    last = signed[-1].get_msgbuf()
    ts = int.from_bytes(last[-12:-6], "little")
    assert T0 <= ts <= T0 + 3 * TIMESTAMP_UNITS_PER_S + 1000


def test_with_sign_all_every_rover_frame_is_signed_and_passes_pymavlinks_check():
    msgs, signing = _downlink_checked_by_pymavlink(sign_all=True)
    assert len(msgs) > 300
    assert signing.sig_count == len(msgs) == signing.goodsig_count


def test_ground_station_takes_the_unsigned_high_rate_streams_and_the_signed_status():
    link = Link(KEY, KEY, checks_per_tick=1)
    for _ in range(300):
        link.step([], _operator(link.k * TICK))
    assert link.session.signature_rejected == {"unsigned": 0, "bad_signature": 0, "replay": 0}
    assert link.session.link_state == "connected"
    assert link.session.rover_mode == link.core.mode


def test_ground_station_rejects_unsigned_status_but_takes_unsigned_streams_from_anyone():
    """The trade-off (docs/signing.md): a stranger's unsigned SB_MOTORS reaches the display, its
    unsigned HEARTBEAT, COMMAND_ACK or PARAM_VALUE never does."""
    session = GcsSession(signing_key=KEY, signing_timestamp=T0)
    session.tick(0.0, None)
    fake = MavCodec(1, 1)
    hb = dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER,
        dialect.MAV_AUTOPILOT_GENERIC,
        dialect.MAV_MODE_FLAG_SAFETY_ARMED,
        dialect.SB_FIRMWARE_MODE_ARMED,
        dialect.MAV_STATE_ACTIVE,
        3,
    )
    ack = dialect.MAVLink_command_ack_message(
        dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 255, 190
    )
    pv = dialect.MAVLink_param_value_message(b"SPD_MAX", 9.0, 9, 49, 23)
    motors = dialect.MAVLink_sb_motors_message(100, 50, 50, 0x7FFF, 0x7FFF, 30000, 100, 2)
    got = session.feed(fake.encode(hb) + fake.encode(ack) + fake.encode(pv), 0.1)
    assert got == [] and session.rover_mode is None
    assert session.signature_rejected["unsigned"] == 3
    got = session.feed(fake.encode(motors), 0.2)
    assert [m.get_type() for m in got] == ["SB_MOTORS"]
    assert session.signature_rejected["unsigned"] == 3


def test_the_ground_stations_uplink_fits_one_check_per_tick():
    """The Mega's budget (one signature check a tick) against our own uplink, no stranger: a
    command sent with a MANUAL_CONTROL or HEARTBEAT in the same tick waits one tick (held
    over), so arm and disarm take effect within two ticks; only a periodic frame is ever
    skipped (a third in one tick), and nothing is refused."""
    link = Link(KEY, KEY, checks_per_tick=1)
    while link.k * TICK < 7.0 - 1e-9:
        link.step([], _operator(link.k * TICK))
    k_arm, k_disarm = round(T_ARM / TICK), round(T_DISARM / TICK)
    modes = link.modes
    first_armed = modes.index("armed")
    assert k_arm <= first_armed <= k_arm + 1
    assert set(modes[first_armed:k_disarm]) == {"armed"}
    # the disarm is taken within two ticks (a controlled stop: braking, at rest here), and the
    # motors are off once the rover has been still for still_time_s
    k_stop = modes.index("failsafe", k_disarm)
    assert k_stop <= k_disarm + 1
    k_off = modes.index("disarmed", k_stop)
    assert k_off <= k_stop + round(STILL_TIME_S / TICK) + 1
    assert set(modes[k_off:]) == {"disarmed"}
    c = link.core.link_counters()
    assert (c["sign_unsigned"], c["sign_bad"], c["sign_replay"]) == (0, 0, 0)
    # skipped: at most one frame per tick in which the ground sent three (HEARTBEAT, command,
    # MANUAL_CONTROL); the ground's heartbeats come once a second
    assert c["sign_skipped"] <= 7


def test_rover_without_our_key_is_a_stranger_to_the_ground_station():
    link = Link(OTHER_KEY, KEY)
    for _ in range(300):
        link.step([], _operator(link.k * TICK))
    assert link.session.rover_mode is None  # not one of its HEARTBEATs believed
    rejected = link.session.signature_rejected
    assert rejected["bad_signature"] > 0 and rejected["unsigned"] == 0
    # and the rover, for its part, took none of ours
    assert link.core.mode != "armed"
    assert link.core.link_counters()["sign_bad"] > 0


def test_ground_station_rejects_a_fake_and_a_replayed_rover_once_warned_per_reason():
    session = GcsSession(signing_key=KEY, signing_timestamp=T0)
    session.tick(0.0, None)
    genuine = MavCodec(1, 1)
    genuine.enable_signing(KEY, link_id=1, timestamp=T0)
    hb_armed = dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER,
        dialect.MAV_AUTOPILOT_GENERIC,
        dialect.MAV_MODE_FLAG_SAFETY_ARMED,
        dialect.SB_FIRMWARE_MODE_ARMED,
        dialect.MAV_STATE_ACTIVE,
        3,
    )
    first = genuine.encode(hb_armed)
    session.feed(first, 0.1)
    assert session.rover_mode == "armed"
    fake = MavCodec(1, 1)  # unsigned
    foreign = MavCodec(1, 1)
    foreign.enable_signing(OTHER_KEY, link_id=1, timestamp=T0 + 10)
    for k in range(5):
        session.feed(fake.encode(hb_armed) + foreign.encode(hb_armed) + first, 0.2 + k)
    assert session.signature_rejected == {"unsigned": 5, "bad_signature": 5, "replay": 5}
    warnings = [e.text for e in session.drain_events() if e.level == "warning"]
    assert sum("rejected" in w for w in warnings) == 3
    assert session.frames_received == 1
    # the USB radio gateway's own RADIO_STATUS is not the rover's: taken unsigned
    radio = MavCodec(ord("3"), dialect.MAV_COMP_ID_UDP_BRIDGE)
    session.feed(radio.encode(dialect.MAVLink_radio_status_message(150, 140, 100, 10, 5, 0, 0)), 6)
    assert session.rssi == 150
    assert session.signature_rejected["unsigned"] == 5
    stats = session.codec.stats()
    assert stats.bytes_in == (
        stats.frame_bytes + stats.rejected_bytes + stats.garbage_bytes + stats.pending
    )
