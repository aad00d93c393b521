"""Hardware in the loop over CAN: the frame set's Python side against the golden vectors the C
side is tested on too (tests/data/hil_can_vectors.txt, written from the spec), the bus load in
closed form, the CLI's bad-input lines, and end to end: the plant here, the host-built firmware
(firmware/build/host/rover_hil) in its own process behind an slcan line on a pty, at real
time: the speed step meets the targets within 10 %, and a late and a lost frame are detected,
counted and make the board fail safe."""

from __future__ import annotations

import math
import os
import select
import subprocess
import threading
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import hil_frames as hf
from sim.hil_plant import FaultPlan, HilError, HilPlant, parse_fault, run_hil
from sim.runner import run_scenario
from sim.scenario import load_scenario
from spherebench.cli import build_parser, main
from spherebench.commands.hil import parse_can_opts, parse_can_spec

REPO = Path(__file__).resolve().parent.parent
VECTORS = REPO / "tests" / "data" / "hil_can_vectors.txt"
ROVER_HIL = REPO / "firmware" / "build" / "host" / "rover_hil"
PLANT_TIMEOUT_MS = 250  # the board's plant timeout in these runs (a shared, noisy machine)


def _vectors() -> dict[str, list[list[str]]]:
    out: dict[str, list[list[str]]] = {}
    for line in VECTORS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            kind, *rest = line.split()
            out.setdefault(kind, []).append(rest)
    return out


V = _vectors()


def _sample(row: list[str]) -> hf.Sample:
    v = [int(x) for x in row[1:]]
    return hf.Sample(v[0], v[1], tuple(v[2:14]), (v[14], v[15]), (v[16], v[17]), bool(v[18]))


# ---- the frame set against the golden vectors ----------------------------------------------


@pytest.mark.parametrize("row", V["sample"], ids=[r[0] for r in V["sample"]])
def test_sample_packs_to_the_golden_frames_and_back(row):
    want = [(int(r[1], 16), bytes.fromhex(r[2])) for r in V["frame"] if r[0] == row[0]]
    assert len(want) == 7
    s = _sample(row)
    assert hf.pack_sample(s) == want
    assert hf.unpack_sample(reversed(want)) == s


@pytest.mark.parametrize("row", V["setpoint"], ids=[r[0] for r in V["setpoint"]])
def test_setpoint_packs_to_the_golden_bytes_and_decodes_to_milliamps(row):
    i1, i2 = float(row[1]), float(row[2])
    seq, mode, flags = (int(x) for x in row[3:6])
    fid, data = hf.pack_setpoint(i1, i2, seq, mode, flags)
    assert (fid, data) == (hf.ID_SETPOINT, bytes.fromhex(row[6]))
    sp = hf.unpack_setpoint(data)
    clamp = lambda a: max(-32.768, min(32.767, a))  # noqa: E731
    assert sp.current_a == pytest.approx((clamp(i1), clamp(i2)), abs=0.0005 + 1e-9)
    assert (sp.seq, sp.mode, sp.flags) == (seq, mode, flags)
    assert sp.plant_lost == bool(flags & hf.FLAG_PLANT_LOST)


def test_status_frames_decode_to_the_counters_saturated_to_their_fields():
    (row,) = V["status"]
    v = [int(x) for x in row[1:10]]
    a = hf.unpack_status(hf.ID_STATUS_A, bytes.fromhex(row[10]))
    b = hf.unpack_status(hf.ID_STATUS_B, bytes.fromhex(row[11]))
    assert a == {
        "ticks_missed": v[0],
        "frames_late": min(v[1], 0xFFFF),
        "frames_lost": v[2],
        "plant_lost_events": v[3],
        "overruns": min(v[4], 0xFF),
    }
    assert b == {"sets_ok": v[5], "frames_bad": v[6], "mode": v[7], "flags": v[8]}


