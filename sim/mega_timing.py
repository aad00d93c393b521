"""The Arduino Mega's timing, between the twin's truth and the firmware core (SIL).

A host-built core is called with this instant's sample and its setpoint applies at once; the
flight image does not work that way. Three delays sit between a physical quantity and the
current it causes, each modelled here from its datasheet or a simavr measurement, and each
scaled by ``[firmware] timing_scale`` (1 = the Mega, 2 = margin check, 0 = the ideal loop):

* **MPU-6050 digital low-pass** (register map rev 4.2, CONFIG DLPF_CFG): the driver writes
  DLPF_CFG = 3 (firmware/avr/drivers/drv_mpu6050.h), 44 Hz / 4.9 ms on the accelerometer and
  42 Hz / 4.8 ms on the gyro. Modelled per axis as two equal first-order sections in cascade,
  each tau = delay / 2: the DC group delay is the datasheet's delay exactly, and the -3 dB
  bandwidth is 0.644 / (2 pi tau) = 42.7 Hz (gyro) / 41.8 Hz (accel) at DLPF_CFG 3.
* **Sample to setpoint**: the flight loop reads both IMUs and the counters, takes the radio's
  bytes, runs rc_tick and only then writes the ESCON compare registers (avr/main.c). The
  setpoint computed from the sample at t applies from t + ``compute_delay_s`` (5.3 ms: the
  radio's rx, 0.07 ms, and rc_tick, 5.2 ms mean / 5.4 ms max, armed, measured by
  ``make avr-bench`` in simavr).
* **ESCON 50/5 set value** (hardware reference, DigIN1 PWM set value): the Mega's Timer3 PWM
  at 1953 Hz with TOP = 1023 carries the setpoint as a 10..90 % duty; the drive resolves it to
  0.1 % of duty (800 steps across -I_full..+I_full) and, measuring one PWM period at a time,
  follows it with a lag modelled as first order, tau = one PWM period (0.512 ms).

Pure: numbers and ``now`` in, numbers out; no MuJoCo. The twin runs its tick at the physics
step (1 ms) while this model is on, so the delays resolve to the step, and the one step in
which the setpoint changes applies the exact time-average of the delayed, filtered value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# MPU-6050 register map rev 4.2, table in section 4.3 (CONFIG): DLPF_CFG -> (accel delay s,
# gyro delay s)
DLPF_DELAY_S: dict[int, tuple[float, float]] = {
    0: (0.0, 0.00098),
    1: (0.0020, 0.0019),
    2: (0.0030, 0.0028),
    3: (0.0049, 0.0048),
    4: (0.0085, 0.0083),
    5: (0.0138, 0.0134),
    6: (0.0190, 0.0186),
}
FLIGHT_DLPF_CFG = 3  # what drv_mpu6050.c writes (tests/test_mega_timing.py checks the header)
COMPUTE_DELAY_S = 0.0053  # flight image, sample to ESCON write, simavr (make avr-bench)
ESCON_PWM_HZ = 16e6 / 8 / 1024  # Timer3 fast PWM, TOP = ICR3 = 1023, clk/8
ESCON_TAU_S = 1.0 / ESCON_PWM_HZ  # one set-value period
ESCON_DUTY_RESOLUTION = 0.001  # ESCON 50/5 DigIN1: 0.1 % of duty
AVR_PWM_TOP = 1023  # the Mega's compare-value resolution


@dataclass(frozen=True)
class MegaTiming:
    """The timing of one flight build; ``scale`` multiplies every delay (0 = ideal loop)."""

    scale: float = 1.0
    dlpf_cfg: int = FLIGHT_DLPF_CFG
    compute_delay_s: float = COMPUTE_DELAY_S
    escon_tau_s: float = ESCON_TAU_S
    full_scale_a: float = 5.0  # ESCON current at 90 % duty (the boot table's current limit), A

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and 0.0 <= self.scale <= 10.0):
            raise ValueError(f"timing_scale must be within 0..10, got {self.scale}")
        if self.dlpf_cfg not in DLPF_DELAY_S:
            raise ValueError(f"dlpf_cfg must be 0..6 (MPU-6050 CONFIG), got {self.dlpf_cfg}")
        for name in ("compute_delay_s", "escon_tau_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 0.05):
                raise ValueError(f"{name} must be within 0..0.05 s, got {v}")
        if not self.full_scale_a > 0.0:
            raise ValueError(f"full_scale_a must be > 0 A, got {self.full_scale_a}")

    @property
    def ideal(self) -> bool:
        """True when nothing is delayed (scale 0): the old instantaneous loop."""
        return self.scale == 0.0

    @property
    def sensor_delays_s(self) -> tuple[float, float]:
        """Scaled DLPF group delays, s: (accelerometer, gyro)."""
        a, g = DLPF_DELAY_S[self.dlpf_cfg]
        return a * self.scale, g * self.scale

    @property
    def total_delay_s(self) -> float:
        """Gyro DLPF + sample-to-setpoint + ESCON lag, s: what a rate loop sees."""
        return self.sensor_delays_s[1] + (self.compute_delay_s + self.escon_tau_s) * self.scale


class ImuLowPass:
    """Both MPU-6050s' DLPF on the truth, advanced at every twin tick (``dt`` s). Input and
    output rows: pendulum gyro, accel, differential gyro, accel (12 values, SI)."""

    def __init__(self, timing: MegaTiming, dt: float) -> None:
        """``dt``: the interval between ``update`` calls, s."""
        a_delay, g_delay = timing.sensor_delays_s
        tau = np.array(([g_delay / 2.0] * 3 + [a_delay / 2.0] * 3) * 2)
        # y += a (x - y) with a = dt / (tau + dt): each section lags a sampled ramp by tau
        # exactly, so the cascade's group delay is the datasheet's at any tick
        self._alpha = dt / (tau + dt)
        self._y1 = np.zeros(12)
        self.out = np.zeros(12)
        self._started = False

    def update(self, x: np.ndarray) -> np.ndarray:
        """Advance one tick with the truth ``x`` now; returns the filtered values (a view)."""
        if not self._started:  # powered up at rest: no start-up transient
            self._y1[:] = x
            self.out[:] = x
            self._started = True
            return self.out
        self._y1 += self._alpha * (x - self._y1)
        self.out += self._alpha * (self._y1 - self.out)
        return self.out


def escon_quantise(amps: float, full_scale_a: float) -> float:
    """The current (A) the ESCON actually commands for a setpoint of ``amps``: the Mega's
    10-bit compare value, then the drive's 0.1 % duty resolution, over +-``full_scale_a``."""
    amps = max(-full_scale_a, min(full_scale_a, amps))
    duty = round(AVR_PWM_TOP * (0.5 + 0.4 * amps / full_scale_a)) / AVR_PWM_TOP
    duty = round(duty / ESCON_DUTY_RESOLUTION) * ESCON_DUTY_RESOLUTION
    return (duty - 0.5) / 0.4 * full_scale_a


