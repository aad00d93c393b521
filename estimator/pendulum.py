"""Pendulum-angle Kalman filter for the ground station: forward and lateral pendulum angles,
their rates and the gyro biases from both IMUs and the differential's encoders.

Pure logic (filterpy + numpy): samples with their sample time in, estimates out; no MuJoCo,
no Zenoh, no wall clock. It takes the telemetry the ground station receives (SB_IMU_PENDULUM,
SB_IMU_DIFFERENTIAL, SB_ENCODERS at 25 Hz each, through :class:`FilterBase`), runs its own boot
calibration (estimator.pendulum_inputs), and predicts through lost frames.

Model (an extended Kalman filter, ``filterpy.kalman.ExtendedKalmanFilter``; 20 states)::

    pitch, pitch', pitch''   forward swing of the differential box about the shaft (rad, /s, /s^2)
    roll, roll'              lean of the main shaft about the heading (rad, rad/s)
    yaw'                     heading rate (rad/s)
    beta, beta', beta''      shell rotation about the shaft, beta = q_fwd - pitch (rad, /s, /s^2)
    b_box[3], b_pend[3]      residual gyro biases after the boot calibration (rad/s)
    q_lat, q_lat'            lateral joint angle of the differential (rad, rad/s)
    a_pend[3]                the pendulum accelerometer's residual zero error (m/s^2)

Process: constant acceleration for pitch and beta, constant rate for roll and q_lat, random
walk for yaw rate, gyro biases and the pendulum accelerometer's zero error (which also takes
up its +-3 % sensitivity error slowly as the pendulum turns against the box; the box
accelerometer flies with the rover's stored six-position calibration when the ground station
has read it, estimator.pendulum_inputs.AccelCalibration); ``filterpy.common.
Q_continuous_white_noise`` spectral densities, exact for any gap, so a lost frame only means a
longer prediction.

Measurements:

* encoders (eq. 2.1-2.2, joint angles from pendulum_inputs.EncoderTracker):
  ``q_fwd = pitch + beta`` and ``q_lat`` (linear);
* box gyro: ``w_box + b_box`` with ``w_box = (c_p roll' + s_p c_r yaw', s_r yaw' - pitch',
  -s_p roll' + c_p c_r yaw')`` (the box is ``Rx(roll) Ry(-pitch)`` in the heading frame);
* pendulum gyro: ``Rx(q_lat)^T (w_box + q_lat' e_x) + b_pend``;
* both accelerometers, the specific force at the sensor (plus ``a_pend`` for the pendulum's)::

      f = R^T (a_c + g e_z) + alpha x r + w x (w x r)

  with the shell-centre acceleration of rolling without slip ``a_c = (R_s c_r beta'',
  v yaw', 0)``, ``v = R_s c_r (beta' + s_r yaw')`` in the heading frame (R_s the shell radius,
  yaw' v the centripetal term of a turn), and the swing's own tangential and centripetal
  acceleration at the sensor's lever arm ``r`` from the shell centre (``alpha`` the box's
  angular acceleration ``(0, -pitch'', 0)``, plus the lateral joint's for the pendulum IMU).
  The pendulum IMU's ``r`` turns with ``q_lat``.

Left out (small next to the sensors' own scale errors): the slope's vertical component of the
rolling acceleration, roll'' and q_lat'' in the lever-arm terms, shell slip.

Output: the truth's forward and lateral angles from pitch, roll and q_lat
(pendulum_inputs.angles_from_box); forward rate = pitch', lateral rate = roll' + q_lat'.

Constants: shell radius 0.25 m (thesis table 4.1); sensor lever arms from the IMU mounting
(sim/models/rover.xml sites ``imu_differential`` (0.03, 0, 0.02) m on the box and
``imu_pendulum`` (0, 0.02, -0.12) m on the pendulum, from the shaft centre).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import ExtendedKalmanFilter

from estimator.pendulum_inputs import (
    G0_MPS2,
    AccelCalibration,
    FilterBase,
    ImuSample,
    PendulumEstimate,
    angles_from_box,
    box_from_up,
    rot_x,
)
from hardware.rover import SHELL_RADIUS_M

R_BOX_IMU_M = (0.03, 0.0, 0.02)  # box IMU from the shell centre, box frame (rover.xml)
R_PEND_IMU_M = (0.0, 0.02, -0.12)  # pendulum IMU from the shell centre, pendulum frame

(TH, THD, THDD, PH, PHD, PSD, BE, BED, BEDD) = range(9)
BD, BP, QL, QLD, AP = 9, 12, 15, 16, 17
N_STATES = 20
_JAC_EPS = 1e-6
RESET_AFTER = 50  # accelerometer samples in a row beyond the gate before a restart (1 s)


@dataclass(frozen=True)
class KalmanParams:
    """Noise model of :class:`PendulumKalman` (tuned on the seeds named in
    spherebench.bench.estimator.TUNING_SEEDS). Process spectral densities: ``q_pitch_jerk``
    and ``q_beta_jerk`` (rad^2/s^5), ``q_roll_acc`` and ``q_lat_acc`` (rad^2/s^3),
    ``q_yaw_acc`` (rad^2/s^3), ``q_bias`` (rad^2/s^3, gyro bias random walk). Measurement
    standard deviations: ``gyro_sigma_rps`` (rad/s: white noise plus the +-3 % scale errors at
    typical rates), ``acc_box_sigma_mps2`` / ``acc_pend_sigma_mps2`` (m/s^2: noise, contact
    vibration, unmodelled terms), ``encoder_sigma_rad`` (rad). ``gate_sigma``: an
    accelerometer sample whose normalised innovation exceeds it is skipped (a bump)."""

    q_pitch_jerk: float = 2000.0
    q_beta_jerk: float = 1000.0
    q_roll_acc: float = 0.5
    q_lat_acc: float = 50.0
    q_yaw_acc: float = 5.0
    q_bias: float = 1e-8
    q_pend_acc_bias: float = 2.5e-4
    gyro_sigma_rps: float = 0.01
    acc_box_sigma_mps2: float = 1.0
    acc_pend_sigma_mps2: float = 0.7
    encoder_sigma_rad: float = 1e-4
    gate_sigma: float = 6.0
    bias_sigma_rps: float = 0.005
    acc_adapt: float = 1.0
    pend_acc_bias_sigma_mps2: float = 0.3


def _transition(dt: float) -> np.ndarray:
    """State transition over ``dt`` (s)."""
    f = np.eye(N_STATES)
    for i in (TH, BE):
        f[i, i + 1] = f[i + 1, i + 2] = dt
        f[i, i + 2] = 0.5 * dt * dt
    f[PH, PHD] = dt
    f[QL, QLD] = dt
    return f


@lru_cache(maxsize=256)
def _process_noise(dt: float, p: KalmanParams) -> np.ndarray:
    """Process noise over ``dt`` (s), continuous white noise integrated exactly. Cached (read
    only): telemetry steps take a few distinct values (whole ms), and four filterpy
    Q_continuous_white_noise + scipy block_diag calls per predict were most of a replay's time."""
    q = np.zeros((N_STATES, N_STATES))
    q[TH : TH + 3, TH : TH + 3] = Q_continuous_white_noise(3, dt, p.q_pitch_jerk)
    q[BE : BE + 3, BE : BE + 3] = Q_continuous_white_noise(3, dt, p.q_beta_jerk)
    q[PH : PH + 2, PH : PH + 2] = Q_continuous_white_noise(2, dt, p.q_roll_acc)
    q[QL : QL + 2, QL : QL + 2] = Q_continuous_white_noise(2, dt, p.q_lat_acc)
    q[PSD, PSD] = p.q_yaw_acc * dt
    for i in range(BD, BD + 6):
        q[i, i] = p.q_bias * dt
    for i in range(AP, AP + 3):
        q[i, i] = p.q_pend_acc_bias * dt
    q.setflags(write=False)
    return q


