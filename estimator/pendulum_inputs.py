"""Raw SB_* telemetry to SI values, the boot calibration and the pendulum geometry shared by
every pendulum-angle filter (estimator.pendulum, estimator.pendulum_baselines).

Pure: numbers in, numbers out; no MuJoCo, no Zenoh, no wall clock.

Scaling (protocol/spherebench.xml): MPU-6050 at AFS_SEL = 1 (8192 LSB/g) and FS_SEL = 1
(65.5 LSB/(deg/s)); HEDL 5540 encoders, 2000 counts per motor turn, through the 81:1 GP 42 C
and the differential, ``motor1 = 81 (forward + lateral)``, ``motor2 = 81 (forward - lateral)``
(thesis eq. 2.1-2.2, sim/models/rover.xml). Sample times are ``time_boot_ms`` / 1000 (the
firmware's clock starts with the twin's, at t = 0).

Geometry (the twin's ground truth, sim/twin.py ``assembly_angles``): the differential box turns
about the main shaft (its y axis) with the pendulum's forward swing; the pendulum hangs from the
box through the lateral joint (about the box's x axis). In the heading frame (x forward
horizontal, y left, z up) the box is ``Rx(roll) Ry(-pitch)``: ``pitch`` is the forward swing
and ``roll`` the lean of the main shaft. World "up" seen by the box is then
``u = (sin pitch cos roll, sin roll, cos pitch cos roll)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from hardware import rover as hw
from hardware.rover import ACCEL_LSB_PER_G, G0_MPS2, GEAR_RATIO, GYRO_LSB_PER_DPS

ENCODER_COUNTS_PER_TURN = float(hw.ENCODER_COUNTS_PER_TURN)
CALIBRATION_S = 0.5  # still window for the offsets, s (inside the firmware's own 1 s at rest)

_ACC_SCALE = G0_MPS2 / ACCEL_LSB_PER_G  # m/s^2 per LSB
_GYRO_SCALE = math.radians(1.0) / GYRO_LSB_PER_DPS  # rad/s per LSB
_JOINT_PER_COUNT = 2.0 * math.pi / ENCODER_COUNTS_PER_TURN / GEAR_RATIO  # joint rad per count


class PendulumEstimate(NamedTuple):
    """A pendulum-angle estimate at ``t_s`` (s): forward and lateral angles of the pendulum
    assembly from the downward vertical (rad, as the twin's truth defines them) and their rates
    (rad/s)."""

    t_s: float
    forward_rad: float
    lateral_rad: float
    forward_rate_rps: float
    lateral_rate_rps: float


class ImuSample(NamedTuple):
    """One IMU sample in SI: time (s), specific force (m/s^2) and angular rate (rad/s), each a
    length-3 array in the sensor frame."""

    t_s: float
    acc_mps2: np.ndarray
    gyro_rps: np.ndarray


def sample_time_s(time_boot_ms: int) -> float:
    """Sample time (s) of a message's ``time_boot_ms`` (ms since the firmware booted)."""
    return time_boot_ms * 1e-3


def imu_from_message(msg: Any) -> ImuSample:
    """SI sample from a decoded SB_IMU_PENDULUM / SB_IMU_DIFFERENTIAL message (raw LSB)."""
    acc = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=np.float64) * _ACC_SCALE
    gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=np.float64) * _GYRO_SCALE
    return ImuSample(sample_time_s(msg.time_boot_ms), acc, gyro)


def _wrap_int32(d: int) -> int:
    """A difference of free-running int32 counters, correct across the wrap."""
    return (d + 2**31) % 2**32 - 2**31