class SetpointPath:
    """From rc_tick's two currents to the currents the ESCONs regulate: quantised, delayed by
    the sample-to-setpoint time, and lagged by the set-value filter. ``applied`` returns the
    time-average over one twin tick, which is what the drive chain holds for that tick."""

    def __init__(self, timing: MegaTiming) -> None:
        """``timing``: delays already include ``timing.scale``'s effect here."""
        self.timing = timing
        self.delay_s = timing.compute_delay_s * timing.scale
        self.tau_s = timing.escon_tau_s * timing.scale
        self._pending: list[tuple[float, tuple[float, float], bool]] = []
        self._u = (0.0, 0.0)  # set value the ESCON is following now, A
        self._y = [0.0, 0.0]  # ESCON's filtered set value, A

    def command(self, amps: tuple[float, float], now: float, enabled: bool = True) -> None:
        """rc_tick decided ``amps`` (A) from the sample taken at ``now`` (s). ``enabled`` is
        the ESCON enable pin: with it low the power stage is off and the current is zero at
        once (no set-value filter acts on a disabled stage)."""
        fs = self.timing.full_scale_a
        q = (escon_quantise(amps[0], fs), escon_quantise(amps[1], fs))
        self._pending.append((now + self.delay_s, q, enabled))

    def applied(self, now: float, dt: float) -> tuple[float, float]:
        """Mean current set value (A, both motors) over the tick [now, now + dt)."""
        end = now + dt
        t = now
        acc = [0.0, 0.0]
        while self._pending and self._pending[0][0] < end - 1e-12:
            t_sw, u_new, enabled = self._pending.pop(0)
            t_sw = max(t_sw, now)
            self._segment(t_sw - t, acc)
            t = t_sw
            self._u = u_new
            if not enabled:
                self._u = (0.0, 0.0)
                self._y = [0.0, 0.0]
        self._segment(end - t, acc)
        return acc[0] / dt, acc[1] / dt

    def _segment(self, h: float, acc: list[float]) -> None:
        """Integrate the set value over ``h`` s of constant input into ``acc`` (A s)."""
        if h <= 0.0:
            return
        for k in (0, 1):
            u, y0 = self._u[k], self._y[k]
            if self.tau_s <= 0.0:
                acc[k] += u * h
                self._y[k] = u
                continue
            decay = math.exp(-h / self.tau_s)
            acc[k] += u * h + (y0 - u) * self.tau_s * (1.0 - decay)
            self._y[k] = u + (y0 - u) * decay
