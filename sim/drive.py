"""Drive chain of one pendulum motor: ESCON 50/5 in current mode, Maxon RE 40, GP 42 C gearhead,
belt and differential (thesis table 3.1, eq. 3.2-3.6).

Pure logic: values and ``dt`` in, values out. This is the reference model: the twin runs its
line-by-line C copy (sim/native/drive_chain.c) at every physics step, and the tests hold the two
equal to 1e-9.

What the driver can push (eq. 3.6): the ESCON regulates motor current to its setpoint, but its
output voltage cannot exceed ``v_out_ratio`` × the present pack voltage. With back-EMF
``e = ω / kV`` the reachable current is ``(±V_max − e) / Ra``, so it falls as the motor speeds up.
On top of that the setpoint is clamped to 5 A continuous, or 15 A while the peak budget lasts
(ESCON 50/5 datasheet: 15 A for at most 4 s). The budget drains 1 s per s above 5 A and refills
over ``peak_recovery_s`` at or below 5 A (a modelling choice: the real ESCON uses a thermal motor
model configured by the user).

Losses: the torque reaching the pendulum joints is ``η · kT · I`` when the motor drives the load
(η = η_M·η_G·η_B·η_D = 0.61), and ``kT · I / η`` when the load drives the motor (friction-type
losses always oppose motion). The two blend smoothly through ``tanh(ω·sign(I)/ω₀)`` so that the
model does not chatter at standstill. Electrical power follows from eq. 3.6, ``P = V·I``; the
pack supplies ``P / (η_driver · V_pack)`` when motoring and receives ``P · η_driver / V_pack``
when regenerating (the ESCON is a 4-quadrant driver).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hardware import rover as hw

RPM_PER_V_TO_RAD_S_PER_V = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class MotorParams:
    """Maxon RE 40 (thesis table 3.1)."""

    kt_nm_per_a: float = hw.MOTOR_KT_NM_PER_A  # torque constant, N m / A
    kv_rpm_per_v: float = hw.MOTOR_KV_RPM_PER_V  # speed constant, rpm / V
    ra_ohm: float = hw.MOTOR_RA_OHM  # terminal resistance, Ω
    efficiency: float = hw.MOTOR_EFFICIENCY  # η_M, shaft torque = η_M kT I (eq. 3.5)

    @property
    def kv_rad_s_per_v(self) -> float:
        """Speed constant in rad/s per V."""
        return self.kv_rpm_per_v * RPM_PER_V_TO_RAD_S_PER_V


@dataclass(frozen=True)
class TransmissionParams:
    """GP 42 C gearhead, belt and differential (table 3.1). The 81:1 ratio lives in the MJCF
    tendons (sim/models/rover.xml); it is repeated here only for reporting."""

    gear_ratio: float = hw.GEAR_RATIO
    eta_gearhead: float = hw.ETA_GEARHEAD
    eta_belt: float = hw.ETA_BELT
    eta_differential: float = hw.ETA_DIFFERENTIAL
    blend_speed_rad_s: float = 5.0  # ω₀ of the motoring/backdriven blend, motor shaft rad/s


@dataclass(frozen=True)
class DriverParams:
    """ESCON 50/5 in current mode."""

    i_continuous_a: float = hw.DRIVER_I_CONTINUOUS_A
    i_peak_a: float = hw.DRIVER_I_PEAK_A
    peak_time_s: float = 4.0  # longest stretch above the continuous current
    peak_recovery_s: float = 20.0  # time to refill an empty peak budget at <= continuous current
    v_out_ratio: float = 0.98  # max output voltage / supply voltage
    efficiency: float = 0.95  # power stage efficiency

    def __post_init__(self) -> None:
        if not 0 < self.i_continuous_a <= self.i_peak_a:
            raise ValueError(
                "driver: need 0 < i_continuous_a <= i_peak_a; "
                f"got {self.i_continuous_a} and {self.i_peak_a}"
            )
        if self.peak_time_s < 0 or self.peak_recovery_s <= 0:
            raise ValueError("driver: peak_time_s must be >= 0 and peak_recovery_s > 0")


@dataclass(frozen=True)
class DriveParams:
    """Everything one motor chain needs."""

    motor: MotorParams = MotorParams()
    transmission: TransmissionParams = TransmissionParams()
    driver: DriverParams = DriverParams()

    @property
    def eta_forward(self) -> float:
        """Chain efficiency when the motor drives the load (η_M η_G η_B η_D)."""
        t = self.transmission
        return self.motor.efficiency * t.eta_gearhead * t.eta_belt * t.eta_differential


@dataclass
class MotorState:
    """One motor's electrical working point after a driver update (eq. 3.6)."""

    current_a: float = 0.0  # actual motor current, A
    voltage_v: float = 0.0  # motor terminal voltage, V
    shaft_torque_nm: float = 0.0  # torque delivered into the chain, referred to the motor shaft
    power_w: float = 0.0  # electrical power into the motor, W (negative = generating)
    supply_current_a: float = 0.0  # current drawn from the pack, A (negative = regenerating)
    speed_rad_s: float = 0.0  # motor shaft speed this working point was computed at, rad/s
    limited: bool = False  # True when the setpoint could not be met (current or voltage limit)


