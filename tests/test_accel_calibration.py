"""The ground station's pendulum filters fly the box accelerometer with the rover's stored
six-position calibration (PARAM_VALUE ACC_OFF_* / ACC_SCL_*), read as a ground station reads
parameters on connect (groundstation.param_reader, groundstation.session).

Closed form: a box held pitched 20 deg from boot (a boot on a slope), then swinging; both
accelerometers carry zero-g offsets and sensitivity errors within the MPU-6050's datasheet
tolerance; the truth is the motion itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.pendulum import PendulumKalman
from estimator.pendulum_inputs import (
    ACCEL_CALIBRATION_PARAMS,
    AccelCalibration,
    angles_from_box,
)
from groundstation.param_reader import ParamReader
from groundstation.session import GcsSession
from protocol.codec import MavCodec, dialect

from .test_pendulum_estimator import COUNTS_PER_RAD, Motion

BOX_OFFSET = np.array([0.45, -0.35, 0.6])  # m/s^2: 46, 36, 61 mg (datasheet +-50/50/80 mg)
BOX_SCALE = np.array([1.025, 0.98, 1.02])
PEND_OFFSET = np.array([0.35, 0.3, -0.5])
PEND_SCALE = np.array([0.975, 1.02, 1.015])


def _tilted_then_swinging() -> Motion:
    """Pitched 20 deg and still for 4 s, then swinging +-15 deg at 0.5 Hz and leaning the
    lateral joint +-15 deg at 0.3 Hz."""

    def on(t: float) -> float:
        s = min(max(t - 4.0, 0.0), 1.0)
        return s * s * (3 - 2 * s)

    return Motion(
        lambda t: math.radians(20.0) + math.radians(15.0) * on(t) * math.sin(math.pi * t),
        lambda t: 0.0,
        lambda t: math.radians(15.0) * on(t) * math.sin(2 * math.pi * 0.3 * t),
    )


def _param_frames(cal: AccelCalibration) -> list:
    """The rover's PARAM_VALUE answers for its calibration, as decoded pymavlink messages."""
    rover, ground = MavCodec(1, 1), MavCodec(255, 190)
    values = (*cal.offset_mps2, *cal.scale)
    wire = b"".join(
        rover.encode(
            dialect.MAVLink_param_value_message(
                name.encode(), v, dialect.MAV_PARAM_TYPE_REAL32, 80, i
            )
        )
        for i, (name, v) in enumerate(zip(ACCEL_CALIBRATION_PARAMS, values, strict=True))
    )
    return ground.feed(wire)


def _worst_error_deg(
    kf: PendulumKalman, params_at_s: float | None, from_s: float = 2.0, t_end: float = 14.0
) -> float:
    """Feed the motion at 25 Hz with the accelerometer errors; the calibration's PARAM_VALUEs
    arrive at ``params_at_s`` (None: never). The worst forward or lateral error (deg) from
    ``from_s`` on (s)."""
    motion = _tilted_then_swinging()
    cal = AccelCalibration(tuple(BOX_OFFSET), tuple(BOX_SCALE))
    sent = params_at_s is None
    worst = 0.0
    for k in range(round(t_end / 0.04) + 1):
        t = 0.04 * k
        if not sent and t >= params_at_s:
            for m in _param_frames(cal):
                kf.on_message(m)
            sent = True
        d, p, _, _ = motion.sample(t)
        kf.on_imu_differential(t, d.acc_mps2 * BOX_SCALE + BOX_OFFSET, d.gyro_rps)
        kf.on_imu_pendulum(t, p.acc_mps2 * PEND_SCALE + PEND_OFFSET, p.gyro_rps)
        q = motion.q(t)
        fwd = motion.pitch(t) + motion.beta(t)
        kf.on_encoders(
            t, round(81 * (fwd + q) * COUNTS_PER_RAD), round(81 * (fwd - q) * COUNTS_PER_RAD)
        )
        if t >= from_s:
            e = kf.estimate(t)
            true_f, true_l = angles_from_box(motion.pitch(t), 0.0, q)
            worst = max(
                worst,
                abs(math.degrees(e.forward_rad - true_f)),
                abs(math.degrees(e.lateral_rad - true_l)),
            )
    return worst


