"""The HIL CAN frame set has one written definition, protocol/hil_can.dbc, and both sides are
checked against it: cantools' encoding of random signal values is protocol.hil_frames' packing
byte for byte (and its decoding the same values back), the golden vectors the C codec is tested
on (tests/data/hil_can_vectors.txt, firmware/tests/test_hil_can.c) decode to their values, and
the ids, the sample set, the seq byte, the version and the flag bits of
firmware/include/rover_hil_can.h are the DBC's."""

from __future__ import annotations

from pathlib import Path

import cantools
import numpy as np
import pytest

from firmware_tools.c_defines import c_defines
from protocol import hil_frames as hf

from .test_hil_can import _vectors

REPO = Path(__file__).resolve().parent.parent
DBC = REPO / "protocol" / "hil_can.dbc"
HEADER = REPO / "firmware" / "include" / "rover_hil_can.h"
VECTORS = REPO / "tests" / "data" / "hil_can_vectors.txt"
IMU_MESSAGES = ("PEND_GYRO", "PEND_ACCEL", "DIFF_GYRO", "DIFF_ACCEL")
MODES = 4  # rc_mode: calibrating, disarmed, armed, failsafe
FLAG_BITS = {"plant_lost": hf.FLAG_PLANT_LOST, "saturated": hf.FLAG_SATURATED}


@pytest.fixture(scope="module")
def db() -> cantools.database.can.Database:
    return cantools.database.load_file(str(DBC), strict=True)


def _flags(values: dict[str, int]) -> int:
    return sum(bit for name, bit in FLAG_BITS.items() if values[name])


def _sample_signals(s: hf.Sample) -> dict[str, dict[str, int]]:
    """The DBC's signal values of the seven sample frames of ``s``, by message name."""
    out = {
        name: dict(zip("xyz", s.imu[3 * k : 3 * k + 3], strict=True)) | {"seq": s.seq}
        for k, name in enumerate(IMU_MESSAGES)
    }
    for k, name in enumerate(("MOTOR1", "MOTOR2")):
        out[name] = {
            "encoder": s.encoders[k], "adc": s.adc[k], "seq": s.seq, "adc_fresh": int(s.adc_fresh),
        }  # fmt: skip
    out["TICK"] = {"t_us": s.t_us, "seq": s.seq, "version": hf.VERSION}
    return out


def _random_sample(rng: np.random.Generator) -> hf.Sample:
    return hf.Sample(
        seq=int(rng.integers(0, 256)),
        t_us=int(rng.integers(0, 2**32)),
        imu=tuple(int(v) for v in rng.integers(-32768, 32768, 12)),
        encoders=(int(rng.integers(-(2**31), 2**31)), int(rng.integers(-(2**31), 2**31))),
        adc=(int(rng.integers(0, 1024)), int(rng.integers(0, 1024))),
        adc_fresh=bool(rng.integers(0, 2)),
    )


# ---- ids, lengths and constants: the C header, Python and the DBC ------------------------------


def test_every_id_of_the_c_header_and_of_python_is_the_dbcs_message_of_that_name(db):
    c_ids = {k.removeprefix("HIL_ID_"): v for k, v in c_defines(HEADER).items() if "_ID_" in k}
    assert {m.name: m.frame_id for m in db.messages} == c_ids
    for name, frame_id in c_ids.items():
        assert getattr(hf, f"ID_{name}") == frame_id
        msg = db.get_message_by_name(name)
        assert not msg.is_extended_frame and frame_id <= 0x7FF  # CAN 2.0A
        assert msg.length == 8  # the tunnel's DLC varies, up to 8


def test_the_sample_set_seq_byte_version_and_flags_of_the_header_are_the_dbcs(db):
    c = c_defines(HEADER)
    samples = [m for m in db.messages if m.senders == ["PLANT"]]
    assert [m.frame_id for m in samples] == list(hf.SAMPLE_IDS)
    assert c["HIL_SAMPLE_FRAMES"] == len(samples) == len(hf.SAMPLE_IDS)
    for m in samples:
        seq = m.get_signal_by_name("seq")
        assert (seq.start, seq.length) == (8 * c["HIL_SEQ_BYTE"], 8), m.name
    assert c["HIL_SEQ_BYTE"] == hf.SEQ_BYTE
    version = db.get_message_by_name("TICK").get_signal_by_name("version")
    assert version.minimum == version.maximum == c["HIL_CAN_VERSION"] == hf.VERSION
    for name, byte in (("SETPOINT", 6), ("STATUS_B", 7)):
        msg = db.get_message_by_name(name)
        for flag, bit in FLAG_BITS.items():
            sig = msg.get_signal_by_name(flag)
            assert sig.length == 1 and 1 << (sig.start - 8 * byte) == bit
    assert c["HIL_SP_PLANT_LOST"] == hf.FLAG_PLANT_LOST
    assert c["HIL_SP_SATURATED"] == hf.FLAG_SATURATED


def test_the_dbcs_cycle_times_are_the_nominal_bus_load_at_100_hz(db):
    periodic = [(1000.0 / m.cycle_time, m.length) for m in db.messages if m.cycle_time]
    assert hf.bus_load(periodic, 500_000) == pytest.approx(
        hf.bus_load(hf.nominal_streams(0.01, 0.0, 0.0), 500_000)
    )


