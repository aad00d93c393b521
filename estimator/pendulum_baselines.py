"""Baseline pendulum-angle filters on the same telemetry as estimator.pendulum: Madgwick and
Mahony from the ``ahrs`` package, and a complementary filter.

Pure logic; each implements pendulum_inputs.PendulumFilter with the same front end (boot
calibration of the IMU offsets, encoder unwrapping). Their best honest use here: they track the
attitude of the differential box (its IMU sits 4 cm from the shell centre, the pendulum IMU
0.12 m below it where the swing's own accelerations dominate) from its calibrated gyro and
accelerometer, taking the accelerometer as gravity (a plain tilt filter: no compensation of the
rolling or swing accelerations, which is the point of the comparison). The pendulum's angles
then follow from the box's tilt and the encoders' lateral joint angle through the same geometry
as the Kalman filter and the truth (pendulum_inputs.angles_from_box). Between samples the
attitude is held.

Gains (chosen on the tuning seeds of spherebench.bench.estimator.TUNING_SEEDS, the best of a
small grid each): Madgwick ``gain`` (beta, rad/s), Mahony ``k_P`` (1/s) and ``k_I`` (1/s^2),
complementary ``tau_s`` (s).
"""

from __future__ import annotations

import math

import numpy as np
from ahrs.filters import Madgwick, Mahony

from estimator.pendulum_inputs import (
    FilterBase,
    ImuSample,
    PendulumEstimate,
    angles_from_box,
    box_from_up,
)

MADGWICK_GAIN = 0.005
MAHONY_KP = 0.1
MAHONY_KI = 0.001
COMPLEMENTARY_TAU_S = 10.0


def _dcm_up(q: np.ndarray) -> np.ndarray:
    """World up in the sensor frame from an ``ahrs`` quaternion [w, x, y, z]: the third row of
    its rotation matrix (what both filters compare the accelerometer with)."""
    w, x, y, z = q
    return np.array([2.0 * (x * z - w * y), 2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)])


class _TiltBaseline(FilterBase):
    """Shared part: a box attitude updated on each box-IMU sample, read out as angles."""

    def __init__(self) -> None:
        super().__init__()
        self.t_s: float | None = None
        self._pitch = self._roll = 0.0
        self._rates = (0.0, 0.0)
        self._lat_prev: tuple[float, float] | None = None
        self._lat_rate = 0.0

    def _differential(self, s: ImuSample) -> None:
        dt = 0.0 if self.t_s is None else s.t_s - self.t_s
        if dt < 0.0:
            return
        self.t_s = s.t_s
        self._step(s, dt)
        # pitch rate from the gyro: the box turns about -y with the swing
        self._rates = (-float(s.gyro_rps[1]), float(s.gyro_rps[0]))

    def _encoders(self, t_s: float, forward_joint: float, lateral_joint: float) -> None:
        if self._lat_prev is not None and t_s > self._lat_prev[0]:
            self._lat_rate = (lateral_joint - self._lat_prev[1]) / (t_s - self._lat_prev[0])
        self._lat_prev = (t_s, lateral_joint)

    def _step(self, s: ImuSample, dt: float) -> None:
        raise NotImplementedError

    def estimate(self, t_s: float) -> PendulumEstimate | None:
        """The estimate at ``t_s`` (s): the last attitude (held); None before calibration."""
        if self.t_s is None:
            return None
        fwd, lat = angles_from_box(self._pitch, self._roll, self.lateral_joint_rad)
        return PendulumEstimate(t_s, fwd, lat, self._rates[0], self._rates[1] + self._lat_rate)


class _AhrsBaseline(_TiltBaseline):
    def __init__(self) -> None:
        super().__init__()
        self.q: np.ndarray | None = None

    def _start(self, s: ImuSample) -> None:
        # initial attitude: level in yaw, tilt from the first accelerometer sample
        pitch, roll = box_from_up(s.acc_mps2)
        half_r, half_p = 0.5 * roll, 0.5 * pitch
        qr = np.array([math.cos(half_r), math.sin(half_r), 0.0, 0.0])
        qp = np.array([math.cos(half_p), 0.0, math.sin(half_p), 0.0])
        # q such that its DCM's third row is up = Ry(pitch) Rx(-roll) e_z: R = Rx(roll) Ry(-pitch)
        w1, x1, _, _ = qr
        w2, _, y2, _ = qp
        self.q = np.array([w1 * w2, x1 * w2, -w1 * y2, -x1 * y2])
        self.q /= np.linalg.norm(self.q)

    def _update(self, s: ImuSample, dt: float) -> np.ndarray:
        raise NotImplementedError

    def _step(self, s: ImuSample, dt: float) -> None:
        if self.q is None:
            self._start(s)
        elif dt > 0.0:
            self.q = self._update(s, dt)
        self._pitch, self._roll = box_from_up(_dcm_up(self.q))  # type: ignore[arg-type]


class MadgwickBaseline(_AhrsBaseline):
    """``ahrs.filters.Madgwick`` (IMU form, gradient-descent tilt correction) on the box IMU;
    ``gain`` is Madgwick's beta (rad/s)."""

    def __init__(self, gain: float = MADGWICK_GAIN) -> None:
        super().__init__()
        self.filter = Madgwick(gain=gain, frequency=25.0)

    def _update(self, s: ImuSample, dt: float) -> np.ndarray:
        return self.filter.updateIMU(self.q, gyr=s.gyro_rps, acc=s.acc_mps2, dt=dt)


class MahonyBaseline(_AhrsBaseline):
    """``ahrs.filters.Mahony`` (explicit complementary filter with gyro-bias integral) on the
    box IMU; ``k_p`` (1/s), ``k_i`` (1/s^2)."""

    def __init__(self, k_p: float = MAHONY_KP, k_i: float = MAHONY_KI) -> None:
        super().__init__()
        self.filter = Mahony(k_P=k_p, k_I=k_i, frequency=25.0)

    def _update(self, s: ImuSample, dt: float) -> np.ndarray:
        return self.filter.updateIMU(self.q, gyr=s.gyro_rps, acc=s.acc_mps2, dt=dt)


class ComplementaryBaseline(_TiltBaseline):
    """A complementary filter on the box's pitch and roll: gyro integration (Euler-angle
    kinematics of ``Rx(roll) Ry(-pitch)``, so turning does not leak into the tilt), pulled
    towards the accelerometer's tilt with time constant ``tau_s`` (s)."""

    def __init__(self, tau_s: float = COMPLEMENTARY_TAU_S) -> None:
        super().__init__()
        self.tau_s = tau_s
        self._started = False

    def _step(self, s: ImuSample, dt: float) -> None:
        acc_pitch, acc_roll = box_from_up(s.acc_mps2)
        if not self._started:
            self._pitch, self._roll, self._started = acc_pitch, acc_roll, True
            return
        gx, gy, gz = s.gyro_rps
        cp, sp = math.cos(self._pitch), math.sin(self._pitch)
        # invert w = (c_p roll' + s_p c_r yaw', s_r yaw' - pitch', -s_p roll' + c_p c_r yaw')
        roll_rate = cp * gx - sp * gz
        yaw_c = sp * gx + cp * gz  # = c_r yaw'
        pitch_rate = math.tan(self._roll) * yaw_c - gy
        k = dt / (self.tau_s + dt)
        self._pitch += pitch_rate * dt
        self._roll += roll_rate * dt
        self._pitch += k * (acc_pitch - self._pitch)
        self._roll += k * (acc_roll - self._roll)