class MotorDriver:
    """ESCON 50/5 + RE 40 + chain efficiency for one motor; holds the peak-current budget."""

    def __init__(self, params: DriveParams = DriveParams()) -> None:
        self.params = params
        self.peak_budget_s = params.driver.peak_time_s
        self.peak_exhausted = params.driver.peak_time_s <= 0.0
        self.state = MotorState()
        m, d = params.motor, params.driver
        self._inv_kv = 1.0 / m.kv_rad_s_per_v
        self._ra = m.ra_ohm
        self._kt = m.kt_nm_per_a
        self._ln_eta = math.log(params.eta_forward)
        self._inv_w0 = 1.0 / params.transmission.blend_speed_rad_s
        self._refill = d.peak_time_s / d.peak_recovery_s

    def update(
        self, setpoint_a: float, motor_speed_rad_s: float, pack_v: float, dt: float
    ) -> MotorState:
        """Apply a current setpoint (A) for ``dt`` s with the motor at ``motor_speed_rad_s``
        (motor shaft, rad/s) on a pack at ``pack_v`` (V); returns the motor's working point."""
        d = self.params.driver
        limit = d.i_continuous_a
        if abs(setpoint_a) > d.i_continuous_a and not self.peak_exhausted:
            limit = d.i_peak_a
        i = max(-limit, min(limit, setpoint_a))
        back_emf = motor_speed_rad_s * self._inv_kv
        v_max = d.v_out_ratio * max(pack_v, 0.0)
        i = max((-v_max - back_emf) / self._ra, min((v_max - back_emf) / self._ra, i))
        if abs(i) > d.i_continuous_a:
            self.peak_budget_s = max(0.0, self.peak_budget_s - dt)
            self.peak_exhausted = self.peak_budget_s <= 0.0
        else:
            self.peak_budget_s = min(d.peak_time_s, self.peak_budget_s + self._refill * dt)
            if self.peak_budget_s >= d.peak_time_s:
                self.peak_exhausted = False  # back above 5 A only once fully recovered

        voltage = back_emf + self._ra * i
        power = voltage * i
        # exponent +1 motoring (η), -1 backdriven (1/η), smooth through standstill
        s = (
            math.tanh(motor_speed_rad_s * self._inv_w0)
            if i >= 0.0
            else -math.tanh(motor_speed_rad_s * self._inv_w0)
        )
        torque = math.exp(s * self._ln_eta) * self._kt * i
        if pack_v > 0.0:
            supply = (
                power / (d.efficiency * pack_v) if power >= 0.0 else power * d.efficiency / pack_v
            )
        else:
            supply = 0.0
        st = self.state
        st.current_a = i
        st.speed_rad_s = motor_speed_rad_s
        st.voltage_v = voltage
        st.shaft_torque_nm = torque
        st.power_w = power
        st.supply_current_a = supply
        st.limited = abs(i - setpoint_a) > 1e-9
        return st


def motor_working_point(
    shaft_torque_nm: float, motor_speed_rad_s: float, motor: MotorParams
) -> tuple[float, float]:
    """Eq. 3.6: the current (A) and voltage (V) a motor needs to give ``shaft_torque_nm`` of
    electromagnetic torque at ``motor_speed_rad_s``: I = τ/kT, V = ω/kV + Ra·I."""
    i = shaft_torque_nm / motor.kt_nm_per_a
    return i, motor_speed_rad_s / motor.kv_rad_s_per_v + motor.ra_ohm * i