def test_python_can_slcan_writes_the_lines_the_board_parses(tmp_path):
    master, slave = os.openpty()
    try:
        bus = can.Bus(interface="slcan", channel=os.ttyname(slave), sleep_after_open=0)
        try:
            for name, fid, payload, line in V["slcan"]:
                data = b"" if payload == "-" else bytes.fromhex(payload)
                bus.send(can.Message(arbitration_id=int(fid, 16), data=data, is_extended_id=False))
                got = b""
                while not got.endswith(line.encode() + b"\r"):
                    assert select.select([master], [], [], 2.0)[0], name
                    got += os.read(master, 256)
        finally:
            bus.shutdown()
    finally:
        os.close(master)
        os.close(slave)


i16 = st.integers(-32768, 32767)


@given(
    seq=st.integers(0, 255),
    t_us=st.integers(0, 2**32 - 1),
    imu=st.lists(i16, min_size=12, max_size=12),
    enc=st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1)),
    adc=st.tuples(st.integers(0, 1023), st.integers(0, 1023)),
    fresh=st.booleans(),
)
def test_any_sample_round_trips_through_its_frames(seq, t_us, imu, enc, adc, fresh):
    s = hf.Sample(seq, t_us, tuple(imu), enc, adc, fresh)
    frames = hf.pack_sample(s)
    assert [f for f, _ in frames] == list(hf.SAMPLE_IDS)
    assert all(len(d) == 8 and d[hf.SEQ_BYTE] == seq for _, d in frames)
    assert hf.unpack_sample(frames) == s


def test_frames_of_two_seqs_or_a_missing_one_are_not_a_sample():
    a = hf.pack_sample(_sample(V["sample"][0]))
    b = hf.pack_sample(replace(_sample(V["sample"][0]), seq=8))
    with pytest.raises(hf.HilFrameError, match="different seqs"):
        hf.unpack_sample(a[:3] + b[3:])
    with pytest.raises(hf.HilFrameError, match="missing: 0x107"):
        hf.unpack_sample(a[:6])


def test_tunnel_cuts_mavlink_bytes_into_ordered_8_byte_frames():
    data = bytes(range(21))
    frames = hf.tunnel_frames(data, hf.ID_MAVLINK_DOWN)
    assert [len(d) for _, d in frames] == [8, 8, 5]
    assert b"".join(d for _, d in frames) == data
    assert {f for f, _ in frames} == {hf.ID_MAVLINK_DOWN}


def test_frame_bits_and_bus_load_match_the_can_2_0a_closed_form():
    # 8 data bytes: 111 bits with interframe space; the 98 stuffed bits need at most 24 more
    assert hf.frame_bits(8, worst_case=False) == 111
    assert hf.frame_bits(8) == 135
    assert hf.frame_bits(0) == 47 + 8
    # 700 sample + 100 setpoint + 20 status frames/s, 1 kB/s up and 3.2 kB/s down tunnelled
    streams = hf.nominal_streams(0.01, 1000.0, 3200.0)
    frames = 700 + 100 + 20 + 125 + 400
    assert hf.bus_load(streams, 500_000) == pytest.approx(frames * 135 / 500_000)
    assert hf.bus_load(streams, 500_000) < 0.5  # margin at 500 kbit/s (8 MHz MCP2515 crystal)


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("slcan", "expected INTERFACE:CHANNEL"),
        (":vcan0", "expected INTERFACE:CHANNEL"),
        ("socketcan:", "expected INTERFACE:CHANNEL"),
        ("canbus:can0", "unknown python-can interface 'canbus'"),
    ],
)
def test_a_bad_can_spec_is_one_line_naming_the_form(text, match):
    with pytest.raises(HilError, match=match):
        parse_can_spec(text)


