"""The ground station's MAVLink session against the real C firmware core (sim.firmware), both
ways over real MAVLink frames: arming and its ACK, the 25 Hz MANUAL_CONTROL, retries when a
command or its ACK is lost, the link state, the e-stop, and the twin driven through it."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from groundstation.input.base import OperatorInput
from groundstation.input.script import ScriptInput
from groundstation.session import (
    FORCE_DISARM,
    LINK_LOST_S,
    LOSS_WINDOW_S,
    GcsSession,
)
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from sim.firmware import FirmwareCore
from sim.scenario import load_scenario
from sim.sil import ClosedLoopPilot, closed_loop_twin

TICK = 0.01
AT_REST = [0, 0, 0, 0, 0, 8192, 0, 0, 0, 0, 0, 8192]  # raw IMU counts: 1 g on z, no rotation
ADC_30V_0A = [767, 512]  # 30 V through the 1/8 divider, 0 A on the ACS712 (2.5 V)

Filter = Callable[[list, float], list]


def _approx(x: float, abs_tol: float = 1e-9):
    return pytest.approx(x, abs=abs_tol)


def _frames(codec: MavCodec, data: bytes) -> list:
    return codec.feed(data)


class Bench:
    """GcsSession <-> firmware core at rest, ticked together every 10 ms. ``up_filter`` and
    ``down_filter`` see each tick's decoded frames and return those to deliver (their raw
    bytes are passed on untouched)."""

    def __init__(self, up_filter: Filter | None = None, down_filter: Filter | None = None):
        self.core = FirmwareCore()
        self.session = GcsSession(lateral_limit_rad=float(self.core.params.lateral_max_rad))
        self.rover_rx = MavCodec(1, 1)  # the test's own decoder of the uplink
        self.gcs_rx = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.up_filter = up_filter or (lambda frames, t: frames)
        self.down_filter = down_filter or (lambda frames, t: frames)
        self.k = 0
        self.uplink: list[tuple[int, object]] = []  # (tick index, message) delivered
        self.downlink: list[tuple[int, object]] = []
        self.events: list = []

    @property
    def now(self) -> float:
        return self.k * TICK

    def step(self, inp: OperatorInput) -> None:
        t = self.now
        t_us = round(t * 1e6)
        up = self.up_filter(_frames(self.rover_rx, self.session.tick(t, inp)), t)
        core = self.core
        core.t_us[0] = t_us
        core.inputs_i16[:] = AT_REST
        core.adc[:] = ADC_30V_0A
        core.link_rx(b"".join(bytes(m.get_msgbuf()) for m in up), t_us)
        core.tick(True)
        down = self.down_filter(_frames(self.gcs_rx, core.link_tx(t_us)), t)
        for m in down:
            self.session.on_message(m, t)
        self.uplink += [(self.k, m) for m in up]
        self.downlink += [(self.k, m) for m in down]
        self.events += self.session.drain_events()
        self.k += 1

    def run_until(self, t_end: float, inp: Callable[[float], OperatorInput]) -> None:
        while self.now < t_end - 1e-9:
            self.step(inp(self.now))

    def texts(self) -> list[str]:
        return [e.text for e in self.events]

    def sent(self, kind: str) -> list[tuple[int, object]]:
        return [(k, m) for k, m in self.uplink if m.get_type() == kind]


def _hold(speed: float = 0.0, lateral_deg: float = 0.0, enable: bool = True):
    def f(t: float) -> OperatorInput:
        return OperatorInput(speed, lateral_deg, enable, source="test")

    return f


def _arm_at(bench: Bench, t_arm: float) -> None:
    bench.run_until(t_arm, _hold())
    bench.step(OperatorInput(enable=True, arm=True, source="test"))


def test_arm_press_is_acked_and_the_firmware_reports_armed():
    bench = Bench()
    _arm_at(bench, 1.5)  # after the core's 1 s calibration
    bench.run_until(3.0, _hold())
    assert bench.core.mode == "armed"
    assert "arm accepted by the rover" in bench.texts()
    assert bench.session.rover_armed is True and bench.session.rover_mode == "armed"
    acks = [m for _, m in bench.downlink if m.get_type() == "COMMAND_ACK"]
    assert acks[-1].result == dialect.MAV_RESULT_ACCEPTED
    assert bench.session.status(bench.now).pending_command is None
    cmds = bench.sent("COMMAND_LONG")
    assert [(m.param1, m.confirmation) for _, m in cmds] == [(1.0, 0)]  # one ARM, no retry


def test_heartbeat_is_1hz_and_no_manual_control_goes_out_before_arming():
    bench = Bench()
    bench.run_until(10.0, _hold(speed=1.0))
    beats = bench.sent("HEARTBEAT")
    assert [k for k, _ in beats] == list(range(0, 1000, 100))
    assert all(m.type == dialect.MAV_TYPE_GCS for _, m in beats)
    assert bench.sent("MANUAL_CONTROL") == []
    assert bench.core.mode == "disarmed"


def test_manual_control_is_25hz_exactly_while_armed_whatever_the_stick_does():
    bench = Bench()
    _arm_at(bench, 1.5)
    k_arm = bench.k - 1
    rng = np.random.default_rng(7)
    inputs: dict[int, OperatorInput] = {}

    def wild(t: float) -> OperatorInput:
        inp = OperatorInput(
            speed_mps=float(rng.uniform(-2.0, 2.0)) if rng.random() < 0.5 else 0.3,
            lateral_deg=float(rng.uniform(-20.0, 20.0)),
            enable=bool(rng.random() < 0.8),
            source="test",
        )
        inputs[bench.k] = inp
        return inp

    bench.run_until(31.5, wild)
    manual = bench.sent("MANUAL_CONTROL")
    ticks = [k for k, _ in manual]
    assert ticks[0] == k_arm
    assert set(np.diff(ticks)) == {4}  # 0.04 s = 4 ticks of 10 ms, every time, for 30 s
    assert len(manual) == 30.0 / 0.04
    assert bench.core.mode == "armed"  # never a failsafe
    limit = float(bench.core.params.lateral_max_rad)
    for k, m in manual[1:]:
        inp = inputs[k]
        assert m.x == int(
            math.copysign(math.floor(abs(inp.speed_mps) / 2.5 * 1000 + 0.5), inp.speed_mps)
        )
        want_y = math.radians(inp.lateral_deg) / limit * 1000
        want_y = max(-1000, min(1000, math.copysign(math.floor(abs(want_y) + 0.5), want_y)))
        assert m.y == want_y
        assert bool(m.buttons & dialect.SB_MANUAL_BUTTON_ENABLE) == inp.enable


def _drop_first(kind: str) -> Filter:
    state = {"dropped": 0}

    def f(frames: list, t: float) -> list:
        out = []
        for m in frames:
            if m.get_type() == kind and state["dropped"] == 0:
                state["dropped"] = 1
                continue
            out.append(m)
        return out

    return f


def test_a_lost_arm_command_is_sent_again_with_the_confirmation_counted():
    sent = MavCodec(1, 1)
    bench = Bench(up_filter=_drop_first("COMMAND_LONG"))
    # the session's bytes, before the filter, for what it sent
    log: list[tuple[float, object]] = []
    tick = bench.session.tick

    def spy(t: float, inp: OperatorInput) -> bytes:
        data = tick(t, inp)
        log.extend((t, m) for m in sent.feed(data))
        return data

    bench.session.tick = spy  # type: ignore[method-assign]
    _arm_at(bench, 1.5)
    bench.run_until(3.0, _hold())
    cmds = [(t, m) for t, m in log if m.get_type() == "COMMAND_LONG"]
    # the arm, lost, then repeated 0.5 s later with confirmation 1, and nothing else
    assert [(m.param1, m.confirmation) for _, m in cmds] == [(1.0, 0), (1.0, 1)]
    assert cmds[1][0] - cmds[0][0] == _approx(0.5)
    assert bench.core.mode == "armed"
    assert bench.texts().count("arm accepted by the rover") == 1


def test_a_lost_ack_makes_the_command_go_again_and_the_second_ack_is_taken():
    bench = Bench(down_filter=_drop_first("COMMAND_ACK"))
    _arm_at(bench, 1.5)
    bench.run_until(3.5, _hold())
    cmds = bench.sent("COMMAND_LONG")
    assert [(m.param1, m.confirmation) for _, m in cmds] == [(1.0, 0), (1.0, 1)]
    assert (cmds[1][0] - cmds[0][0]) * TICK == _approx(0.5)
    assert bench.core.mode == "armed"
    assert "arm accepted by the rover" in bench.texts()


def test_arm_times_out_after_five_tries_when_no_ack_comes():
    bench = Bench(
        down_filter=lambda frames, t: [m for m in frames if m.get_type() != "COMMAND_ACK"]
    )
    _arm_at(bench, 1.5)
    t0 = bench.now - TICK
    bench.run_until(6.0, _hold())
    cmds = bench.sent("COMMAND_LONG")
    assert [m.confirmation for _, m in cmds] == [0, 1, 2, 3, 4]
    timeouts = [e for e in bench.events if "timed out" in e.text]
    assert len(timeouts) == 1 and timeouts[0].level == "error"
    assert timeouts[0].t_s == _approx(t0 + 2.5)


def test_link_goes_lost_3_5_s_after_the_last_heartbeat_and_comes_back():
    cut = (5.0, 11.0)

    def down(frames: list, t: float) -> list:
        return [] if cut[0] <= t < cut[1] else frames

    bench = Bench(down_filter=down)
    _arm_at(bench, 1.5)
    bench.run_until(14.0, _hold(speed=0.2))
    last_hb = max(
        k * TICK for k, m in bench.downlink if m.get_type() == "HEARTBEAT" and k * TICK < cut[0]
    )
    lost = [e for e in bench.events if e.text.startswith("link lost")]
    assert len(lost) == 1 and lost[0].level == "error"
    assert LINK_LOST_S < lost[0].t_s - last_hb <= LINK_LOST_S + TICK + 1e-9
    degraded = [e for e in bench.events if e.text.startswith("link degraded")]
    assert degraded and last_hb < degraded[0].t_s < lost[0].t_s
    first_back = min(
        k * TICK for k, m in bench.downlink if m.get_type() == "HEARTBEAT" and k * TICK >= cut[1]
    )
    restored = [e for e in bench.events if e.text.startswith("link restored")]
    assert len(restored) == 1 and restored[0].t_s == _approx(first_back)
    assert bench.session.link_state == "connected"
    assert bench.core.mode == "armed"  # the uplink never stopped: no failsafe


def test_estop_is_a_controlled_stop_that_disarms_once_still_with_the_dead_man_released():
    bench = Bench()
    _arm_at(bench, 1.5)
    bench.run_until(3.0, _hold(speed=1.0, lateral_deg=5.0))
    assert bench.core.mode == "armed"
    k_stop = bench.k
    bench.step(OperatorInput(1.0, 5.0, enable=True, estop=True, source="test"))
    assert bench.core.mode == "failsafe"  # braking to still (this rover is at rest already)
    cmd = [m for k, m in bench.sent("COMMAND_LONG") if k == k_stop]
    assert len(cmd) == 1 and cmd[0].param1 == 0.0 and cmd[0].param2 == 0.0
    bench.run_until(5.0, _hold(speed=1.0, lateral_deg=5.0))
    assert bench.core.mode == "disarmed"  # still for still_time_s: motors off
    # the operator is told it is stopping as asked, not that the link failed
    assert any(t.startswith("rover braking to a stop as asked") for t in bench.texts())
    assert not any(t.startswith("rover FAILSAFE") for t in bench.texts())
    # while it braked, the stick said stop: the dead-man stayed released
    after = [m for k, m in bench.sent("MANUAL_CONTROL") if k > k_stop]
    assert after and all(not m.buttons & dialect.SB_MANUAL_BUTTON_ENABLE for m in after)
    assert "estop accepted by the rover" in bench.texts()
    # arming again clears the latch: the dead-man counts again
    bench.step(OperatorInput(1.0, 5.0, enable=True, arm=True, source="test"))
    bench.run_until(6.5, _hold(speed=1.0, lateral_deg=5.0))
    assert bench.core.mode == "armed"
    assert bench.sent("MANUAL_CONTROL")[-1][1].buttons & dialect.SB_MANUAL_BUTTON_ENABLE


def test_a_kill_whose_command_is_lost_releases_the_dead_man_until_the_retry_disarms():
    state = {"armed_seen": False, "dropped": False}

    def up(frames: list, t: float) -> list:
        out = []
        for m in frames:
            kill = m.get_type() == "COMMAND_LONG" and m.param2 == FORCE_DISARM
            if kill and not state["dropped"]:
                state["dropped"] = True
                continue
            out.append(m)
        return out

    bench = Bench(up_filter=up)
    _arm_at(bench, 1.5)
    bench.run_until(3.0, _hold(speed=1.0))
    k_stop = bench.k
    bench.step(OperatorInput(1.0, 0.0, enable=True, kill=True, source="test"))
    assert bench.core.mode == "armed"  # the forced disarm was lost on the way
    bench.run_until(3.45, _hold(speed=1.0))
    after = [m for k, m in bench.sent("MANUAL_CONTROL") if k >= k_stop]
    assert len(after) >= 10
    assert all(not m.buttons & dialect.SB_MANUAL_BUTTON_ENABLE for m in after)
    assert bench.core.mode == "armed"
    bench.run_until(3.55, _hold(speed=1.0))  # the retry, 0.5 s after the press
    assert bench.core.mode == "disarmed"
    retry = [m for k, m in bench.sent("COMMAND_LONG") if k > k_stop]
    assert [(m.param2, m.confirmation) for m in retry] == [(FORCE_DISARM, 1)]


def _failsafe_disarmed(down_filter: Filter | None = None) -> Bench:
    """A bench whose rover armed at 1.5 s, lost its uplink from 3.3 s to 5.5 s and disarmed
    itself: failsafe 0.5 s after the last command (FS_TIMEOUT_S), then disarmed after 0.5 s
    standing still (STILL_S); the 4 s rover heartbeat falls inside the failsafe. Run to 7 s."""
    cut = (3.3, 5.5)

    def up(frames: list, t: float) -> list:
        return [] if cut[0] <= t < cut[1] else frames

    bench = Bench(up_filter=up, down_filter=down_filter)
    _arm_at(bench, 1.5)
    bench.run_until(7.0, _hold())
    return bench


def _arm_press_after(bench: Bench, t_end: float) -> tuple[int, list, list]:
    """Press arm at the bench's next tick and run to ``t_end``: the press's tick index, the
    COMMAND_LONGs sent from the press on and the rover's COMMAND_ACKs delivered after it."""
    k_press = bench.k
    bench.step(OperatorInput(enable=True, arm=True, source="test"))
    bench.run_until(t_end, _hold())
    cmds = [m for k, m in bench.sent("COMMAND_LONG") if k >= k_press]
    acks = [m for k, m in bench.downlink if k >= k_press and m.get_type() == "COMMAND_ACK"]
    return k_press, cmds, acks


