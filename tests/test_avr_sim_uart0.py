"""The flashable AVR firmware in simavr behind the real bridge.

`make -C firmware` builds the flight program with its radio on UART0 (rover_core_uart0.elf,
the same main loop, core and link as the flight build) and the libsimavr harness
(firmware/build/host/simavr_pty) that runs it at 16 MHz, paced to the wall clock, with UART0 on
a pty. The bridge opens that pty as ``serial-raw:PORT`` and routes it over loopback Zenoh to a
ground station client that flies it like QGroundControl (HEARTBEAT at 1 Hz, MANUAL_CONTROL at
25 Hz with the dead-man held). Rates are measured in the rover's own time (the frames'
time_boot_ms), so a slow host that makes the simulator slip changes nothing but the waiting.
"""

from __future__ import annotations

import subprocess
import threading
import time
from itertools import pairwise
from pathlib import Path

import pytest

from bridge.core import Bridge
from bus.session import free_loopback_ports as free_ports
from firmware_tools import simavr_pty
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.telemetry import DEFAULT_STREAMS, DOWN

from .avr_sim import make_firmware
from .zenoh_helpers import Gcs, ep, peer, wait_for

pytestmark = pytest.mark.avr

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
ROVER = "avr1"
WAIT_S = 30.0  # generous: waits end as soon as the event is seen; no timing is asserted


class Operator:
    """A ground station's steady uplink from its own thread: HEARTBEAT at 1 Hz and
    MANUAL_CONTROL at 25 Hz (standing still, dead-man held), plus whatever ``queue`` adds, all
    encoded here (one sequence counter)."""

    def __init__(self, gcs: Gcs) -> None:
        self.gcs = gcs
        self.codec = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.lock = threading.Lock()
        self.extra: list = []
        self.stop_ev = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def queue(self, *msgs) -> None:
        with self.lock:
            self.extra += msgs

    def _run(self) -> None:
        next_hb = 0.0
        while not self.stop_ev.wait(0.04):
            msgs = []
            if time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 1.0
                msgs.append(self.gcs.heartbeat())
            msgs.append(
                dialect.MAVLink_manual_control_message(
                    1, 0, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE
                )
            )
            with self.lock:
                msgs += self.extra
                self.extra.clear()
            self.gcs.pub.put(b"".join(self.codec.encode(m) for m in msgs))


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    """simavr (UART0 pty) <- bridge (serial-raw endpoint, listens) <- ground station."""
    make_firmware("build/avr/rover_core_uart0.elf", "build/host/simavr_pty")
    link = tmp_path_factory.mktemp("avr") / "ttyAVR"
    sim = simavr_pty.SimavrPty(speed=1.0, stats_period_s=0.25, link=link).start()
    (port,) = free_ports(1)
    bs = peer(listen=(ep(port),))
    gs = peer(connect=(ep(port),))
    bridge = Bridge(bs, ROVER, f"serial-raw:{sim.pty}@115200")
    bridge.start()
    gcs = Gcs(gs, ROVER)
    op = Operator(gcs)
    op.thread.start()
    try:
        yield sim, bridge, gcs, op
    finally:
        op.stop_ev.set()
        op.thread.join(timeout=2.0)
        gcs.close()
        bridge.stop()
        gs.close()
        bs.close()
        sim.stop()


def _rover_msgs(gcs: Gcs, name: str, since_index: int = 0) -> list:
    with gcs.lock:
        return [
            m for _, m in gcs.rx[since_index:] if m.get_type() == name and m.get_srcSystem() == 1
        ]


def _arm(gcs: Gcs, op: Operator) -> int:
    """Arm until COMMAND_ACK ACCEPTED; the index in gcs.rx where the first ACCEPTED ack is."""
    n0 = len(gcs.rx)
    end = time.monotonic() + WAIT_S
    while time.monotonic() < end:
        op.queue(gcs.arm_msg())
        if wait_for(lambda: gcs.acks(since_index=n0, accepted=True), 0.3):
            break
    with gcs.lock:
        for i, (_, m) in enumerate(gcs.rx[n0:], n0):
            if m.get_type() == "COMMAND_ACK" and m.result == dialect.MAV_RESULT_ACCEPTED:
                return i
    raise AssertionError("no COMMAND_ACK ACCEPTED from the AVR firmware")


def test_the_avr_firmware_on_the_pty_answers_with_its_heartbeat_through_the_bridge(field):
    sim, _, gcs, _ = field
    hb = wait_for(lambda: _rover_msgs(gcs, "HEARTBEAT"), WAIT_S)
    assert hb, "no HEARTBEAT from system 1 through bridge + serial-raw + simavr"
    assert hb[0].type == dialect.MAV_TYPE_GROUND_ROVER
    assert hb[0].get_srcComponent() == dialect.MAV_COMP_ID_AUTOPILOT1
    hit = gcs.wait_status(lambda s: s["peer_alive"], WAIT_S)
    assert hit is not None
    st = hit[1]["endpoint_status"]
    assert st["kind"] == "serial-raw" and st["serial_line"]["bad_crc"] == 0
    assert sim.info["tick_stats"], "the harness found no rc_loop_stats in the ELF"