# ---- random values: cantools against protocol.hil_frames ----------------------------------------


def test_cantools_packs_random_samples_to_the_bytes_hil_frames_packs(db):
    rng = np.random.default_rng(11)
    for _ in range(300):
        s = _random_sample(rng)
        frames = hf.pack_sample(s)
        signals = _sample_signals(s)
        assert [fid for fid, _ in frames] == [db.get_message_by_name(n).frame_id for n in signals]
        for (fid, data), (name, values) in zip(frames, signals.items(), strict=True):
            msg = db.get_message_by_frame_id(fid)
            assert msg.name == name
            assert msg.encode(values, strict=True) == data, name
            assert msg.decode(data, decode_choices=False) == values, name


def test_cantools_packs_random_setpoints_to_the_bytes_hil_frames_packs(db):
    msg = db.get_message_by_name("SETPOINT")
    rng = np.random.default_rng(12)
    for _ in range(500):
        ma = [int(v) for v in rng.integers(-32768, 32768, 2)]
        seq, mode, flags = (
            int(rng.integers(0, 256)),
            int(rng.integers(0, MODES)),
            int(rng.integers(0, 4)),
        )
        fid, data = hf.pack_setpoint(ma[0] / 1000.0, ma[1] / 1000.0, seq, mode, flags)
        values = {
            "current1": ma[0] / 1000.0, "current2": ma[1] / 1000.0, "seq": seq, "mode": mode,
            "plant_lost": flags & 1, "saturated": flags >> 1,
        }  # fmt: skip
        assert fid == msg.frame_id and len(data) == msg.length
        assert msg.encode(values, strict=True) == data
        back = msg.decode(data, decode_choices=False)
        sp = hf.unpack_setpoint(data)
        assert sp.current_a == pytest.approx((back["current1"], back["current2"]), abs=1e-9)
        assert (sp.seq, sp.mode, sp.flags) == (back["seq"], back["mode"], _flags(back))


def test_random_status_frames_from_cantools_decode_to_the_same_counters_in_hil_frames(db):
    rng = np.random.default_rng(13)
    for _ in range(300):
        for name in ("STATUS_A", "STATUS_B"):
            msg = db.get_message_by_name(name)
            values = {
                s.name: int(rng.integers(int(s.minimum), int(s.maximum) + 1)) for s in msg.signals
            }
            got = hf.unpack_status(msg.frame_id, msg.encode(values, strict=True))
            if name == "STATUS_B":
                values = {k: v for k, v in values.items() if k not in FLAG_BITS} | {
                    "flags": _flags(values)
                }
            assert got == values


def test_the_tunnel_frames_fit_the_dbcs_tunnel_messages(db):
    data = bytes(range(21))
    for name in ("MAVLINK_UP", "MAVLINK_DOWN"):
        msg = db.get_message_by_name(name)
        frames = hf.tunnel_frames(data, msg.frame_id)
        assert {fid for fid, _ in frames} == {msg.frame_id}
        assert all(1 <= len(p) <= msg.length for _, p in frames)
        assert b"".join(p for _, p in frames) == data


# ---- the golden vectors the C codec is tested on ----------------------------------------------


def test_the_golden_frames_of_the_c_tests_decode_with_the_dbc_to_their_samples(db):
    v = _vectors()
    for row in v["sample"]:
        n = [int(x) for x in row[1:]]
        s = hf.Sample(n[0], n[1], tuple(n[2:14]), (n[14], n[15]), (n[16], n[17]), bool(n[18]))
        frames = [(int(r[1], 16), bytes.fromhex(r[2])) for r in v["frame"] if r[0] == row[0]]
        want = _sample_signals(s)
        for fid, data in frames:
            msg = db.get_message_by_frame_id(fid)
            assert msg.decode(data, decode_choices=False) == want[msg.name], (row[0], msg.name)
            assert msg.encode(want[msg.name], strict=True) == data


def test_the_golden_setpoints_and_status_frames_decode_with_the_dbc(db):
    v = _vectors()
    sp = db.get_message_by_name("SETPOINT")
    for name, i1, i2, seq, mode, flags, payload in v["setpoint"]:
        got = sp.decode(bytes.fromhex(payload), decode_choices=False)
        clamp = lambda a: max(-32.768, min(32.767, a))  # noqa: E731
        assert (got["current1"], got["current2"]) == pytest.approx(
            (clamp(float(i1)), clamp(float(i2))), abs=0.0005 + 1e-9
        ), name
        assert (got["seq"], got["mode"], _flags(got)) == (int(seq), int(mode), int(flags)), name
    ((_, *counts, payload_a, payload_b),) = v["status"]
    n = [int(x) for x in counts]
    a = db.get_message_by_name("STATUS_A").decode(bytes.fromhex(payload_a))
    b = db.get_message_by_name("STATUS_B").decode(bytes.fromhex(payload_b), decode_choices=False)
    assert a == {
        "ticks_missed": n[0], "frames_late": min(n[1], 0xFFFF), "frames_lost": n[2],
        "plant_lost_events": n[3], "overruns": min(n[4], 0xFF),
    }  # fmt: skip
    assert (b["sets_ok"], b["frames_bad"], b["mode"], _flags(b)) == tuple(n[5:9])