def test_a_failsafe_is_reported_and_the_rover_rearms_after_disarming_itself():
    bench = _failsafe_disarmed()
    fs = [e for e in bench.events if e.text.startswith("rover FAILSAFE")]
    assert len(fs) == 1 and fs[0].level == "error" and fs[0].t_s == _approx(4.0)
    assert [e.t_s for e in bench.events if e.text == "rover disarmed"] == [_approx(5.0)]
    assert bench.core.mode == "disarmed"  # failsafe, standstill, disarmed by the firmware
    assert bench.session.rover_armed is False and bench.session.rover_mode == "disarmed"
    _, cmds, acks = _arm_press_after(bench, 8.5)
    assert bench.core.mode == "armed"
    # exactly one COMMAND_LONG, the arm itself, answered ACCEPTED at once
    assert [(m.command, m.param1, m.param2, m.confirmation) for m in cmds] == [
        (dialect.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0)
    ]
    assert [(a.command, a.result) for a in acks] == [
        (dialect.MAV_CMD_COMPONENT_ARM_DISARM, dialect.MAV_RESULT_ACCEPTED)
    ]
    assert bench.texts().count("arm accepted by the rover") == 2  # the first arm, this one
    assert not [e for e in bench.events if "rejected" in e.text]
    assert bench.session.rover_armed is True and bench.session.rover_mode == "armed"


