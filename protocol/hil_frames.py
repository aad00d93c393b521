"""The HIL CAN frame set (firmware/include/rover_hil_can.h), Python side: pack and unpack,
the MAVLink tunnel's chunking, and the bus load of the whole set. Pure: bytes in, values out.

Every frame is CAN 2.0A (11-bit id), 8 data bytes except the MAVLink tunnel (1..8), fields
little-endian. Plant -> board, once per control tick: the seven sample frames (both IMUs' raw
int16 counts, both encoders' int32 counts with the ADC codes, the sample time in us), byte 6 of
each the tick's sequence number mod 256. Board -> plant: SETPOINT each tick (two currents in
mA), STATUS_A / STATUS_B at 10 Hz (the board's counters). Either way, MAVLINK_UP / _DOWN
carry the radio's byte stream.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

VERSION = 1
ID_SETPOINT = 0x010
ID_PEND_GYRO = 0x101
ID_PEND_ACCEL = 0x102
ID_DIFF_GYRO = 0x103
ID_DIFF_ACCEL = 0x104
ID_MOTOR1 = 0x105
ID_MOTOR2 = 0x106
ID_TICK = 0x107
ID_STATUS_A = 0x200
ID_STATUS_B = 0x201
ID_MAVLINK_UP = 0x300
ID_MAVLINK_DOWN = 0x301
SAMPLE_IDS = tuple(range(ID_PEND_GYRO, ID_TICK + 1))
SEQ_BYTE = 6

FLAG_PLANT_LOST = 0x01
FLAG_SATURATED = 0x02

_IMU = struct.Struct("<3hBx")
_MOTOR = struct.Struct("<iHBB")
_TICK = struct.Struct("<I2xBB")
_SETPOINT = struct.Struct("<hhBBBx")
_STATUS_A = struct.Struct("<HHHBB")
_STATUS_B = struct.Struct("<IHBB")


class HilFrameError(ValueError):
    """A frame that is not what its id says (length, version)."""


Frame = tuple[int, bytes]
"""(11-bit arbitration id, payload)"""


@dataclass(frozen=True)
class Sample:
    """One control tick's raw samples, as rc_inputs holds them: ``imu`` 12 int16 counts
    (pendulum gyro x,y,z, accel x,y,z, differential gyro, accel), ``encoders`` 2 int32 counts,
    ``adc`` pack voltage and current codes (10 bit), ``t_us`` the sample time (us, mod 2^32)."""

    seq: int
    t_us: int
    imu: tuple[int, ...]
    encoders: tuple[int, int]
    adc: tuple[int, int]
    adc_fresh: bool


@dataclass(frozen=True)
class Setpoint:
    """A SETPOINT frame: currents (A, 1 mA steps), the sample seq it answers, the core's mode
    (rc_mode: 0 calibrating, 1 disarmed, 2 armed, 3 failsafe) and HIL flags."""

    current_a: tuple[float, float]
    seq: int
    mode: int
    flags: int

    @property
    def plant_lost(self) -> bool:
        """The board has declared the plant lost (motors off)."""
        return bool(self.flags & FLAG_PLANT_LOST)


def _wrap32(v: int) -> int:
    return ((int(v) + 2**31) % 2**32) - 2**31


def pack_sample(s: Sample) -> list[Frame]:
    """The seven sample frames of ``s``, in id order (TICK last)."""
    if len(s.imu) != 12:
        raise HilFrameError(f"a sample needs 12 IMU counts, got {len(s.imu)}")
    seq = s.seq & 0xFF
    fresh = 1 if s.adc_fresh else 0
    out = [
        (ID_PEND_GYRO + k, _IMU.pack(*(int(v) for v in s.imu[3 * k : 3 * k + 3]), seq))
        for k in range(4)
    ]
    out.append((ID_MOTOR1, _MOTOR.pack(_wrap32(s.encoders[0]), int(s.adc[0]), seq, fresh)))
    out.append((ID_MOTOR2, _MOTOR.pack(_wrap32(s.encoders[1]), int(s.adc[1]), seq, fresh)))
    out.append((ID_TICK, _TICK.pack(int(s.t_us) & 0xFFFFFFFF, seq, VERSION)))
    return out


def unpack_sample(frames: Iterable[Frame]) -> Sample:
    """A sample back from its seven frames (any order); HilFrameError when one is missing,
    malformed, or of another seq."""
    by_id = dict(frames)
    missing = [hex(i) for i in SAMPLE_IDS if i not in by_id]
    if missing:
        raise HilFrameError(f"sample frames missing: {', '.join(missing)}")
    for i in SAMPLE_IDS:
        if len(by_id[i]) != 8:
            raise HilFrameError(f"frame {i:#05x} has {len(by_id[i])} bytes, needs 8")
    seqs = {by_id[i][SEQ_BYTE] for i in SAMPLE_IDS}
    if len(seqs) != 1:
        raise HilFrameError(f"sample frames of different seqs {sorted(seqs)}")
    imu: list[int] = []
    for k in range(4):
        imu += _IMU.unpack(by_id[ID_PEND_GYRO + k])[:3]
    e1, v, _, fresh = _MOTOR.unpack(by_id[ID_MOTOR1])
    e2, i, _, _ = _MOTOR.unpack(by_id[ID_MOTOR2])
    t_us, seq, version = _TICK.unpack(by_id[ID_TICK])
    if version != VERSION:
        raise HilFrameError(f"TICK frame of version {version}, this side speaks {VERSION}")
    return Sample(seq, t_us, tuple(imu), (e1, e2), (v, i), bool(fresh & 1))


def _milliamps(a: float) -> int:
    """A to int16 mA, half away from zero as C's roundf (Python's round() is half-even)."""
    if not math.isfinite(a):
        return 0
    ma = math.copysign(math.floor(abs(a) * 1000.0 + 0.5), a)
    return int(max(-32768.0, min(32767.0, ma)))


def pack_setpoint(c1_a: float, c2_a: float, seq: int, mode: int, flags: int = 0) -> Frame:
    """A SETPOINT frame (the board's side; here for tests and the golden vectors)."""
    return ID_SETPOINT, _SETPOINT.pack(_milliamps(c1_a), _milliamps(c2_a), seq & 0xFF, mode, flags)


def unpack_setpoint(data: bytes) -> Setpoint:
    """Decode a SETPOINT payload; HilFrameError unless it is 8 bytes."""
    if len(data) != 8:
        raise HilFrameError(f"SETPOINT has {len(data)} bytes, needs 8")
    i1, i2, seq, mode, flags = _SETPOINT.unpack(data)
    return Setpoint((i1 / 1000.0, i2 / 1000.0), seq, mode, flags)


def unpack_status(frame_id: int, data: bytes) -> dict[str, int]:
    """The board counters of a STATUS_A or STATUS_B frame, by name."""
    if len(data) != 8:
        raise HilFrameError(f"status frame {frame_id:#05x} has {len(data)} bytes, needs 8")
    if frame_id == ID_STATUS_A:
        names = ("ticks_missed", "frames_late", "frames_lost", "plant_lost_events", "overruns")
        return dict(zip(names, _STATUS_A.unpack(data), strict=True))
    if frame_id == ID_STATUS_B:
        names = ("sets_ok", "frames_bad", "mode", "flags")
        return dict(zip(names, _STATUS_B.unpack(data), strict=True))
    raise HilFrameError(f"{frame_id:#05x} is not a status frame")


def tunnel_frames(data: bytes, frame_id: int = ID_MAVLINK_UP) -> list[Frame]:
    """MAVLink bytes cut into tunnel frames of at most 8 bytes, in order."""
    return [(frame_id, data[k : k + 8]) for k in range(0, len(data), 8)]


def frame_bits(dlc: int, worst_case: bool = True) -> int:
    """Bits one CAN 2.0A data frame of ``dlc`` bytes takes on the wire, interframe space
    included: 47 + 8 dlc, plus the most stuff bits the 34 + 8 dlc stuffed bits can need (one
    per 4 after the first) when ``worst_case``."""
    if not 0 <= dlc <= 8:
        raise HilFrameError(f"a classic CAN frame has 0..8 data bytes, not {dlc}")
    base = 47 + 8 * dlc
    return base + ((34 + 8 * dlc - 1) // 4 if worst_case else 0)


def bus_load(frames_per_s: Sequence[tuple[float, int]], bitrate: int) -> float:
    """Fraction of ``bitrate`` (bit/s) taken by streams of (frames per second, dlc), worst-case
    bit stuffing."""
    if bitrate <= 0:
        raise HilFrameError(f"bitrate must be > 0 bit/s, got {bitrate}")
    return sum(rate * frame_bits(dlc) for rate, dlc in frames_per_s) / bitrate


def nominal_streams(
    tick_s: float, mavlink_up_bps: float, mavlink_down_bps: float
) -> list[tuple[float, int]]:
    """(frames/s, dlc) of the whole frame set at control period ``tick_s`` (s) with the MAVLink
    byte rates (bytes/s) each way, the tunnel counted in full 8-byte frames."""
    per_tick = 1.0 / tick_s
    return [
        (per_tick * len(SAMPLE_IDS), 8),
        (per_tick, 8),  # SETPOINT
        (20.0, 8),  # STATUS_A + STATUS_B at 10 Hz
        (mavlink_up_bps / 8.0, 8),
        (mavlink_down_bps / 8.0, 8),
    ]