def test_the_stored_calibration_from_param_value_holds_a_tilted_boot_within_half_a_degree():
    with_cal = _worst_error_deg(PendulumKalman(), params_at_s=0.1)
    without = _worst_error_deg(PendulumKalman(), params_at_s=None)
    assert with_cal < 0.5
    # without it a tilted boot cannot tell the zero errors from the tilt: the 46 mg on x
    # alone is 2.6 deg
    assert without > 1.5


def test_a_calibration_read_after_the_boot_window_still_corrects_the_filter():
    # the ground station joined late or the link lost the first answers: the boot window's
    # stored mean is recalibrated when the parameters arrive
    assert _worst_error_deg(PendulumKalman(), params_at_s=3.0, from_s=8.0) < 0.5  # 5 s on


def test_the_calibration_is_applied_as_the_firmware_applies_it():
    cal = AccelCalibration((0.1, -0.2, 0.3), (1.02, 0.99, 1.01))
    raw = np.array([1.0, 2.0, 9.0])
    assert cal.apply(raw) == pytest.approx((raw - (0.1, -0.2, 0.3)) / (1.02, 0.99, 1.01))
    assert AccelCalibration.from_params({"ACC_OFF_X": 0.1}) is None
    with pytest.raises(ValueError, match="ACC_SCL"):
        AccelCalibration((0.0, 0.0, 0.0), (102.0, 1.0, 1.0))  # a percentage, not a fraction
    with pytest.raises(ValueError, match="finite"):
        AccelCalibration((math.nan, 0.0, 0.0), (1.0, 1.0, 1.0))


def test_param_reader_paces_its_requests_asks_again_only_for_what_is_missing_and_gives_up():
    r = ParamReader(("A", "B"), retry_s=1.0, tries=2, gap_s=0.1)
    assert r.due(0.0) == ("A",)
    assert r.due(0.05) == ()  # one request per gap
    assert r.due(0.1) == ("B",)
    assert r.due(0.5) == ()  # round over, the next not due yet
    assert not r.on_param_value("A\x00\x00", 1.5)
    assert r.due(1.0) == ("B",)  # the second round: only what is missing
    assert not r.on_param_value("B", math.inf)  # a non-finite answer is not an answer
    assert r.gave_up and r.due(2.0) == () and r.missing == ("B",)
    assert r.on_param_value("B", 2.0) and r.done and r.values == {"A": 1.5, "B": 2.0}
    with pytest.raises(ValueError, match="tries"):
        ParamReader(("A",), tries=0)


def test_the_session_reads_the_calibration_once_the_rover_is_heard():
    s = GcsSession()
    rover, ground = MavCodec(1, 1), MavCodec(255, 190)

    def requested(wire: bytes) -> list[str]:
        return [m.param_id for m in rover.feed(wire) if m.get_type() == "PARAM_REQUEST_READ"]

    assert requested(s.tick(0.0, None)) == []  # nobody heard yet
    hb = dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER, dialect.MAV_AUTOPILOT_GENERIC, 0, 1, 0, 3
    )
    for m in ground.feed(rover.encode(hb)):
        s.on_message(m, 0.1)
    asked = []
    for k in range(25):  # 1 s of 25 Hz ticks: one request every 0.1 s (the Mega's budget)
        asked += requested(s.tick(0.12 + 0.04 * k, None))
    assert asked == list(ACCEL_CALIBRATION_PARAMS)
    cal = AccelCalibration(tuple(BOX_OFFSET), tuple(BOX_SCALE))
    for m in _param_frames(cal)[:4]:
        s.on_message(m, 1.0)
    asked = []
    for k in range(25):
        asked += requested(s.tick(1.12 + 0.04 * k, None))
    assert asked == ["ACC_SCL_Y", "ACC_SCL_Z"]  # again, only what did not come back
    for m in _param_frames(cal)[4:]:
        s.on_message(m, 2.1)
    assert all(requested(s.tick(2.2 + 0.04 * k, None)) == [] for k in range(50))
    got = AccelCalibration.from_params(s.rover_params)
    assert got is not None  # float32 on the wire
    assert got.offset_mps2 == pytest.approx(BOX_OFFSET) and got.scale == pytest.approx(BOX_SCALE)
    assert any("calibration read" in e.text for e in s.drain_events())