def test_after_a_failsafe_disarm_a_lost_ack_repeats_only_the_arm_and_the_repeat_is_accepted():
    dropped: list = []

    def down(frames: list, t: float) -> list:
        out = []
        for m in frames:
            # the first ACK after the re-arm press (t >= 7 s) is lost on the way down
            if m.get_type() == "COMMAND_ACK" and t >= 7.0 and not dropped:
                dropped.append(m)
                continue
            out.append(m)
        return out

    bench = _failsafe_disarmed(down_filter=down)
    assert bench.core.mode == "disarmed"
    k_press, cmds, acks = _arm_press_after(bench, 9.0)
    # the firmware armed on the first one; its ACK was lost, so the same arm went again
    assert [a.result for a in dropped] == [dialect.MAV_RESULT_ACCEPTED]
    assert [(m.param1, m.param2, m.confirmation) for m in cmds] == [(1.0, 0.0, 0), (1.0, 0.0, 1)]
    retry_k = [k for k, m in bench.sent("COMMAND_LONG") if k >= k_press]
    assert (retry_k[1] - retry_k[0]) * TICK == _approx(0.5)
    assert [a.result for a in acks] == [dialect.MAV_RESULT_ACCEPTED]
    assert bench.core.mode == "armed"
    assert bench.texts().count("arm accepted by the rover") == 2
    assert bench.session.status(bench.now).pending_command is None


