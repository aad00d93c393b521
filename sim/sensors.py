"""Virtual sensors of the twin: true values in, raw Arduino counts out.

Pure numpy, no MuJoCo, no I/O, no wall clock. The twin records *true* values at each sensor's
sample times and passes them here in batches of n rows. Each model keeps its state (bias random
walk, last sample time, RNG) between calls, and every call draws its randomness with a single
``standard_normal((n, k))`` call, so a run split into several calls gives exactly the same
output as one call with all rows. The caller passes one independent ``numpy.random.Generator``
per sensor instance (e.g. spawned from a ``SeedSequence``).

IMU (InvenSense MPU-6050, datasheet PS-MPU-6000A rev 3.4). For each axis, in deg/s or g:

    out = true * (1 + scale_error) + bias_turn_on + bias_walk(t) [+ g_sens * accel_g] + white

* full scale: gyro FS_SEL 0..3 = +-250/500/1000/2000 deg/s (131/65.5/32.8/16.4 LSB/(deg/s)),
  accel AFS_SEL 0..3 = +-2/4/8/16 g (16384/8192/4096/2048 LSB/g); here LSB = 32768 / range.
  Output is rounded to LSB and clipped to int16, which is how the part saturates.
* white noise: rate noise spectral density 0.005 deg/s/sqrt(Hz), accel 400 ug/sqrt(Hz);
  sigma = density * sqrt(bandwidth), bandwidth defaulting to Nyquist (rate / 2).
* turn-on offsets: gyro initial ZRO tolerance +-20 deg/s; accel zero-g offset +-50 mg (X, Y),
  +-80 mg (Z); drawn uniformly per axis at construction.
* sensitivity scale factor tolerance +-3 % (gyro and accel), drawn uniformly per axis.
* linear-acceleration sensitivity of the gyro 0.1 deg/s/g, applied axis by axis.
* bias instability as a random walk (deg/s/sqrt(s), mg/sqrt(s)), advanced by the time between
  consecutive samples; it is not in the datasheet and the defaults are modest guesses.

Encoder (Broadcom/Maxon HEDL 5540): 500 CPT, quadrature decoded -> 2000 counts per motor
turn. Exact and noise-free: counts = floor(angle / 2 pi * counts_per_turn).

ADC (ATmega2560, 10 bit, Vref 5.0 V, code = V / Vref * (2^bits - 1)): pack voltage through a
1/8 divider (+-1 % tolerance), pack current through an ACS712-30A (66 mV/A, 2.5 V at 0 A,
per-unit zero offset). Gaussian noise in LSB is added before rounding and clipping to
[0, 2^bits - 1]. Positive current is discharge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hardware import rover as hw

G0_M_S2 = hw.G0_MPS2  # standard gravity, m/s^2
GYRO_RANGES_DPS = (250.0, 500.0, 1000.0, 2000.0)  # MPU-6050 FS_SEL settings
ACCEL_RANGES_G = (2.0, 4.0, 8.0, 16.0)  # MPU-6050 AFS_SEL settings
_INT16_MIN, _INT16_MAX = -32768, 32767


def _fail(cls: str, field: str, allowed: str, value: object) -> None:
    raise ValueError(f"{cls}.{field} must be {allowed}, got {value!r}")


def _check_nonneg(cls: str, obj: object, *fields: str) -> None:
    for name in fields:
        v = getattr(obj, name)
        if not (math.isfinite(v) and v >= 0.0):
            _fail(cls, name, "a finite value >= 0", v)


def _rows(name: str, a: object, n: int | None, cols: int | None) -> np.ndarray:
    """Validate one input batch as float64 (n,) or (n, cols) with finite values."""
    arr = np.asarray(a, dtype=np.float64)
    if n is None:  # the time vector defines n
        if arr.ndim != 1:
            raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
        n = arr.shape[0]
    want = (n, cols) if cols else (n,)
    if arr.shape != want:
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


# --------------------------------------------------------------------------------------- IMU
_IMU_NONNEG = ("gyro_noise_density_dps_rthz", "accel_noise_density_ug_rthz", "gyro_bias_max_dps")
_IMU_NONNEG += ("gyro_bias_walk_dps_rts", "accel_bias_walk_mg_rts")


@dataclass(frozen=True)
class ImuSpec:
    rate_hz: float = 500.0  # sample rate, Hz
    gyro_range_dps: float = 500.0  # full scale, deg/s (FS_SEL=1, 65.5 LSB/(deg/s))
    accel_range_g: float = 4.0  # full scale, g (AFS_SEL=1, 8192 LSB/g)
    gyro_noise_density_dps_rthz: float = 0.005  # deg/s/sqrt(Hz)
    accel_noise_density_ug_rthz: float = 400.0  # micro-g/sqrt(Hz)
    bandwidth_hz: float | None = None  # noise bandwidth, Hz; None -> rate_hz / 2
    gyro_bias_max_dps: float = 20.0  # turn-on zero-rate offset, uniform +-, deg/s
    accel_bias_max_mg: tuple[float, float, float] = (50.0, 50.0, 80.0)  # zero-g X,Y,Z, mg
    gyro_bias_walk_dps_rts: float = 0.0005  # bias random walk, deg/s/sqrt(s)
    accel_bias_walk_mg_rts: float = 0.02  # bias random walk, mg/sqrt(s)
    g_sensitivity_dps_per_g: float = 0.1  # gyro linear-acceleration sensitivity, deg/s/g
    scale_error_max: float = 0.03  # per-axis sensitivity error, uniform +- (fraction)

    def __post_init__(self) -> None:
        c = "ImuSpec"
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            _fail(c, "rate_hz", "a finite value > 0", self.rate_hz)
        if self.gyro_range_dps not in GYRO_RANGES_DPS:
            _fail(c, "gyro_range_dps", f"one of {GYRO_RANGES_DPS}", self.gyro_range_dps)
        if self.accel_range_g not in ACCEL_RANGES_G:
            _fail(c, "accel_range_g", f"one of {ACCEL_RANGES_G}", self.accel_range_g)
        bw = self.bandwidth_hz
        if bw is not None and not (math.isfinite(bw) and bw > 0.0):
            _fail(c, "bandwidth_hz", "None or a finite value > 0", bw)
        _check_nonneg(c, self, *_IMU_NONNEG)
        ab = tuple(self.accel_bias_max_mg)
        if len(ab) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in ab):
            _fail(c, "accel_bias_max_mg", "three finite values >= 0 (X, Y, Z)", ab)
        if not math.isfinite(self.g_sensitivity_dps_per_g):
            _fail(c, "g_sensitivity_dps_per_g", "finite", self.g_sensitivity_dps_per_g)
        if not (0.0 <= self.scale_error_max < 1.0):
            _fail(c, "scale_error_max", "in [0, 1)", self.scale_error_max)

    @property
    def lsb_per_dps(self) -> float:
        return 32768.0 / self.gyro_range_dps

    @property
    def lsb_per_g(self) -> float:
        return 32768.0 / self.accel_range_g

    @property
    def noise_bandwidth_hz(self) -> float:
        return self.rate_hz / 2.0 if self.bandwidth_hz is None else self.bandwidth_hz

    @property
    def gyro_noise_sigma_dps(self) -> float:
        return self.gyro_noise_density_dps_rthz * math.sqrt(self.noise_bandwidth_hz)

    @property
    def accel_noise_sigma_g(self) -> float:
        return self.accel_noise_density_ug_rthz * 1e-6 * math.sqrt(self.noise_bandwidth_hz)


class ImuSamples(NamedTuple):
    t_s: np.ndarray  # (n,) float64 sample times, s
    gyro_raw: np.ndarray  # (n, 3) int16 counts
    accel_raw: np.ndarray  # (n, 3) int16 counts


class ImuModel:
    """MPU-6050 gyro + accelerometer. Randomness per call: one standard_normal((n, 12))."""

    def __init__(self, spec: ImuSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self._rng = rng
        u = rng.uniform(-1.0, 1.0, size=(4, 3))  # one draw: biases, then scale errors
        self._bias_dps = u[0] * spec.gyro_bias_max_dps  # turn-on + walk, deg/s
        self._bias_g = u[1] * np.asarray(spec.accel_bias_max_mg) * 1e-3  # turn-on + walk, g
        self.scale_error_gyro = u[2] * spec.scale_error_max
        self.scale_error_accel = u[3] * spec.scale_error_max
        for arr in (self.scale_error_gyro, self.scale_error_accel):
            arr.setflags(write=False)  # ground truth for estimator checks: read-only
        self._t_last: float | None = None

    @property
    def bias_gyro_rad_s(self) -> np.ndarray:
        """True gyro bias (turn-on + walk) at the last sample, rad/s."""
        return np.deg2rad(self._bias_dps)

    @property
    def bias_accel_m_s2(self) -> np.ndarray:
        """True accelerometer bias (turn-on + walk) at the last sample, m/s^2."""
        return self._bias_g * G0_M_S2

    def sample(
        self, t_s: np.ndarray, gyro_true_rad_s: np.ndarray, accel_true_m_s2: np.ndarray
    ) -> ImuSamples:
        """Raw counts for true body rates and specific force (sensor frame, +g on z at rest)."""
        s = self.spec
        t = _rows("t_s", t_s, None, None)
        n = t.shape[0]
        w_dps = np.rad2deg(_rows("gyro_true_rad_s", gyro_true_rad_s, n, 3))
        a_g = _rows("accel_true_m_s2", accel_true_m_s2, n, 3) / G0_M_S2
        if n == 0:
            empty = np.empty((0, 3), dtype=np.int16)
            return ImuSamples(t.copy(), empty, empty.copy())
        dt = np.diff(t, prepend=t[0] if self._t_last is None else self._t_last)
        if np.any(dt < 0.0):
            raise ValueError("t_s must be non-decreasing and not before the previous call")
        z = self._rng.standard_normal((n, 12))
        sq = np.sqrt(dt)[:, None]
        # Random walk: sequential cumsum starting from the stored state is split-invariant.
        steps_g = z[:, 0:3] * (s.gyro_bias_walk_dps_rts * sq)
        steps_a = z[:, 3:6] * (s.accel_bias_walk_mg_rts * 1e-3 * sq)
        bias_dps = np.cumsum(np.vstack([self._bias_dps, steps_g]), axis=0)[1:]
        bias_g = np.cumsum(np.vstack([self._bias_g, steps_a]), axis=0)[1:]
        self._bias_dps, self._bias_g, self._t_last = bias_dps[-1], bias_g[-1], float(t[-1])
        gyro = (
            w_dps * (1.0 + self.scale_error_gyro)
            + bias_dps
            + s.g_sensitivity_dps_per_g * a_g
            + s.gyro_noise_sigma_dps * z[:, 6:9]
        )
        accel = a_g * (1.0 + self.scale_error_accel) + bias_g + s.accel_noise_sigma_g * z[:, 9:12]
        return ImuSamples(t.copy(), _to_int16(gyro * s.lsb_per_dps), _to_int16(accel * s.lsb_per_g))

    def offsets(self, n: int, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Truth-independent parts of the next ``n`` samples, ``dt_s`` apart: (gyro deg/s
        (n,3), accel g (n,3)) = bias (turn-on + walk) + white noise. Draws randomness and
        advances the bias walk exactly as ``sample`` would for the same n rows, so a firmware
        fed one sample at a time (``sim.sensor_stream``) sees the same sensor. The caller adds
        ``true * (1 + scale_error)`` and the g-sensitivity term."""
        s = self.spec
        z = self._rng.standard_normal((n, 12))
        dt = np.full(n, dt_s)
        if self._t_last is None:
            dt[0] = 0.0  # as in sample: the walk starts at the first sample
        self._t_last = 0.0  # any float: the next call continues the walk
        sq = np.sqrt(dt)[:, None]
        steps_g = z[:, 0:3] * (s.gyro_bias_walk_dps_rts * sq)
        steps_a = z[:, 3:6] * (s.accel_bias_walk_mg_rts * 1e-3 * sq)
        bias_dps = np.cumsum(np.vstack([self._bias_dps, steps_g]), axis=0)[1:]
        bias_g = np.cumsum(np.vstack([self._bias_g, steps_a]), axis=0)[1:]
        self._bias_dps, self._bias_g = bias_dps[-1], bias_g[-1]
        gyro = bias_dps + s.gyro_noise_sigma_dps * z[:, 6:9]
        accel = bias_g + s.accel_noise_sigma_g * z[:, 9:12]
        return gyro, accel

    def raw_to_si(self, samples: ImuSamples) -> tuple[np.ndarray, np.ndarray]:
        """Nominal firmware scaling: (gyro rad/s (n,3), accel m/s^2 (n,3))."""
        gyro = np.deg2rad(np.asarray(samples.gyro_raw, dtype=np.float64) / self.spec.lsb_per_dps)
        accel = np.asarray(samples.accel_raw, dtype=np.float64) / self.spec.lsb_per_g * G0_M_S2
        return gyro, accel