def test_can_spec_keeps_colons_of_the_channel_and_options_are_typed():
    assert parse_can_spec("socketcand:10.0.0.2:29536") == ("socketcand", "10.0.0.2:29536")
    assert parse_can_opts(["sleep_after_open=0", "timeout=0.01", "rtscts=false", "x=ab"]) == {
        "sleep_after_open": 0,
        "timeout": 0.01,
        "rtscts": False,
        "x": "ab",
    }
    with pytest.raises(HilError, match="KEY=VALUE"):
        parse_can_opts(["sleep_after_open"])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("drop:3", "expected drop:T0:T1"),
        ("burst:1:2", "expected drop:T0:T1"),
        ("drop:2:1", "must end after it starts"),
        ("late:1:0", "delay must be > 0"),
        ("late:x:1", "expected drop:T0:T1"),
    ],
)
def test_a_bad_fault_is_one_line(text, match):
    with pytest.raises(HilError, match=match):
        parse_fault(text)


def test_open_loop_or_retuned_scenarios_are_refused_before_anything_moves():
    with pytest.raises(HilError, match='needs \\[drive\\] mode = "closed-loop"'):
        HilPlant(load_scenario("thesis_test1_straight"))
    sc = load_scenario("speed_step_1mps")
    sc = replace(sc, firmware=replace(sc.firmware, params=(("current_limit_a", 3.0),)))
    with pytest.raises(HilError, match="the board runs its own parameters"):
        HilPlant(sc)


@pytest.mark.parametrize(
    "argv",
    [
        ["hil", "--can", "nope"],
        ["hil", "--can", "slcan:/dev/no-such-adapter", "--can-opt", "sleep_after_open=0"],
        ["hil", "--can", "virtual:x", "--scenario", "no_such_scenario"],
        ["hil", "--can", "virtual:x", "--fault", "drop:5:4"],
    ],
)
def test_cli_bad_input_exits_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spherebench: error:")


def test_cli_with_no_board_on_the_bus_says_so_and_exits_1(capsys):
    rc = main(["hil", "--can", "virtual:hil-silent-test", "--duration", "0.3", "--json"])
    assert rc == 1
    out = capsys.readouterr()
    assert "the board never answered on virtual:hil-silent-test" in out.err
    assert '"setpoint": 0' in out.out


# ---- end to end: the real firmware in its own process behind an slcan pty ------------------