def test_sequence_gaps_estimate_the_frame_loss_and_degrade_the_link():
    rng = np.random.default_rng(3)
    dropped: list[tuple[float, bool]] = []

    def lossy(p: float) -> Filter:
        def f(frames: list, t: float) -> list:
            out = []
            for m in frames:
                lose = m.get_type() != "HEARTBEAT" and rng.random() < p
                dropped.append((t, lose))
                if not lose:
                    out.append(m)
            return out

        return f

    bench = Bench(down_filter=lossy(0.3))
    bench.run_until(8.0, _hold())
    recent = [lose for t, lose in dropped if t > bench.now - TICK - LOSS_WINDOW_S]
    truth = sum(recent) / len(recent)
    status = bench.session.status(bench.now - TICK)
    assert status.loss_fraction == _approx(truth, 0.02)
    assert bench.session.link_state == "degraded"
    assert any("rover frames lost" in t for t in bench.texts())
    assert bench.session.link_quality_pct == _approx(100.0 * (1.0 - truth), 2.0)
    summary = bench.session.summary()
    assert summary["frames_missing"] == sum(lose for _, lose in dropped)

    bench2 = Bench(down_filter=lossy(0.05))
    bench2.run_until(8.0, _hold())
    assert bench2.session.link_state == "connected"
    assert bench2.session.status(bench2.now - TICK).loss_fraction < 0.1