class EncoderTracker:
    """Joint angles from the two wrapping int32 motor counters (eq. 2.1-2.2).

    The forward joint angle is counted from the first sample (the counters grow without bound
    as the shell rolls; the offset is absorbed by the filters), the lateral joint angle is
    absolute: ``(motor1 - motor2) / (2 * 81)`` in joint turns, zero when the pendulum hangs in
    the box's plane at power-up (the firmware's convention)."""

    def __init__(self) -> None:
        self._first: tuple[int, int] | None = None
        self._acc = [0, 0]
        self._last = (0, 0)

    def update(self, counts1: int, counts2: int) -> tuple[float, float]:
        """(forward joint angle since the first sample, lateral joint angle), rad."""
        if self._first is None:
            self._first = self._last = (counts1, counts2)
        self._acc[0] += _wrap_int32(counts1 - self._last[0])
        self._acc[1] += _wrap_int32(counts2 - self._last[1])
        self._last = (counts1, counts2)
        forward = 0.5 * (self._acc[0] + self._acc[1]) * _JOINT_PER_COUNT
        lateral = 0.5 * _wrap_int32(counts1 - counts2) * _JOINT_PER_COUNT
        return forward, lateral


REST_GYRO_STD_RPS = 0.01
"""Largest per-axis standard deviation of the gyro (rad/s) over a window that counts as the
rover at rest, for a late calibration (noise alone: about 0.002 rad/s at 25 Hz)."""
LEVEL_TILT_RAD = math.radians(5.0)
"""Boot windows tilted less than this are taken as level: the MPU-6050's +-50 mg X/Y zero-g
error alone tilts the reading by up to 2.9 deg."""
REST_GYRO_STEP_RPS = math.radians(1.0)
"""A sample whose gyro departs from the window's first by more than this restarts it (the
firmware's CAL_GYR_TOL; the MPU-6050's noise is 0.04 deg/s rms at 44 Hz)."""
REST_ACC_STEP_MPS2 = 0.3
"""Likewise for the specific force, m/s^2 (the firmware's 30 mg CAL_ACC_TOL)."""
REST_ACC_TOL = 0.2
"""Largest relative departure of the mean specific force's magnitude from 1 g at rest (the
MPU-6050's +-3 % scale and its +-80 mg Z zero error together reach 11 %; 10 % missed a
real unit's rest)."""


ACCEL_CALIBRATION_PARAMS = (
    *("ACC_OFF_X", "ACC_OFF_Y", "ACC_OFF_Z"),
    *("ACC_SCL_X", "ACC_SCL_Y", "ACC_SCL_Z"),
)
"""The firmware parameters of the box accelerometer's stored six-position calibration (offsets
m/s^2, sensitivities as fractions of 1), as PARAM_VALUE names them."""


@dataclass(frozen=True)
class AccelCalibration:
    """A box accelerometer's stored six-position calibration (the one the firmware flies
    with, parameters ACCEL_CALIBRATION_PARAMS): zero-g offsets (m/s^2) and sensitivities
    (fraction of 1), sensor frame. ``apply`` maps a reading to specific force as the firmware
    does (firmware/src/rc_estimator.c): ``(raw - offset) / scale``."""

    offset_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        vals = (*self.offset_mps2, *self.scale)
        if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"accelerometer calibration: six finite values needed, got {vals}")
        if not all(0.5 < v < 1.5 for v in self.scale):
            raise ValueError(
                f"accelerometer calibration: sensitivities {self.scale} are not near 1 "
                "(ACC_SCL_* is a fraction of 1; the MPU-6050's tolerance is +-3 %)"
            )

    @classmethod
    def from_params(cls, params: dict[str, float]) -> AccelCalibration | None:
        """The calibration from firmware parameters by MAVLink name (ACCEL_CALIBRATION_PARAMS),
        None while any of the six is missing."""
        if not all(k in params for k in ACCEL_CALIBRATION_PARAMS):
            return None
        v = [float(params[k]) for k in ACCEL_CALIBRATION_PARAMS]
        return cls((v[0], v[1], v[2]), (v[3], v[4], v[5]))

    def apply(self, acc_mps2: np.ndarray) -> np.ndarray:
        """Specific force (m/s^2) from a raw reading (m/s^2), both sensor frame."""
        return (np.asarray(acc_mps2, float) - self.offset_mps2) / np.asarray(self.scale)


