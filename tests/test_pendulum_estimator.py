"""Pendulum-angle filters (estimator/pendulum*.py) on closed-form kinematics and real frames.

The synthetic IMU data here are computed independently of the filter's measurement model:
sensor positions from rotation matrices, accelerations and angular rates by finite differences
of those positions and matrices (sample at t from states at t +- h).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.pendulum import N_STATES, PendulumKalman, imu_model
from estimator.pendulum_baselines import ComplementaryBaseline, MadgwickBaseline, MahonyBaseline
from estimator.pendulum_inputs import (
    ACCEL_LSB_PER_G,
    CALIBRATION_S,
    G0_MPS2,
    GYRO_LSB_PER_DPS,
    BootCalibration,
    EncoderTracker,
    ImuSample,
    angles_from_box,
    imu_from_message,
)
from protocol.codec import MavCodec, dialect
from sim.twin import assembly_angles

R_SHELL = 0.25
R_BOX = np.array([0.03, 0.0, 0.02])
R_PEND = np.array([0.0, 0.02, -0.12])
COUNTS_PER_RAD = 2000.0 / (2.0 * math.pi)


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_angles_from_box_match_the_twins_truth_definition() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        pitch, roll, q, spin = rng.uniform(-0.5, 0.5, 4)
        shell = rx(roll) @ ry(spin)
        box = rx(roll) @ ry(-pitch)
        pend = box @ rx(q)
        frames = np.stack([shell.ravel(), box.ravel(), pend.ravel()])[None]
        fwd, lat, _ = assembly_angles(frames)
        got = angles_from_box(pitch, roll, q)
        assert got == pytest.approx((fwd[0], lat[0]), abs=1e-12)


def test_encoder_tracker_inverts_the_differential_and_survives_the_int32_wrap() -> None:
    enc = EncoderTracker()
    start = 2**31 - 1000  # counters near the top of int32
    for fwd, lat in [(0.0, 0.0), (0.3, 0.1), (1.5, -0.2), (4.0, 0.05)]:
        m1 = start + round(81 * (fwd + lat) * COUNTS_PER_RAD)
        m2 = start + round(81 * (fwd - lat) * COUNTS_PER_RAD)
        wrap = lambda c: (c + 2**31) % 2**32 - 2**31  # noqa: E731
        got_f, got_l = enc.update(wrap(m1), wrap(m2))
        assert got_f == pytest.approx(fwd, abs=1e-4)
        assert got_l == pytest.approx(lat, abs=1e-4)


def test_raw_imu_frames_decode_to_si_units() -> None:
    codec = MavCodec(1, 1)
    msg = dialect.MAVLink_sb_imu_differential_message(1234, 8192, -4096, 0, 655, 0, -131)
    (got,) = MavCodec(255, 190).feed(codec.encode(msg))
    s = imu_from_message(got)
    assert s.t_s == pytest.approx(1.234)
    assert s.acc_mps2 == pytest.approx([G0_MPS2, -0.5 * G0_MPS2, 0.0])
    assert s.gyro_rps == pytest.approx(np.radians([10.0, 0.0, -2.0]), rel=1e-3)


def test_imu_model_at_rest_is_gravity_in_the_box_frame() -> None:
    x = np.zeros(N_STATES)
    x[0], x[3] = 0.3, -0.1  # pitch, roll
    h = imu_model(x.reshape(-1, 1), pendulum=False)[:, 0]
    up = ry(0.3) @ rx(0.1) @ np.array([0, 0, G0_MPS2])  # R^T g with R = Rx(roll) Ry(-pitch)
    assert h[:3] == pytest.approx([0, 0, 0], abs=1e-12)
    assert h[3:] == pytest.approx(up, abs=1e-9)


def test_imu_model_has_the_swings_centripetal_acceleration() -> None:
    # pendulum hanging, swinging through the bottom at w rad/s: the IMU 0.12 m below the
    # shaft feels w^2 r towards the shaft (up) on top of 1 g
    w = 2.0
    x = np.zeros(N_STATES)
    x[1] = w
    h = imu_model(x.reshape(-1, 1), pendulum=True)[:, 0]
    assert h[1] == pytest.approx(-w)  # the box and pendulum turn about -y
    assert h[5] == pytest.approx(G0_MPS2 + w * w * 0.12, rel=1e-9)
    assert h[3] == pytest.approx(0.0, abs=1e-9)


class Motion:
    """Closed-form motion on flat ground, heading +x: pendulum pitch(t) and lateral joint q(t),
    shell rotation beta(t) about the shaft (the shell centre rolls R beta)."""

    def __init__(self, pitch, beta, q) -> None:
        self.pitch, self.beta, self.q = pitch, beta, q

    def frames(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        box = ry(-self.pitch(t))
        centre = np.array([R_SHELL * self.beta(t), 0.0, R_SHELL])
        return box, box @ rx(self.q(t)), centre

    def sample(self, t: float, h: float = 1e-4) -> tuple[ImuSample, ImuSample, float, float]:
        """True box and pendulum IMU samples and true (forward, lateral joint) at t."""
        out = []
        for k in (0, 1):
            rots, pos = [], []
            for tt in (t - h, t, t + h):
                box, pend, c = self.frames(tt)
                rot = box if k == 0 else pend
                rots.append(rot)
                pos.append(c + (box @ R_BOX if k == 0 else pend @ R_PEND))
            acc = (pos[2] - 2 * pos[1] + pos[0]) / (h * h)
            f = rots[1].T @ (acc + np.array([0, 0, G0_MPS2]))
            skew = rots[1].T @ (rots[2] - rots[0]) / (2 * h)
            w = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
            out.append(ImuSample(t, f, w))
        return out[0], out[1], self.pitch(t), self.q(t)


def run(filt, motion: Motion, t_end: float, drop=(), bias=True):
    """Feed 25 Hz samples (with constant sensor offsets) and return the worst forward and
    lateral errors (deg) after 1.5 s, at every 10 ms."""
    gb = np.array([0.2, -0.3, 0.1]) if bias else np.zeros(3)
    ab = np.array([0.4, -0.3, 0.6]) if bias else np.zeros(3)
    worst = [0.0, 0.0]
    for k in range(round(t_end / 0.01) + 1):
        t = k * 0.01
        if k % 4 == 0 and not any(a <= t < b for a, b in drop):
            d, p, _, _ = motion.sample(t)
            filt.on_imu_differential(t, d.acc_mps2 + ab, d.gyro_rps + gb)
            filt.on_imu_pendulum(t, p.acc_mps2 - ab, p.gyro_rps - gb)
            b, q = motion.beta(t), motion.q(t)
            fwd = motion.pitch(t) + b
            filt.on_encoders(
                t,
                round(81 * (fwd + q) * COUNTS_PER_RAD),
                round(81 * (fwd - q) * COUNTS_PER_RAD),
            )
        if t >= 1.5:
            e = filt.estimate(t)
            true_f, true_l = angles_from_box(motion.pitch(t), 0.0, motion.q(t))
            worst[0] = max(worst[0], abs(math.degrees(e.forward_rad - true_f)))
            worst[1] = max(worst[1], abs(math.degrees(e.lateral_rad - true_l)))
    return worst


def _ramp(t: float) -> float:
    """0 until 2 s, then a smooth rise to 1 over 1 s."""
    s = min(max(t - 2.0, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def accelerating() -> Motion:
    """The pendulum swung forward 15 deg while the shell accelerates at 2 m/s^2 after 3 s: a
    plain tilt filter sees gravity plus 2 m/s^2 (12 deg of false tilt)."""
    a = 2.0 / R_SHELL  # rad/s^2 of shell spin

    def beta(t: float) -> float:
        s = max(t - 3.0, 0.0)
        return 0.5 * a * s * s

    return Motion(lambda t: math.radians(15.0) * _ramp(t), beta, lambda t: 0.0)


def swinging() -> Motion:
    """The shell held still, the pendulum swinging +-20 deg at 1 Hz and tilting +-10 deg."""
    return Motion(
        lambda t: math.radians(20.0) * _ramp(t) * math.sin(2 * math.pi * t),
        lambda t: -math.radians(20.0) * _ramp(t) * math.sin(2 * math.pi * t),
        lambda t: math.radians(10.0) * _ramp(t) * math.sin(2 * math.pi * 0.5 * t),
    )


def test_kalman_compensates_the_rolling_acceleration_a_tilt_filter_takes_for_gravity() -> None:
    kf = run(PendulumKalman(), accelerating(), 6.0)
    # a tilt filter that trusts its accelerometer within 1 s settles on atan(2 / g) = 11.5 deg
    tilt = run(ComplementaryBaseline(tau_s=1.0), accelerating(), 6.0)
    assert max(kf) < 0.5
    assert tilt[0] > 0.8 * math.degrees(math.atan2(2.0, G0_MPS2))


def test_kalman_compensates_the_swing_and_tracks_the_lateral_joint() -> None:
    kf = run(PendulumKalman(), swinging(), 6.0)
    assert max(kf) < 0.5
    for base in (MadgwickBaseline(), MahonyBaseline()):
        assert max(run(base, swinging(), 6.0)) > max(kf)


def test_kalman_predicts_through_a_gap_in_the_telemetry() -> None:
    kf = PendulumKalman()
    worst = run(kf, accelerating(), 6.0, drop=[(3.5, 3.9)])
    assert max(worst) < 1.5  # 0.4 s of nothing while accelerating: predicted, not frozen
    held = run(ComplementaryBaseline(), accelerating(), 6.0, drop=[(3.5, 3.9)])
    assert held[0] > worst[0]


def test_kalman_learns_the_gyro_offsets_at_boot() -> None:
    kf = PendulumKalman()
    run(kf, swinging(), 3.0)
    box, pend = kf.gyro_bias_rps
    assert box == pytest.approx([0.2, -0.3, 0.1], abs=2e-3)
    assert pend == pytest.approx([-0.2, 0.3, -0.1], abs=2e-3)


def test_every_filter_answers_none_before_its_boot_calibration() -> None:
    for f in (PendulumKalman(), MadgwickBaseline(), MahonyBaseline(), ComplementaryBaseline()):
        f.on_imu_differential(0.1, np.array([0, 0, G0_MPS2]), np.zeros(3))
        assert f.estimate(0.1) is None


def _feed(cal: BootCalibration, t0: float, t1: float, gyro_of_t) -> bool:
    done = False
    for k in range(round((t1 - t0) * 25)):
        t = t0 + k / 25
        done = cal.add(ImuSample(t, np.array([0.3, -0.2, G0_MPS2 + 0.1]), gyro_of_t(t)))
    return done


def test_a_ground_station_joining_late_calibrates_on_the_first_still_second() -> None:
    offset = np.array([0.05, -0.02, 0.01])
    cal = BootCalibration()
    # joins at 20 s while the rover turns (0.3 rad/s swings), then the rover stops at 23 s
    moving = _feed(cal, 20.0, 23.0, lambda t: offset + np.array([0, 0, 0.3 * math.sin(4 * t)]))
    assert not moving and cal.late
    assert _feed(cal, 23.0, 24.5, lambda t: offset)
    assert cal.gyro_bias_rps == pytest.approx(offset, abs=1e-9)
    assert cal.acc_bias_mps2 == pytest.approx([0.3, -0.2, 0.1], abs=1e-9)


def test_boot_calibration_uses_the_first_second_after_boot() -> None:
    cal = BootCalibration()
    assert _feed(cal, 0.0, 1.2, lambda t: np.array([0.01, 0.0, 0.0]))
    assert not cal.late and cal.gyro_bias_rps == pytest.approx([0.01, 0, 0], abs=1e-12)


def test_on_message_takes_real_mavlink_frames() -> None:
    rover, ground = MavCodec(1, 1), MavCodec(255, 190)
    kf = PendulumKalman()
    z = round(ACCEL_LSB_PER_G)
    g = round(0.5 * GYRO_LSB_PER_DPS)  # 0.5 deg/s offset on x
    wire = b""
    for k in range(40):  # 1.6 s at rest, level
        ms = 40 * k
        wire += rover.encode(dialect.MAVLink_sb_imu_pendulum_message(ms, 0, 0, z, g, 0, 0))
        wire += rover.encode(dialect.MAVLink_sb_imu_differential_message(ms, 0, 0, z, g, 0, 0))
        wire += rover.encode(dialect.MAVLink_sb_encoders_message(ms, 1000, 1000))
    for m in ground.feed(wire):
        kf.on_message(m)
    e = kf.estimate(1.6)
    assert e is not None
    assert e.forward_rad == pytest.approx(0.0, abs=1e-3)
    assert e.lateral_rad == pytest.approx(0.0, abs=1e-3)
    assert kf.gyro_bias_rps[0][0] == pytest.approx(math.radians(g / GYRO_LSB_PER_DPS), rel=1e-3)


def test_boot_calibration_waits_for_a_still_window_and_keeps_a_real_tilt() -> None:
    """A rover booted with no hand on a slope swings and rolls first: no offset is taken from
    that; the first still window gives the gyro offset, and its tilt (30 deg, held on the
    slope) is not mistaken for an accelerometer zero error."""
    rng = np.random.default_rng(5)
    bias = np.array([0.1, -0.2, 0.05])
    tilt = math.radians(30.0)
    acc = G0_MPS2 * np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    cal = BootCalibration()
    for k in range(50):  # 2 s of swinging
        t = 0.04 * k
        cal.add(ImuSample(t, acc, bias + np.array([0.0, 1.5 * math.sin(8.0 * t), 0.0])))
        assert not cal.done
    t_rest = 0.04 * 50
    k = 0
    while not cal.done:
        cal.add(ImuSample(t_rest + 0.04 * k, acc, bias + 0.001 * rng.standard_normal(3)))
        k += 1
        assert k < 2 * CALIBRATION_S / 0.04 + 2
    assert 0.04 * k >= CALIBRATION_S  # one full still window
    assert cal.still and cal.late
    assert cal.gyro_bias_rps == pytest.approx(bias, abs=0.002)
    assert cal.acc_bias_mps2 == pytest.approx(np.zeros(3))  # the tilt stays a tilt
    # near level, what is left of 1 g is the zero error (as before)
    level = BootCalibration()
    err = np.array([0.3, -0.2, 0.4])
    for k in range(int(CALIBRATION_S / 0.04) + 2):
        level.add(ImuSample(0.04 * k, np.array([0.0, 0.0, G0_MPS2]) + err, bias))
    assert level.done and level.acc_bias_mps2 == pytest.approx(err, abs=1e-9)