def test_manual_control_keeps_25hz_on_average_when_ticked_with_jitter():
    session = GcsSession()
    session.on_message(_rover_heartbeat(armed=True), 0.0)
    codec = MavCodec(1, 1)
    rng = np.random.default_rng(1)
    t, t_last, times = 0.0, 0.0, []
    while t < 20.0:
        t_last = t
        for m in codec.feed(session.tick(t, None)):
            if m.get_type() == "MANUAL_CONTROL":
                times.append(t)
                assert not m.buttons & dialect.SB_MANUAL_BUTTON_ENABLE  # no input: released
        t += float(rng.uniform(0.001, 0.012))
        if int(t) != int(t_last):  # the rover's 1 Hz heartbeat keeps it armed
            session.on_message(_rover_heartbeat(armed=True), t)
    # phase-locked to the first frame: frame k goes at the first tick at or after slot k, so
    # it is late by less than one tick step and the rate does not drift
    slots = times[0] + 0.04 * np.arange(len(times))
    late = np.asarray(times) - slots
    assert late.min() >= -1e-9 and late.max() < 0.012
    assert len(times) == math.floor((t_last - times[0]) / 0.04 + 1e-9) + 1


def test_radio_status_from_the_ground_radio_is_kept_and_not_counted_as_rover_frames():
    session = GcsSession()
    radio = MavCodec(51, 68)  # a SiK-style ground radio's own ids
    msg = radio.feed(radio.encode(dialect.MAVLink_radio_status_message(180, 170, 90, 20, 25, 3, 0)))
    session.on_message(msg[0], 1.0)
    status = session.status(1.0)
    assert (status.rssi, status.remrssi) == (180, 170)
    assert status.frames_received == 0 and status.link_state == "lost"