@dataclass
class BootCalibration:
    """Offsets of one IMU from ``window_s`` seconds of samples with the rover at rest: the
    mean gyro reading is the zero-rate offset (rad/s); when the window reads level (within
    LEVEL_TILT_RAD) the mean specific force minus 1 g on +z is the accelerometer zero error
    (m/s^2; the MPU-6050's +-50 mg is 3 deg of tilt), and when it reads tilted (a rover booted
    on a slope, resting held by its motors) no zero error is taken, the tilt being real.

    The window is the first ``window_s`` after boot in which the rover is still (gyro steady
    within REST_GYRO_STD_RPS, specific force within REST_ACC_TOL of 1 g): a rover booted with
    no hand on a slope rolls to its rest first, and the firmware waits for it as well. A ground
    station that joins a rover already running takes its first still window (``late`` is True:
    it began after the boot window)."""

    window_s: float = CALIBRATION_S
    late: bool = False
    _acc: list[np.ndarray] = field(default_factory=list)
    _gyro: list[np.ndarray] = field(default_factory=list)
    _t0: float | None = None
    gyro_bias_rps: np.ndarray | None = None
    acc_bias_mps2: np.ndarray | None = None
    gyro_std_rps: np.ndarray | None = None  # per-axis spread over the window, rad/s
    rest_acc_mps2: np.ndarray | None = None  # a tilted still window's mean, until trimmed
    mean_acc_mps2: np.ndarray | None = None  # the still window's mean specific force, m/s^2
    window_span_s: tuple[float, float] | None = None  # the still window's (start, end), s

    @property
    def done(self) -> bool:
        """True once the window has passed and the offsets are known."""
        return self.gyro_bias_rps is not None

    def add(self, s: ImuSample) -> bool:
        """Take one sample; returns ``done``. Samples after the window are ignored."""
        if self.done:
            return True
        if self._t0 is None:
            # the boot window runs from boot (t = 0); joined later: from the first sample
            self.late = s.t_s >= self.window_s
            self._t0 = s.t_s if self.late else 0.0
        if s.t_s < self._t0 + self.window_s:
            if self._gyro and self._moved(s):  # the window restarts at any motion, as the
                self.late = True  # firmware's own calibration does (a sliding window)
                self._t0, self._acc, self._gyro = s.t_s, [s.acc_mps2], [s.gyro_rps]
                return False
            self._acc.append(s.acc_mps2)
            self._gyro.append(s.gyro_rps)
            return False
        if self._gyro and self._at_rest():
            self.gyro_bias_rps = np.mean(self._gyro, axis=0)
            self.gyro_std_rps = np.std(self._gyro, axis=0)
            mean_acc = np.mean(self._acc, axis=0)
            self.mean_acc_mps2 = mean_acc
            self.window_span_s = (self._t0, s.t_s)
            tilt = math.acos(max(-1.0, min(1.0, mean_acc[2] / float(np.linalg.norm(mean_acc)))))
            if tilt < LEVEL_TILT_RAD:
                # near level: what is left of 1 g on +z is the zero error (tilts below this
                # are within what the MPU-6050's zero-g errors alone can fake)
                self.acc_bias_mps2 = mean_acc - np.array([0.0, 0.0, G0_MPS2])
            else:
                # at rest but tilted (booted on a slope: the held rover rests with its centre
                # of mass over the contact): the tilt is real and cannot be told from a zero
                # error, so none is taken until the rover says how it is tilted (trim_to)
                self.acc_bias_mps2 = np.zeros(3)
                self.rest_acc_mps2 = mean_acc
            self._acc, self._gyro = [], []
            return True
        self.late = True  # moving (or nothing in the boot window): wait for a still window
        self._t0, self._acc, self._gyro = s.t_s, [s.acc_mps2], [s.gyro_rps]
        return False

    @property
    def still(self) -> bool:
        """True when the window's samples show the rover at rest (every gyro axis steady within
        REST_GYRO_STD_RPS): the offsets are then trustworthy. A window only completes at rest,
        so this holds whenever ``done`` does."""
        return self.gyro_std_rps is not None and bool(np.all(self.gyro_std_rps < REST_GYRO_STD_RPS))

    def _moved(self, s: ImuSample) -> bool:
        """Whether ``s`` departs from the window's first sample by more than rest allows."""
        dg = np.abs(s.gyro_rps - self._gyro[0])
        da = np.abs(s.acc_mps2 - self._acc[0])
        return bool(np.any(dg > REST_GYRO_STEP_RPS) or np.any(da > REST_ACC_STEP_MPS2))

    def _at_rest(self) -> bool:
        gyro_std = np.std(self._gyro, axis=0)
        g = float(np.linalg.norm(np.mean(self._acc, axis=0)))
        return bool(np.all(gyro_std < REST_GYRO_STD_RPS)) and abs(g / G0_MPS2 - 1) < REST_ACC_TOL

    def trim_to(self, expected_mps2: np.ndarray) -> None:
        """A tilted still window's zero error, now that the specific force it should have read
        is known (m/s^2, sensor frame): the reading's mean less that."""
        if self.rest_acc_mps2 is not None:
            self.acc_bias_mps2 = self.rest_acc_mps2 - np.asarray(expected_mps2, float)
            self.rest_acc_mps2 = None

    def correct(self, s: ImuSample) -> ImuSample:
        """The sample with the offsets removed (call once ``done``)."""
        return ImuSample(s.t_s, s.acc_mps2 - self.acc_bias_mps2, s.gyro_rps - self.gyro_bias_rps)  # type: ignore[operator]


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix about x by ``a`` (rad)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix about y by ``a`` (rad)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def angles_from_box(pitch: float, roll: float, lateral_joint: float) -> tuple[float, float]:
    """The truth's (forward, lateral) pendulum angles (rad) from the box's ``pitch`` (forward
    swing about the shaft), ``roll`` (shaft lean) and the encoders' ``lateral_joint`` angle,
    all rad: forward = the box's downward axis from the vertical in the forward-vertical plane,
    lateral = the pendulum's downward axis out of that plane (sim/twin.py)."""
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    forward = math.atan2(sp, cr * cp)
    # left component of the pendulum's downward axis, -(Rx(roll) Ry(-pitch) Rx(q) e_z)_y
    cq, sq = math.cos(lateral_joint), math.sin(lateral_joint)
    s_lat = cr * sq + sr * cp * cq
    return forward, math.asin(max(-1.0, min(1.0, s_lat)))