def test_the_firmware_reads_the_simulated_board_through_its_own_drivers(field):
    """simavr_pty's board: two still MPU-6050s on the TWI bus (the firmware's drv_mpu6050 over
    drv_twi_avr), 3.509 V on ADC0 and 2.553 V on ADC1 (drv_adc_avr), encoders that never
    move (drv_quad_avr)."""
    _, _, gcs, _ = field
    pend = wait_for(lambda: _rover_msgs(gcs, "SB_IMU_PENDULUM"), WAIT_S)
    diff = wait_for(lambda: _rover_msgs(gcs, "SB_IMU_DIFFERENTIAL"), WAIT_S)
    assert pend and diff
    raw = ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro")
    assert tuple(getattr(pend[-1], k) for k in raw) == (95, -40, 8150, -21, 14, 6)
    assert tuple(getattr(diff[-1], k) for k in raw) == (-60, 25, 8230, 12, -33, 9)
    motors = wait_for(lambda: _rover_msgs(gcs, "SB_MOTORS"), WAIT_S)
    lsb_mv = 5000.0 / 1024 * 8  # one ADC code at the pack, through the 1:8 divider
    assert abs(motors[-1].pack_voltage - 8 * 3509) <= 2 * lsb_mv
    # ACS712-30A: 66 mV/A about 2.5 V
    assert abs(motors[-1].pack_current / 100 - (2.553 - 2.5) / 0.066) <= 2 * 5.0 / 1024 / 0.066
    enc = wait_for(lambda: _rover_msgs(gcs, "SB_ENCODERS"), WAIT_S)
    assert (enc[-1].motor1, enc[-1].motor2) == (0, 0)


def test_arming_is_acknowledged_after_calibration_and_the_heartbeat_then_says_armed(field):
    _, _, gcs, op = field
    i = _arm(gcs, op)
    with gcs.lock:
        before = [m for _, m in gcs.rx[:i] if m.get_type() == "COMMAND_ACK"]
    # refused only while calibrating, never for another reason
    assert all(m.result == dialect.MAV_RESULT_TEMPORARILY_REJECTED for m in before)
    armed = wait_for(
        lambda: [
            m
            for m in _rover_msgs(gcs, "HEARTBEAT", since_index=i)
            if m.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED
        ],
        WAIT_S,
    )
    assert armed, "no HEARTBEAT saying armed after the accepted arm command"
    assert armed[0].custom_mode == dialect.SB_FIRMWARE_MODE_ARMED
    motors = wait_for(lambda: _rover_msgs(gcs, "SB_MOTORS", since_index=i), WAIT_S)
    assert motors and motors[-1].mode == dialect.SB_FIRMWARE_MODE_ARMED


def test_telemetry_streams_at_its_documented_rates_in_rover_time(field):
    _, _, gcs, _ = field
    timed = {
        s.name: s.rate_hz
        for s in DEFAULT_STREAMS
        if s.direction == DOWN and (s.name.startswith("SB_") or s.name == "ATTITUDE")
    }
    assert len(timed) == 7  # six SB_* streams and ATTITUDE, each with time_boot_ms
    n0 = len(gcs.rx)
    first = wait_for(lambda: _rover_msgs(gcs, "SB_ENCODERS", since_index=n0), WAIT_S)
    assert first
    t_from = first[0].time_boot_ms + 100  # ms of rover time
    window_ms = 3000
    t_to = t_from + window_ms
    # every stream's frames up to t_to are in once a frame 200 ms later arrived (in order)
    assert wait_for(
        lambda: any(m.time_boot_ms > t_to + 200 for m in _rover_msgs(gcs, "SB_ENCODERS", n0)),
        WAIT_S,
    )
    with gcs.lock:
        seqs = [m.get_seq() for _, m in gcs.rx[n0:] if m.get_srcSystem() == 1]
    lost = sum((b - a - 1) % 256 for a, b in pairwise(seqs))
    assert lost == 0, f"{lost} rover frames lost on the way (MAVLink sequence gaps)"
    for name, rate in timed.items():
        ts = [m.time_boot_ms for m in _rover_msgs(gcs, name, n0)]
        n = sum(t_from <= t < t_to for t in ts)
        expected = rate * window_ms / 1000.0
        assert abs(n - expected) <= max(1.0, 0.05 * expected), (name, n, expected)