class Board:
    """firmware/build/host/rover_hil in a child process, its slcan line on a pty."""

    def __init__(self) -> None:
        if not ROVER_HIL.exists():
            pytest.fail(f"{ROVER_HIL} is not built: run `make setup`")
        self.proc = subprocess.Popen(
            [str(ROVER_HIL), "--pty", "--watch-stdin", "--plant-timeout-ms", str(PLANT_TIMEOUT_MS)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        kind, self.tty = self.proc.stdout.readline().split()  # type: ignore[union-attr]
        assert kind == "pty"

    def bus(self) -> can.BusABC:
        return can.Bus(interface="slcan", channel=self.tty, sleep_after_open=0, bitrate=500_000)

    def close(self) -> str:
        self.proc.stdin.close()  # type: ignore[union-attr]
        out = self.proc.stdout.read()  # type: ignore[union-attr]
        self.proc.wait(timeout=5)
        return out


def _fly(scenario_name: str, duration: float, faults: FaultPlan | None = None) -> dict:
    board = Board()
    try:
        bus = board.bus()
        try:
            sc = load_scenario(scenario_name)
            s = run_hil(bus, sc, threading.Event(), duration, faults or FaultPlan())
        finally:
            bus.shutdown()
    finally:
        board.close()
    # HIL is real time: a plant that fell behind by more than the pacer tolerates (and so,
    # beyond the board's plant timeout) has not run the experiment this test judges
    assert s["resyncs"] == 0, f"plant {s['max_lag_s']:.2f} s behind real time at {s['resync_at_s']}"
    return s


def test_speed_step_over_can_meets_the_targets_within_10_percent():
    s = _fly("speed_step_1mps", 12.0)
    # nothing was lost on the way, and the board saw every sample the plant sent
    b, c = s["board"], s["can"]
    assert b["ticks_missed"] == b["frames_lost"] == b["frames_late"] == b["frames_bad"] == 0
    assert b["plant_lost_events"] == 0
    assert c["frames_tx"]["sample"] == 7 * round(12.0 / 0.01)
    assert c["frames_rx"]["setpoint"] >= round(11.9 / 0.01)
    assert [e["mode"] for e in s["modes"]] == ["calibrating", "disarmed", "armed"]
    assert s["link"]["frames_down"]["HEARTBEAT"] >= 11  # the board's MAVLink over the tunnel
    m = s["metrics"]
    assert m["rise_time_s"] <= 2.0 * 1.1
    assert m["settling_time_s"] <= 4.0 * 1.1
    assert m["overshoot_pct"] <= 3.0 * 1.1
    assert m["pendulum_swing_deg"] <= 2.0 * 1.1
    # the same core in the loop without CAN (lockstep SIL, same seed) lands close by
    sil = run_scenario(load_scenario("speed_step_1mps")).summary["metrics"]
    assert m["rise_time_s"] == pytest.approx(sil["rise_time_s"], rel=0.1)


def test_late_and_lost_frames_are_counted_and_the_board_fails_safe():
    faults = FaultPlan(drop=((3.0, 3.8),), late=((2.5, 0.025),))
    s = _fly("speed_step_1mps", 4.8, faults)
    b, c, tr = s["board"], s["can"], s["trace"]
    assert c["frames_delayed_by_fault"] == 1
    assert c["samples_dropped_by_fault"] == pytest.approx(round(0.8 / 0.01), abs=1)
    # the delayed frame's set closed without it (one tick missed, one frame lost), and the
    # frame itself arrived late and was dropped
    assert b["frames_late"] == 1
    assert b["ticks_missed"] == 1
    assert b["frames_lost"] == 1
    # the silent plant was declared lost once, after the drop began: motors off
    assert b["plant_lost_events"] == 1
    lost = [e for e in s["plant_lost"] if e["lost"]]
    assert len(lost) == 1 and lost[0]["t"] >= 3.0
    back = [e["t"] for e in s["plant_lost"] if not e["lost"]]
    flagged = (tr["t"] > lost[0]["t"] + 0.011) & (tr["t"] < (back[0] if back else math.inf))
    assert flagged.any()
    assert np.all(tr["motor1_setpoint_a"][flagged] == 0.0)
    assert np.all(tr["motor2_setpoint_a"][flagged] == 0.0)
    # it was driving before, and is disarmed after: the MANUAL_CONTROL stream does not re-arm it
    before = (tr["t"] > 2.6) & (tr["t"] < 3.0)
    assert np.abs(tr["motor1_setpoint_a"][before]).max() > 0.0
    assert s["modes"][-1]["mode"] == "disarmed" and s["modes"][-1]["t"] >= 3.0
    assert b["mode"] == 1
    after = tr["t"] > 3.9
    assert np.all(tr["motor1_setpoint_a"][after] == 0.0)


def test_lateral_step_over_can_meets_the_targets_within_10_percent():
    s = _fly("lateral_step_10deg", 6.0)
    assert s["board"]["ticks_missed"] == s["board"]["plant_lost_events"] == 0
    lat = s["metrics"]["lateral_step"]
    assert lat["settling_time_s"] <= 3.0 * 1.1
    assert lat["overshoot_pct"] <= 5.0 * 1.1
    assert lat["roll_rate_rms_deg_s"] <= 0.5 * 1.1
    tail = s["trace"]["t"] > 5.0
    assert np.abs(s["trace"]["speed"][tail]).max() < 0.02  # a lateral step alone does not drive


def test_a_board_that_goes_away_mid_run_is_one_line_and_exit_1(capsys):
    build_parser()  # every subcommand's imports done before the clock starts
    board = Board()
    killer = threading.Timer(1.5, board.proc.kill)
    killer.start()
    try:
        rc = main(
            ["hil", "--can", f"slcan:{board.tty}", "--can-opt", "sleep_after_open=0",
             "--duration", "5"]
        )  # fmt: skip
    finally:
        killer.cancel()
        board.proc.kill()
        board.proc.wait(timeout=5)
    assert rc == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spherebench: hil failed: CAN ")