def box_from_angles(forward: float, lateral: float, lateral_joint: float) -> tuple[float, float]:
    """The box's (pitch, roll), rad, that ``angles_from_box`` maps to ``forward`` and
    ``lateral`` with the encoders' ``lateral_joint`` (rad): Newton's method on the two
    equations, from pitch = forward, roll = lateral - lateral_joint."""
    x = np.array([forward, lateral - lateral_joint])
    for _ in range(20):
        f0 = np.array(angles_from_box(x[0], x[1], lateral_joint)) - (forward, lateral)
        if float(np.max(np.abs(f0))) < 1e-10:
            break
        jac = np.empty((2, 2))
        for k in range(2):
            dx = np.zeros(2)
            dx[k] = 1e-6
            jac[:, k] = (
                np.array(angles_from_box(*(x + dx), lateral_joint)) - (forward, lateral) - f0
            ) / 1e-6
        x = x - np.linalg.solve(jac, f0)
    return float(x[0]), float(x[1])


def up_in_box(pitch: float, roll: float) -> np.ndarray:
    """World up (unit) in the box frame for the box's ``pitch`` and ``roll`` (rad): the
    inverse of ``box_from_up``."""
    return np.array(
        [math.cos(roll) * math.sin(pitch), math.sin(roll), math.cos(roll) * math.cos(pitch)]
    )


def box_from_up(up: np.ndarray) -> tuple[float, float]:
    """(pitch, roll) of the box (rad) from world up seen in the box frame (any length > 0)."""
    n = float(np.linalg.norm(up))
    ux, uy, uz = up / n
    return math.atan2(ux, uz), math.asin(max(-1.0, min(1.0, uy)))