def _to_int16(lsb: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(lsb), _INT16_MIN, _INT16_MAX).astype(np.int16)


# ----------------------------------------------------------------------------------- Encoder
@dataclass(frozen=True)
class EncoderSpec:
    counts_per_turn: int = hw.ENCODER_COUNTS_PER_TURN  # quadrature counts per motor turn

    def __post_init__(self) -> None:
        cpt = self.counts_per_turn
        if isinstance(cpt, bool) or not isinstance(cpt, int | np.integer) or cpt <= 0:
            _fail("EncoderSpec", "counts_per_turn", "a positive integer", cpt)


class EncoderModel:
    """Ideal quadrature encoder on the motor shaft: exact, no noise, no drift."""

    def __init__(self, spec: EncoderSpec) -> None:
        self.spec = spec

    def counts(self, motor_angle_rad: np.ndarray) -> np.ndarray:
        a = np.asarray(motor_angle_rad, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError("motor_angle_rad must be finite")
        return np.floor(a / (2.0 * np.pi) * self.spec.counts_per_turn).astype(np.int64)

    def counts_to_rad(self, counts: np.ndarray) -> np.ndarray:
        return np.asarray(counts, dtype=np.float64) * (2.0 * np.pi / self.spec.counts_per_turn)


# --------------------------------------------------------------------------------------- ADC
@dataclass(frozen=True)
class AdcSpec:
    bits: int = 10  # ADC resolution (ATmega2560: 10 bit)
    vref_v: float = 5.0  # reference voltage, V
    divider_ratio: float = 0.125  # pack-voltage divider, V_adc / V_pack (33.6 V -> 4.2 V)
    current_sensor_v_per_a: float = 0.066  # ACS712-30A sensitivity, V/A
    current_zero_v: float = 2.5  # ACS712 output at 0 A, V
    noise_lsb: float = 0.5  # Gaussian sigma added before quantisation, LSB
    current_offset_max_a: float = 0.2  # per-unit current zero offset, uniform +-, A
    divider_error_max: float = 0.01  # divider ratio tolerance, uniform +- (fraction)
    rate_hz: float = 100.0  # sample rate, Hz

    def __post_init__(self) -> None:
        c = "AdcSpec"
        if (
            isinstance(self.bits, bool)
            or not isinstance(self.bits, int)
            or not 1 <= self.bits <= 16
        ):
            _fail(c, "bits", "an integer in [1, 16]", self.bits)
        for name in ("vref_v", "current_sensor_v_per_a", "rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                _fail(c, name, "a finite value > 0", v)
        if not (0.0 < self.divider_ratio <= 1.0):
            _fail(c, "divider_ratio", "in (0, 1]", self.divider_ratio)
        if not (math.isfinite(self.current_zero_v) and 0.0 <= self.current_zero_v <= self.vref_v):
            _fail(c, "current_zero_v", "in [0, vref_v]", self.current_zero_v)
        _check_nonneg(c, self, "noise_lsb", "current_offset_max_a")
        if not (0.0 <= self.divider_error_max < 1.0):
            _fail(c, "divider_error_max", "in [0, 1)", self.divider_error_max)

    @property
    def full_scale_code(self) -> int:
        return (1 << self.bits) - 1


class AdcSamples(NamedTuple):
    t_s: np.ndarray  # (n,) float64 sample times, s
    voltage_raw: np.ndarray  # (n,) uint16 codes
    current_raw: np.ndarray  # (n,) uint16 codes


class AdcModel:
    """Pack voltage and current on two Arduino ADC pins. Per call: standard_normal((n, 2))."""

    def __init__(self, spec: AdcSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self._rng = rng
        u = rng.uniform(-1.0, 1.0, size=2)  # one draw: divider error, current offset
        self.divider_error = float(u[0] * spec.divider_error_max)
        self.current_offset_a = float(u[1] * spec.current_offset_max_a)

    def sample(self, t_s: np.ndarray, pack_v: np.ndarray, pack_a: np.ndarray) -> AdcSamples:
        s = self.spec
        t = _rows("t_s", t_s, None, None)
        n = t.shape[0]
        v = _rows("pack_v", pack_v, n, None)
        a = _rows("pack_a", pack_a, n, None)
        z = self._rng.standard_normal((n, 2))
        v_pin = v * (s.divider_ratio * (1.0 + self.divider_error))
        a_pin = s.current_zero_v + s.current_sensor_v_per_a * (a + self.current_offset_a)
        return AdcSamples(
            t.copy(),
            self._quantise(v_pin / s.vref_v * s.full_scale_code + s.noise_lsb * z[:, 0]),
            self._quantise(a_pin / s.vref_v * s.full_scale_code + s.noise_lsb * z[:, 1]),
        )

    def noise_lsb(self, n: int) -> np.ndarray:
        """Gaussian noise (LSB) of the next ``n`` samples, (n, 2) voltage and current codes,
        drawn exactly as ``sample`` would (for one-at-a-time use by ``sim.sensor_stream``)."""
        return self.spec.noise_lsb * self._rng.standard_normal((n, 2))

    def _quantise(self, lsb: np.ndarray) -> np.ndarray:
        return np.clip(np.rint(lsb), 0, self.spec.full_scale_code).astype(np.uint16)

    def raw_to_si(self, samples: AdcSamples) -> tuple[np.ndarray, np.ndarray]:
        """Nominal firmware scaling: (pack volts (n,), pack amps (n,), + = discharge)."""
        s = self.spec
        v_per_lsb = s.vref_v / s.full_scale_code
        volts = np.asarray(samples.voltage_raw, dtype=np.float64) * v_per_lsb / s.divider_ratio
        pin = np.asarray(samples.current_raw, dtype=np.float64) * v_per_lsb
        return volts, (pin - s.current_zero_v) / s.current_sensor_v_per_a