def test_simultaneous_presses_count_kill_then_estop_first_and_none_before_arming_sends_no_manual():
    session = GcsSession()
    codec = MavCodec(1, 1)
    press = OperatorInput(arm=True, disarm=True, estop=True, kill=True)
    sent = codec.feed(session.tick(0.0, press))
    cmds = [m for m in sent if m.get_type() == "COMMAND_LONG"]
    assert len(cmds) == 1 and cmds[0].param2 == FORCE_DISARM  # the kill wins
    assert not any(m.get_type() == "MANUAL_CONTROL" for m in sent)
    sent = codec.feed(GcsSession().tick(0.0, OperatorInput(arm=True, disarm=True, estop=True)))
    cmds = [m for m in sent if m.get_type() == "COMMAND_LONG"]
    assert len(cmds) == 1 and cmds[0].param1 == 0.0 and cmds[0].param2 == 0.0  # the e-stop


def _rover_heartbeat(armed: bool):
    codec = MavCodec(1, 1)
    flags = dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    flags |= dialect.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    hb = dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER, dialect.MAV_AUTOPILOT_GENERIC, flags,
        dialect.SB_FIRMWARE_MODE_ARMED if armed else dialect.SB_FIRMWARE_MODE_DISARMED, 4, 3,
    )  # fmt: skip
    return codec.feed(codec.encode(hb))[0]


class SessionLink:
    """A GroundLink (sim.sil) that is the ground station: ScriptInput -> GcsSession."""

    def __init__(self, script: ScriptInput, lateral_limit_rad: float) -> None:
        self.script = script
        self.session = GcsSession(lateral_limit_rad=lateral_limit_rad)
        self.events: list = []

    def to_rover(self, now: float) -> bytes:
        out = self.session.tick(now, self.script.poll(now))
        self.events += self.session.drain_events()
        return out

    def from_rover(self, data: bytes, now: float) -> None:
        self.session.feed(data, now)

    def summary(self) -> dict:
        return {}


def test_a_scripted_operator_drives_the_twin_through_the_session(tmp_path):
    path = tmp_path / "go.toml"
    path.write_text(
        "reference = [[0.0, 0.0, 0.0], [1.5, 0.5, 0.0]]\nenable = [[1.2, 10.0]]\narm = [1.1]\n"
    )
    sc = load_scenario("speed_step_1mps")
    twin = closed_loop_twin(sc)
    link = SessionLink(ScriptInput(path), lateral_limit_rad=0.45)
    pilot = ClosedLoopPilot(sc, twin, ground=link)
    link.session.lateral_limit_rad = float(pilot.core.params.lateral_max_rad)
    x0 = float(twin.truth().pos[0])
    while twin.now < 6.0 - 1e-9:
        twin.tick(pilot.setpoint_for_tick(twin))
    assert pilot.core.mode == "armed"
    assert "arm accepted by the rover" in [e.text for e in link.events]
    speed = float(pilot.core.estimates[0])
    assert speed == _approx(0.5, 0.1)
    # 4.5 s at up to 0.5 m/s after the step: it went forward, not further than that allows
    assert 0.5 < float(twin.truth().pos[0]) - x0 < 0.5 * 4.5