def test_an_uplink_burst_far_beyond_the_uart_fifo_arrives_without_a_bad_frame(field):
    sim, bridge, gcs, op = field
    wait_for(lambda: _rover_msgs(gcs, "SYS_STATUS"), WAIT_S)
    errors_before = _rover_msgs(gcs, "SYS_STATUS")[-1].errors_comm
    burst = [
        dialect.MAVLink_manual_control_message(1, 0, 0, 0, 0, dialect.SB_MANUAL_BUTTON_ENABLE)
        for _ in range(100)
    ]
    burst_bytes = len(MavCodec().encode(burst[0])) * len(burst)
    assert burst_bytes > 30 * 64  # simavr's UART FIFO holds 64 bytes
    out0 = bridge.endpoint.status()["bytes_out"]
    op.queue(*burst)
    # the endpoint wrote the burst to the pty (and the operator's frames around it) ...
    sent = wait_for(
        lambda: (n := bridge.endpoint.status()["bytes_out"]) >= out0 + burst_bytes and n, WAIT_S
    )
    assert sent
    # ... and the harness fed all of it into the UART, holding bytes while its FIFO was full
    st = wait_for(lambda: (s := sim.latest()) and s["uart"]["rx_bytes"] >= sent and s, WAIT_S)
    assert st is not None and st["uart"]["rx_dropped"] == 0
    n1 = len(gcs.rx)
    later = wait_for(lambda: len(_rover_msgs(gcs, "SYS_STATUS", n1)) >= 2 or None, WAIT_S)
    assert later, "no SYS_STATUS after the burst"
    assert _rover_msgs(gcs, "SYS_STATUS", n1)[-1].errors_comm == errors_before, "bad frames"


def test_the_tick_cost_is_counted_in_cycles_against_the_period_by_the_firmware(field):
    sim, _, gcs, op = field
    _arm(gcs, op)
    st = sim.wait(
        lambda s: bool(s.get("by_mode")) and s["by_mode"].get("armed", {}).get("n", 0) > 50, WAIT_S
    )
    assert st is not None, "no armed ticks in the firmware's own statistics"
    cost = simavr_pty.tick_cost(st)
    assert cost["period_cycles"] == 160_000  # 10 ms at 16 MHz
    # the tick timer (Timer4) against simavr's cycle count: one tick per 10 ms of AVR time
    later = sim.wait(lambda s: s["sim_s"] >= st["sim_s"] + 1.0 and bool(s.get("by_mode")), WAIT_S)
    assert later is not None
    ticks = simavr_pty.tick_cost(later)["ticks"] - cost["ticks"]
    assert abs(ticks - 100 * (later["sim_s"] - st["sim_s"])) <= 1.0
    armed = cost["by_mode"]["armed"]["cycles"]
    assert 0 < armed["min"] <= armed["mean"] <= armed["max"] < cost["period_cycles"]
    assert cost["overruns"] == 0


def test_the_harness_refuses_a_missing_firmware_or_a_bad_option_in_one_line(tmp_path):
    subprocess.run(
        ["make", "--no-print-directory", "-C", str(FIRMWARE), "build/host/simavr_pty"],
        capture_output=True, check=True, timeout=120,
    )  # fmt: skip
    harness = str(simavr_pty.HARNESS)
    for args, needle in (
        ([str(tmp_path / "nope.elf")], "make -C firmware avr-sim"),
        (["-s", "-1", str(simavr_pty.ELF)], "bad -s"),
        (["-q", str(simavr_pty.ELF)], "unknown option"),
    ):
        r = subprocess.run([harness, *args], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, (args, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)
        assert "SIMAVR_PTY" not in r.stdout


def test_tick_cost_summarises_the_firmwares_counts_against_the_period():
    stats = {
        "sim_s": 2.0, "wall_s": 2.1, "realtime_factor": 0.952, "slips": 1,
        "uart": {"rx_bytes": 0, "rx_dropped": 0, "tx_bytes": 10, "tx_dropped": 0},
        "period_cycles": 160_000, "overruns": 0,
        "by_mode": {
            "calibrating": {"n": 4, "min": 10, "max": 40, "sum": 100},
            "armed": {"n": 1, "min": 80_000, "max": 80_000, "sum": 80_000},
        },
    }  # fmt: skip
    cost = simavr_pty.tick_cost(stats)
    assert cost["ticks"] == 5
    assert cost["by_mode"]["calibrating"]["cycles"] == {"min": 10, "mean": 25.0, "max": 40}
    assert cost["by_mode"]["armed"]["pct_of_period"]["mean"] == 50.0
    assert cost["by_mode"]["armed"]["ms"]["max"] == 5.0  # 80 000 cycles at 16 MHz
    assert cost["all"]["cycles"] == {"min": 10, "mean": 80_100 / 5, "max": 80_000}
    with pytest.raises(ValueError, match="rc_loop_stats"):
        simavr_pty.tick_cost({**stats, "by_mode": None})