class PendulumFilter(Protocol):
    """What every pendulum-angle filter offers: feed samples (SI, sensor frames, uncalibrated:
    the filter runs its own boot calibration) with their sample time in s, ask for the estimate
    at any time (it predicts through gaps)."""

    def on_imu_pendulum(self, t_s: float, acc_mps2: np.ndarray, gyro_rps: np.ndarray) -> None:
        """One pendulum-IMU sample: specific force (m/s^2), angular rate (rad/s)."""
        ...

    def on_imu_differential(self, t_s: float, acc_mps2: np.ndarray, gyro_rps: np.ndarray) -> None:
        """One differential-box IMU sample: specific force (m/s^2), angular rate (rad/s)."""
        ...

    def on_encoders(self, t_s: float, counts1: int, counts2: int) -> None:
        """One sample of both motor counters (raw int32 counts)."""
        ...

    def on_message(self, msg: Any) -> None:
        """A decoded pymavlink message; those the filter does not use are ignored."""
        ...

    def estimate(self, t_s: float) -> PendulumEstimate | None:
        """The estimate at ``t_s`` (s); None until the boot calibration is done."""
        ...


class FilterBase:
    """The shared front end: boot calibration of both IMUs, encoder unwrapping, message
    dispatch. Subclasses implement ``_pendulum``, ``_differential`` and ``_encoders`` on
    calibrated samples, and ``estimate``.

    ``box_accel``: the box accelerometer's stored calibration (the firmware's, AccelCalibration)
    when the ground station knows it; it is also taken from PARAM_VALUE messages naming
    ACCEL_CALIBRATION_PARAMS (the ground station asks the rover for them), at any time. With
    it the box's tilt at rest is trusted whatever the ground's slope, and the pendulum IMU's
    zero error is taken against the box at the shared still window. Without it the boot
    window's level test and the rover's first estimate (``trim_from_rover``) stand in."""

    def __init__(self, box_accel: AccelCalibration | None = None) -> None:
        self.cal_pendulum = BootCalibration()
        self.cal_differential = BootCalibration()
        self.encoders = EncoderTracker()
        self.lateral_joint_rad = 0.0
        self.t_encoders_s: float | None = None
        self._rover_calibrated = False
        self.box_accel: AccelCalibration | None = None
        self._params: dict[str, float] = {}
        self._lateral_at_rest: float | None = None
        if box_accel is not None:
            self.set_box_accel(box_accel)

    def set_box_accel(self, cal: AccelCalibration) -> None:
        """Use the box accelerometer's stored calibration from now on (see the class
        docstring); a boot calibration already done is redone on its stored window mean."""
        self.box_accel = cal
        self._trim_from_box()
        if self.calibrated:
            self._recalibrated()

    def _recalibrated(self) -> None:
        """The accelerometer zero errors changed while the filter runs (default: nothing)."""

    def _trim_from_box(self) -> None:
        """With the box calibrated: no zero error of its own beyond the stored one, and the
        pendulum IMU's zero error from the box's reading at their shared still window (the
        same specific force, turned by the lateral joint angle). Windows that do not overlap
        (the rover moved between them) leave the pendulum's as it is."""
        box, pend = self.cal_differential, self.cal_pendulum
        if self.box_accel is None or not box.done or box.mean_acc_mps2 is None:
            return
        box.acc_bias_mps2 = np.zeros(3)
        box.rest_acc_mps2 = None
        if not pend.done or pend.mean_acc_mps2 is None or self._lateral_at_rest is None:
            return
        (b0, b1), (p0, p1) = box.window_span_s, pend.window_span_s  # type: ignore[misc]
        if min(b1, p1) - max(b0, p0) <= 0.0:
            return
        f_box = self.box_accel.apply(box.mean_acc_mps2)
        pend.acc_bias_mps2 = pend.mean_acc_mps2 - rot_x(self._lateral_at_rest).T @ f_box
        pend.rest_acc_mps2 = None

    @property
    def calibrated(self) -> bool:
        """True once both IMUs' boot calibration is done."""
        return self.cal_pendulum.done and self.cal_differential.done

    def on_imu_pendulum(self, t_s: float, acc_mps2: np.ndarray, gyro_rps: np.ndarray) -> None:
        """One pendulum-IMU sample: specific force (m/s^2), angular rate (rad/s)."""
        s = ImuSample(t_s, np.asarray(acc_mps2, float), np.asarray(gyro_rps, float))
        was = self.calibrated
        if self.cal_pendulum.add(s) and self.calibrated:
            if not was:
                self._on_calibrated()
            self._pendulum(self.cal_pendulum.correct(s))

    def on_imu_differential(self, t_s: float, acc_mps2: np.ndarray, gyro_rps: np.ndarray) -> None:
        """One differential-box IMU sample: specific force (m/s^2), angular rate (rad/s)."""
        s = ImuSample(t_s, np.asarray(acc_mps2, float), np.asarray(gyro_rps, float))
        was = self.calibrated
        if self.cal_differential.add(s) and self.calibrated:
            if not was:
                self._on_calibrated()
            c = self.cal_differential.correct(s)
            if self.box_accel is not None:  # the stored calibration replaces the boot's zero
                c = ImuSample(c.t_s, self.box_accel.apply(s.acc_mps2), c.gyro_rps)
            self._differential(c)

    def _on_calibrated(self) -> None:
        """Both boot windows are done: note the lateral joint angle they rested at and take
        the zero errors against the calibrated box when it is known."""
        self._lateral_at_rest = self.lateral_joint_rad
        self._trim_from_box()

    def on_encoders(self, t_s: float, counts1: int, counts2: int) -> None:
        """One sample of both motor counters (raw int32 counts)."""
        q_f, q_l = self.encoders.update(int(counts1), int(counts2))
        self.lateral_joint_rad, self.t_encoders_s = q_l, t_s
        if self.calibrated:
            self._encoders(t_s, q_f, q_l)

    def on_message(self, msg: Any) -> None:
        """A decoded pymavlink message; those the filter does not use are ignored."""
        kind = msg.get_type()
        if kind == "SB_IMU_DIFFERENTIAL":
            s = imu_from_message(msg)
            self.on_imu_differential(s.t_s, s.acc_mps2, s.gyro_rps)
        elif kind == "SB_IMU_PENDULUM":
            s = imu_from_message(msg)
            self.on_imu_pendulum(s.t_s, s.acc_mps2, s.gyro_rps)
        elif kind == "SB_ENCODERS":
            self.on_encoders(sample_time_s(msg.time_boot_ms), msg.motor1, msg.motor2)
        elif kind == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            if name in ACCEL_CALIBRATION_PARAMS and self.box_accel is None:
                self._params[name] = float(msg.param_value)
                cal = AccelCalibration.from_params(self._params)
                if cal is not None:
                    self.set_box_accel(cal)
        elif kind == "SB_PENDULUM":
            # the core reports exactly 0, 0 until its calibration is done (its estimator has
            # not started); the first other estimate is taken on the rest it calibrated on
            if not self._rover_calibrated and (msg.forward != 0.0 or msg.lateral != 0.0):
                self._rover_calibrated = True
                self.trim_from_rover(msg.forward, msg.lateral, msg.lateral_joint)

    def trim_from_rover(self, forward: float, lateral: float, lateral_joint: float) -> None:
        """A boot on a slope leaves both IMUs' zero errors unknown (their still window was
        tilted); the rover's own estimate, from its stored accelerometer calibration, says how
        it rests (rad, SB_PENDULUM), and so what each IMU should have read. Used once, on the
        rover's first estimate after its calibration (it calibrates on the same rest, and
        the estimate is 0.1 s old at most)."""
        if self.box_accel is not None:
            return  # the calibrated box is the better reference (_trim_from_box)
        if self.cal_differential.rest_acc_mps2 is None and self.cal_pendulum.rest_acc_mps2 is None:
            return
        box = G0_MPS2 * up_in_box(*box_from_angles(forward, lateral, lateral_joint))
        self.cal_differential.trim_to(box)
        self.cal_pendulum.trim_to(rot_x(lateral_joint).T @ box)

    def _pendulum(self, s: ImuSample) -> None:
        """A calibrated pendulum-IMU sample (default: unused)."""

    def _differential(self, s: ImuSample) -> None:
        """A calibrated differential-box IMU sample (default: unused)."""

    def _encoders(self, t_s: float, forward_joint: float, lateral_joint: float) -> None:
        """Joint angles (rad) from the encoders (default: only the lateral one is kept)."""