def _cross(a: tuple, b: tuple) -> tuple:
    """Cross product of two 3-tuples of equal-shape arrays."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def imu_model(x: np.ndarray, pendulum: bool) -> np.ndarray:
    """Predicted (gyro rad/s, specific force m/s^2) of one IMU, (6, m) for states ``x``
    (17, m): the measurement function of the filter, vectorised over state columns."""
    th, thd, thdd, ph, phd, psd = x[TH], x[THD], x[THDD], x[PH], x[PHD], x[PSD]
    cth, sth, cph, sph = np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    w = (cth * phd + sth * cph * psd, sph * psd - thd, -sth * phd + cth * cph * psd)
    v = SHELL_RADIUS_M * cph * (x[BED] + sph * psd)
    ax, ay, az = SHELL_RADIUS_M * cph * x[BEDD], v * psd, G0_MPS2
    # R^T (a_c + g e_z) with R = Rx(roll) Ry(-pitch): Ry(pitch) Rx(-roll)
    vy, vz = cph * ay + sph * az, -sph * ay + cph * az
    grav = (cth * ax + sth * vz, vy, -sth * ax + cth * vz)
    alpha = (0.0 * th, -thdd, 0.0 * th)
    if pendulum:
        ql, qld = x[QL], x[QLD]
        cq, sq = np.cos(ql), np.sin(ql)
        px, py, pz = R_PEND_IMU_M
        r = (px + 0.0 * ql, cq * py - sq * pz, sq * py + cq * pz)  # Rx(q_lat) r_p
        w = (w[0] + qld, w[1], w[2])
        wq = _cross(w, (qld, 0.0 * ql, 0.0 * ql))
        alpha = (alpha[0] + wq[0], alpha[1] + wq[1], alpha[2] + wq[2])
    else:
        r = tuple(c + 0.0 * th for c in R_BOX_IMU_M)
    t1, wr = _cross(alpha, r), _cross(w, r)
    t2 = _cross(w, wr)
    f = tuple(grav[k] + t1[k] + t2[k] for k in range(3))
    if pendulum:  # into the pendulum frame: Rx(-q_lat)
        w = (w[0], cq * w[1] + sq * w[2], -sq * w[1] + cq * w[2])
        f = (f[0], cq * f[1] + sq * f[2], -sq * f[1] + cq * f[2])
        b = BP
        f = (f[0] + x[AP], f[1] + x[AP + 1], f[2] + x[AP + 2])
    else:
        b = BD
    return np.array([w[0] + x[b], w[1] + x[b + 1], w[2] + x[b + 2], f[0], f[1], f[2]])


def _jacobian(x: np.ndarray, pendulum: bool) -> tuple[np.ndarray, np.ndarray]:
    """(h(x), dh/dx) by forward differences, all columns in one vectorised evaluation."""
    cols = np.repeat(x.reshape(-1, 1), N_STATES + 1, axis=1)
    cols[np.arange(N_STATES), np.arange(1, N_STATES + 1)] += _JAC_EPS
    h = imu_model(cols, pendulum)
    return h[:, 0], (h[:, 1:] - h[:, :1]) / _JAC_EPS


class PendulumKalman(FilterBase):
    """The pendulum-angle EKF (see the module docstring); implements
    pendulum_inputs.PendulumFilter. Sample times must not go backwards by more than
    ``late_s``: a sample up to that much older than the filter is applied at the filter's time,
    an older one is dropped (counted in ``dropped``)."""

    def __init__(
        self,
        params: KalmanParams | None = None,
        late_s: float = 0.05,
        box_accel: AccelCalibration | None = None,
    ) -> None:
        super().__init__(box_accel)
        self.params = params or KalmanParams()
        self.late_s = late_s
        self.dropped = 0
        self.gated = 0
        self.t_s: float | None = None
        p = self.params
        ekf = ExtendedKalmanFilter(dim_x=N_STATES, dim_z=6)
        ekf.x = np.zeros((N_STATES, 1))
        self._p0 = np.diag(
            [0.02**2, 0.05**2, 1.0, 0.02**2, 0.05**2, 0.05**2, 1.0, 0.2**2, 1.0]
            + [self.params.bias_sigma_rps**2] * 6
            + [0.01**2, 0.05**2]
            + [self.params.pend_acc_bias_sigma_mps2**2] * 3
        )
        ekf.P = self._p0.copy()
        self.resets = 0
        self._bad = 0
        self.ekf = ekf
        g2, ab, ap = p.gyro_sigma_rps**2, p.acc_box_sigma_mps2**2, p.acc_pend_sigma_mps2**2
        self._r_box = np.diag([g2] * 3 + [ab] * 3)
        self._r_pend = np.diag([g2] * 3 + [ap] * 3)
        self._r_enc = np.diag([p.encoder_sigma_rad**2] * 2)
        self._h_enc = np.zeros((2, N_STATES))
        self._h_enc[0, TH] = self._h_enc[0, BE] = self._h_enc[1, QL] = 1.0

    def _advance(self, t_s: float) -> bool:
        """Predict to ``t_s``; False when the sample is too late to use."""
        if self.t_s is None:
            self.t_s = t_s
            return True
        dt = t_s - self.t_s
        if dt < -self.late_s:
            self.dropped += 1
            return False
        if dt > 0.0:
            self.ekf.F = _transition(dt)
            self.ekf.Q = _process_noise(dt, self.params)
            self.ekf.predict()
            self.t_s = t_s
        return True

    def _start(self, s: ImuSample, pendulum: bool) -> None:
        """First sample after the boot calibration: the box's tilt from this sample's specific
        force (the pendulum IMU's turned into the box by the encoders' lateral joint angle).
        Both calibrations came from a still window (BootCalibration waits for one), so the
        tilt and the gyro biases start with their at-rest uncertainties."""
        ekf = self.ekf
        up = rot_x(self.lateral_joint_rad) @ s.acc_mps2 if pendulum else s.acc_mps2
        pitch, roll = box_from_up(up)
        ekf.x[TH, 0], ekf.x[PH, 0] = pitch, roll
        ekf.P[TH, TH] = ekf.P[PH, PH] = 0.02**2
        for b in (BD, BP):
            for k in range(3):
                ekf.P[b + k, b + k] = self.params.bias_sigma_rps**2

    def _imu(self, s: ImuSample, pendulum: bool) -> None:
        if self.t_s is None:
            self._start(s, pendulum)
        if not self._advance(s.t_s):
            return
        ekf = self.ekf
        x = ekf.x[:, 0]
        h, jac = _jacobian(x, pendulum)
        z = np.concatenate([s.gyro_rps, s.acc_mps2])
        r = self._r_pend if pendulum else self._r_box
        # adaptive accelerometer noise: |f| away from g means accelerations the model may miss
        # (bumps, contact chatter, a tumble); a large normalised innovation scales R up so the
        # sample still counts, less (a soft gate: a hard one locks out after a big error)
        r = r.copy()
        dep = abs(float(np.linalg.norm(s.acc_mps2)) - G0_MPS2)
        r[3:, 3:] *= 1.0 + (self.params.acc_adapt * dep) ** 2
        s_mat = jac @ ekf.P @ jac.T + r
        nu = z - h
        d2 = float(nu[3:] @ np.linalg.solve(s_mat[3:, 3:], nu[3:]))
        limit = 3 * self.params.gate_sigma**2
        if d2 > limit:
            self.gated += 1
            self._bad += 1
            r[3:, 3:] *= d2 / limit
        else:
            self._bad = 0
        try:
            ekf.update(z.reshape(-1, 1), lambda _x: jac, lambda _x: h.reshape(-1, 1), R=r)
        except np.linalg.LinAlgError:
            self._bad = RESET_AFTER
        if self._bad >= RESET_AFTER or not np.all(np.isfinite(ekf.x)):
            self._reset(s, pendulum)

    def _reset(self, s: ImuSample, pendulum: bool) -> None:
        """Lost lock (RESET_AFTER accelerometer samples in a row far outside their expected
        spread, e.g. through a tumble, or a numerical failure): restart the attitude from this
        sample's specific force with the start-up uncertainties, keep the gyro biases."""
        ekf, keep = self.ekf, np.r_[BD : BD + 6, AP : AP + 3]
        bias = ekf.x[keep, 0].copy() if np.all(np.isfinite(ekf.x[keep])) else np.zeros(9)
        p_bias = ekf.P[np.ix_(keep, keep)].copy()
        ekf.x = np.zeros((N_STATES, 1))
        ekf.x[keep, 0] = bias
        ekf.x[QL, 0] = self.lateral_joint_rad
        ekf.P = self._p0.copy()
        if np.all(np.isfinite(p_bias)):
            ekf.P[np.ix_(keep, keep)] = p_bias
        up = rot_x(self.lateral_joint_rad) @ s.acc_mps2 if pendulum else s.acc_mps2
        ekf.x[TH, 0], ekf.x[PH, 0] = box_from_up(up)
        ekf.P[TH, TH] = ekf.P[PH, PH] = 0.2**2
        self._bad = 0
        self.resets += 1

    def _recalibrated(self) -> None:
        """The stored calibration arrived after the start: what the filter learnt of the tilt
        and the pendulum accelerometer's zero error came from the uncalibrated readings, so
        both go back to their start-up uncertainty (the calibrated readings then set them)."""
        if self.t_s is None:
            return
        ekf, p = self.ekf, self.params
        ekf.x[AP : AP + 3, 0] = 0.0
        for i in (TH, PH):
            ekf.P[i, :] = ekf.P[:, i] = 0.0
            ekf.P[i, i] = 0.05**2
        for i in range(AP, AP + 3):
            ekf.P[i, :] = ekf.P[:, i] = 0.0
            ekf.P[i, i] = p.pend_acc_bias_sigma_mps2**2

    def _pendulum(self, s: ImuSample) -> None:
        self._imu(s, pendulum=True)

    def _differential(self, s: ImuSample) -> None:
        self._imu(s, pendulum=False)

    def _encoders(self, t_s: float, forward_joint: float, lateral_joint: float) -> None:
        if not self._advance(t_s):
            return
        h = self._h_enc
        self.ekf.update(
            np.array([[forward_joint], [lateral_joint]]),
            lambda _x: h,
            lambda x: h @ x,
            R=self._r_enc,
        )

    def state_at(self, t_s: float) -> np.ndarray:
        """The state (17,) predicted to ``t_s`` (s) without changing the filter."""
        x = self.ekf.x[:, 0]
        if self.t_s is None or t_s <= self.t_s:
            return x.copy()
        return _transition(t_s - self.t_s) @ x

    def estimate(self, t_s: float) -> PendulumEstimate | None:
        """The estimate at ``t_s`` (s), predicted from the last sample; None before the boot
        calibration is done."""
        if self.t_s is None:
            return None
        x = self.state_at(t_s)
        fwd, lat = angles_from_box(float(x[TH]), float(x[PH]), float(x[QL]))
        return PendulumEstimate(t_s, fwd, lat, float(x[THD]), float(x[PHD] + x[QLD]))

    @property
    def gyro_bias_rps(self) -> tuple[np.ndarray, np.ndarray]:
        """Total gyro offsets (boot calibration + the filter's residual), box and pendulum,
        rad/s."""
        x = self.ekf.x[:, 0]
        return (
            self.cal_differential.gyro_bias_rps + x[BD : BD + 3],  # type: ignore[operator]
            self.cal_pendulum.gyro_bias_rps + x[BP : BP + 3],  # type: ignore[operator]
        )
