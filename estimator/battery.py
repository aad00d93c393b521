"""Battery state estimation: coulomb counting plus an equivalent-circuit extended Kalman filter.

Pure logic: values and ``now`` in, values out; no MuJoCo, no Zenoh, no wall clock.

Model (a first-order Thevenin equivalent circuit with the estimator's own parameters: it never
reads the twin; this package does not import ``sim``)::

    V = OCV(SoC) - I R0 - v_rc,    dv_rc/dt = (I R1 - v_rc) / (R1 C1),    dSoC/dt = -I / (3600 C)

with ``I`` in A (+ = discharge), ``V`` in V, ``C`` in Ah. Where the parameters come from
(what a user knows):

* :meth:`EstimatorParams.datasheet` (the default, also :meth:`EstimatorParams.from_pack`): the
  label facts of :mod:`estimator.cell_chemistry` (8S2P, 5 Ah per string), the published OCV
  curve of the chemistry named there (Chen et al. 2020, LG M50 NMC/graphite, 25 degC) and
  typical cell resistances;
* :meth:`EstimatorParams.from_fit`: the pack's own OCV curve, capacity, R0 and RC pair fitted
  from a pulse-rest discharge log the user recorded
  (:func:`estimator.battery_calibration.fit_ocv_log`).

The EKF (``filterpy.kalman.ExtendedKalmanFilter``) state is ``[SoC, v_rc]``; the measurement
is the pack voltage. The current is an input (measured, so its noise enters the process noise).

Input: what the ground station receives, one SB_MOTORS message per sample (10 Hz):
``pack_voltage`` in mV and ``pack_current`` in cA as the firmware scaled its 10-bit ADC codes,
timed by ``time_boot_ms`` (:meth:`BatteryEstimator.on_message`, or :meth:`BatteryEstimator.update`
with SI values). The voltage is multiplied by ``voltage_scale``, the divider calibration of
:mod:`estimator.battery_calibration` (one reference voltmeter reading at rest).

Start-up: the estimator is not told the initial SoC. For the first ``rest_s`` seconds of valid
samples the pack is assumed at rest (the firmware calibrates its gyros with the motors off): the
mean measured current over that window is taken as the current sensor's zero offset and removed
from every later sample (and refined by every later sample taken with both motor setpoints at
0 A, when the pack current is truly zero), and the mean voltage is mapped through the inverse
OCV curve to the initial SoC, with a large initial variance (``initial_soc_sigma``). That
reading is also the first rest point of the capacity learner (:mod:`estimator.battery_capacity`):
after a later rest with an SoC swing of at least 15 %, the charge counted in between over the
OCV SoC change refines ``capacity_ah`` (the prior, x0.95..1.05 off the truth) for the rest of
the session.

Remaining time (s) = (SoC - ``empty_soc``) * 3600 C / I (C the capacity in use), at the
low-pass-filtered present draw (time constant ``draw_tau_s``) and at the nominal mission
current of thesis section 3.6 (:func:`nominal_current_a`). Low / critical warnings rise when
the SoC estimate has been below the level for ``debounce_s`` seconds and clear when it has
been at or above it as long.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimator import cell_chemistry as chem
from estimator import energy
from estimator.battery_capacity import CapacityLearner, CapacityParams

if TYPE_CHECKING:
    from estimator.battery_calibration import OcvFit

_S_PER_H = 3600.0
REBOOT_JUMP_S = 1.0
"""A sample time this far (s) behind the last one means the firmware's clock restarted."""


def nominal_current_a() -> float:
    """Mean pack current (A) of the nominal mission mix of thesis section 3.6 (eq. 3.11 as
    printed: 45 min plain, 15 min slope, tilting motors, N CMG steps per hour), from
    :mod:`estimator.energy`: the charge of one nominal hour (Ah) divided by that hour."""
    return energy.budget()["capacity_1h_ah"] / energy.T_NOMINAL_H


@dataclass(frozen=True)
class EstimatorParams:
    """The estimator's own battery model and tuning (not the twin's truth).

    ``capacity_ah`` (Ah), ``r0_ohm`` / ``r1_ohm`` (ohm, pack), ``c1_f`` (F, pack),
    ``ocv_soc`` (0..1) / ``ocv_v`` (pack V, strictly increasing), ``empty_soc`` (0..1, SoC
    counted as empty), ``low_soc`` / ``critical_soc`` (0..1), ``debounce_s`` (s),
    ``draw_tau_s`` (s, present-draw low-pass), ``nominal_current_a`` (A), ``rest_s`` (s,
    start-up rest window), ``voltage_scale`` (true / measured volts: the divider calibration,
    1 = nominal scaling), ``initial_soc_sigma`` (SoC), ``voltage_sigma_v`` (V, measurement
    noise plus model error per sample), ``current_sigma_a`` (A, current noise per sample),
    ``soc_walk`` (SoC per sqrt(s)), ``v_rc_walk`` (V per sqrt(s)), ``learn_capacity``
    (refine ``capacity_ah`` between rest periods, :mod:`estimator.battery_capacity`).
    """

    capacity_ah: float
    r0_ohm: float
    r1_ohm: float
    c1_f: float
    ocv_soc: tuple[float, ...]
    ocv_v: tuple[float, ...]
    empty_soc: float = 0.0
    low_soc: float = 0.20
    critical_soc: float = 0.10
    debounce_s: float = 10.0
    draw_tau_s: float = 60.0
    nominal_current_a: float = field(default_factory=nominal_current_a)
    rest_s: float = 0.9
    voltage_scale: float = 1.0
    initial_soc_sigma: float = 0.3
    voltage_sigma_v: float = 0.15
    current_sigma_a: float = 0.1
    soc_walk: float = 2e-5
    v_rc_walk: float = 2e-3
    learn_capacity: bool = True

    def __post_init__(self) -> None:
        """Validate the fields that would make the filter meaningless; raise ValueError."""
        for name in ("capacity_ah", "c1_f", "debounce_s", "draw_tau_s", "voltage_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if len(self.ocv_soc) != len(self.ocv_v) or len(self.ocv_soc) < 2:
            raise ValueError("ocv_soc and ocv_v must have the same length >= 2")
        if any(b <= a for a, b in zip(self.ocv_v, self.ocv_v[1:], strict=False)):
            raise ValueError("ocv_v must increase strictly (it is inverted at start-up)")

    @classmethod
    def datasheet(
        cls,
        pack: PackLabel | None = None,
        capacity_factor: float = 1.0,
        r0_factor: float = 1.0,
        **kw: Any,
    ) -> EstimatorParams:
        """The datasheet model: from ``pack`` only its label facts (``cells_series``,
        ``strings_parallel``, ``cell_capacity_ah``; default :class:`cell_chemistry.PackSpec`),
        the published OCV curve and typical cell resistances of :mod:`estimator.cell_chemistry`;
        capacity and R0 scaled by the given factors (a prior off by that much)."""
        p = pack or chem.PackSpec()
        n, m = p.cells_series, p.strings_parallel
        socs, volts = chem.published_ocv_table(chem.PackSpec(n, m, p.cell_capacity_ah))
        return cls(
            capacity_ah=p.cell_capacity_ah * m * capacity_factor,
            r0_ohm=chem.CELL_R0_OHM * n / m * r0_factor,
            r1_ohm=chem.CELL_R1_OHM * n / m,
            c1_f=chem.CELL_C1_F * m / n,
            ocv_soc=socs,
            ocv_v=volts,
            **kw,
        )

    @classmethod
    def from_pack(
        cls,
        pack: PackLabel | None = None,
        capacity_factor: float = 1.0,
        r0_factor: float = 1.0,
        **kw: Any,
    ) -> EstimatorParams:
        """:meth:`datasheet` (the name kept for its callers): a pack object gives its label
        facts only, never its OCV table or resistances."""
        return cls.datasheet(pack, capacity_factor, r0_factor, **kw)

    @classmethod
    def from_fit(
        cls, fit: OcvFit, capacity_factor: float = 1.0, r0_factor: float = 1.0, **kw: Any
    ) -> EstimatorParams:
        """The pack's own model from a pulse-rest log fit
        (:func:`estimator.battery_calibration.fit_ocv_log`): its OCV table, capacity and R0
        (x ``capacity_factor`` / ``r0_factor``, e.g. for ageing since the test), R1 and C1."""
        return cls(
            capacity_ah=fit.capacity_ah * capacity_factor,
            r0_ohm=fit.r0_ohm * r0_factor,
            r1_ohm=fit.r1_ohm,
            c1_f=fit.c1_f,
            ocv_soc=fit.ocv_soc,
            ocv_v=fit.ocv_v,
            **kw,
        )


class PackLabel(Protocol):
    """The label facts of a pack: counts and capacity per string (Ah)."""

    @property
    def cells_series(self) -> int: ...

    @property
    def strings_parallel(self) -> int: ...

    @property
    def cell_capacity_ah(self) -> float: ...


class Debounce:
    """A boolean level that follows its input only after the input held for ``hold_s`` s."""

    def __init__(self, hold_s: float) -> None:
        """Start cleared; ``hold_s`` (s) is the time a new input value must hold."""
        self.hold_s = hold_s
        self.active = False
        self._since: float | None = None  # time (s) the input started to differ from the level

    def update(self, condition: bool, now: float) -> bool:
        """Feed the raw condition at time ``now`` (s); returns the debounced level."""
        if condition == self.active:
            self._since = None
        elif self._since is None:
            self._since = now
        if self._since is not None and now - self._since >= self.hold_s - 1e-9:
            self.active = condition
            self._since = None
        return self.active


@dataclass(frozen=True)
class BatteryEstimate:
    """One output of :meth:`BatteryEstimator.update` (NaN before the start-up window ends)."""

    t: float  # s
    soc: float  # EKF SoC, 0..1
    soc_sigma: float  # EKF SoC standard deviation, 0..1
    soc_coulomb: float  # coulomb-counted SoC from the start-up OCV estimate, 0..1
    v_rc: float  # EKF RC-pair voltage, V
    capacity_ah: float  # capacity in use (prior, refined between rests), Ah
    charge_used_ah: float  # coulomb counter since start-up, Ah (+ = discharged)
    draw_a: float  # low-pass-filtered present draw, A
    remaining_s: float  # at the present draw, s (inf when not discharging)
    remaining_nominal_s: float  # at the nominal mix of section 3.6, s
    low: bool  # debounced low-SoC warning
    critical: bool  # debounced critical-SoC warning


class BatteryEstimator:
    """Coulomb counter + EKF over ``[SoC, v_rc]``, remaining times and debounced warnings."""

    def __init__(self, params: EstimatorParams) -> None:
        """An estimator waiting for its start-up rest window."""
        self.p = params
        self._soc_tab = np.asarray(params.ocv_soc, dtype=float)
        self._v_tab = np.asarray(params.ocv_v, dtype=float)
        self._slopes = np.diff(self._v_tab) / np.diff(self._soc_tab)
        self._tau = params.r1_ohm * params.c1_f
        self._rest: list[tuple[float, float]] = []
        self._t0: float | None = None
        self._t_last: float | None = None
        self.current_offset_a = 0.0
        self._zero_sum, self._zero_n = 0.0, 0
        self.ekf = ExtendedKalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        self.ekf.x = np.zeros((2, 1))
        self.ekf.P = np.zeros((2, 2))
        self.ekf.R = np.array([[params.voltage_sigma_v**2]])
        self.ready = False
        self._soc0 = math.nan
        self._charge_ah = 0.0
        self._draw = 0.0
        self._low = Debounce(params.debounce_s)
        self._critical = Debounce(params.debounce_s)
        self.capacity = CapacityLearner(CapacityParams(prior_ah=params.capacity_ah))
        self.last: BatteryEstimate | None = None

    @property
    def x(self) -> np.ndarray:
        """EKF state ``[SoC (0..1), v_rc (V)]``: a writable view of the filter's column."""
        return self.ekf.x[:, 0]

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self.ekf.x = np.asarray(value, dtype=float).reshape(2, 1)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (the Kalman covariance's usual name)
        """EKF covariance of ``[SoC, v_rc]`` (SoC^2, SoC V, V^2)."""
        return self.ekf.P

    @P.setter
    def P(self, value: np.ndarray) -> None:  # noqa: N802
        self.ekf.P = np.asarray(value, dtype=float).reshape(2, 2)

    def ocv(self, soc: float) -> float:
        """Pack OCV (V) of the estimator's curve, held at the table ends."""
        return float(np.interp(soc, self._soc_tab, self._v_tab))

    def ocv_slope(self, soc: float) -> float:
        """dOCV/dSoC (V per unit SoC) of the segment holding ``soc``."""
        i = int(
            np.clip(np.searchsorted(self._soc_tab, soc, side="right") - 1, 0, len(self._slopes) - 1)
        )
        return float(self._slopes[i])

    def soc_from_ocv(self, volts: float) -> float:
        """SoC (0..1) whose OCV is ``volts`` (V), clamped to the table."""
        return float(np.interp(volts, self._v_tab, self._soc_tab))

    def on_message(self, msg: Any) -> BatteryEstimate | None:
        """Feed one decoded pymavlink message: SB_MOTORS (``time_boot_ms`` ms,
        ``pack_voltage`` mV, ``pack_current`` cA; both setpoints 0 cA = motors off) updates
        the estimate; any other type is ignored. Returns the latest estimate (None before the
        start-up window ends)."""
        if msg.get_type() != "SB_MOTORS":
            return self.last
        return self.update(
            msg.time_boot_ms / 1000.0,
            msg.pack_voltage / 1000.0,
            msg.pack_current / 100.0,
            msg.setpoint1 == 0 and msg.setpoint2 == 0,
        )

    def update(
        self, now: float, voltage_v: float, current_a: float, motors_off: bool = False
    ) -> BatteryEstimate | None:
        """Feed one measurement: ``now`` (s), pack voltage (V) and current (A, + = discharge)
        as the firmware's ADC scaled them. ``motors_off``: both drivers are commanded 0 A, so
        the true pack current is zero (the electronics have their own supply) and the sample
        refines the current sensor's zero offset. Samples with a voltage <= 1 V (no ADC sample
        yet) are skipped. Returns None until the start-up window ends, then the estimate."""
        if not (math.isfinite(voltage_v) and math.isfinite(current_a)) or voltage_v <= 1.0:
            return self.last
        v = voltage_v * self.p.voltage_scale
        if not self.ready:
            if self._t0 is None:
                self._t0 = now
            self._rest.append((v, current_a))
            if now - self._t0 >= self.p.rest_s - 1e-9:
                self._start(now)
            return None
        if self._t_last is not None and now < self._t_last:
            if now < self._t_last - REBOOT_JUMP_S:  # time_boot_ms restarted: the rover rebooted
                self._t_last = now  # keep the state; integrate again from the next sample
            return self.last  # else out of order (a late duplicate): already accounted for
        if motors_off:
            self._zero_sum += current_a
            self._zero_n += 1
            self.current_offset_a = self._zero_sum / self._zero_n
        i = current_a - self.current_offset_a
        dt = now - (self._t_last if self._t_last is not None else now)
        self._t_last = now
        self._predict(i, dt)
        self._correct(v, i)
        if self.p.learn_capacity:
            # not + v_rc: the EKF's v_rc absorbs its own SoC error; after relax_s (4 tau) the
            # true one is below 2 % of its loaded value
            ocv_v = v + i * self.p.r0_ohm
            self.capacity.update(now, ocv_v, i, self._charge_ah, self.soc_from_ocv)
        return self._output(now, i, dt)

    def _start(self, now: float) -> None:
        rest = np.asarray(self._rest)
        self._zero_sum, self._zero_n = float(rest[:, 1].sum()), len(rest)
        self.current_offset_a = self._zero_sum / self._zero_n
        soc0 = self.soc_from_ocv(float(rest[:, 0].mean()))
        self._soc0 = soc0
        self.capacity.anchor(soc0, 0.0)
        self.ekf.x = np.array([[soc0], [0.0]])
        self.ekf.P = np.diag([self.p.initial_soc_sigma**2, 0.05**2])
        self.ready = True
        self._t_last = now

    def _predict(self, i: float, dt: float) -> None:
        p = self.p
        a = math.exp(-dt / self._tau) if self._tau > 0.0 else 0.0
        k = dt / (_S_PER_H * self.capacity.capacity_ah)
        self._charge_ah += i * dt / _S_PER_H
        si = p.current_sigma_a
        ekf = self.ekf
        ekf.F = np.array([[1.0, 0.0], [0.0, a]])
        ekf.B = np.array([[-k], [p.r1_ohm * (1.0 - a)]])
        ekf.Q = np.diag(
            [
                (si * k) ** 2 + p.soc_walk**2 * dt,
                (si * p.r1_ohm * (1.0 - a)) ** 2 + p.v_rc_walk**2 * dt,
            ]
        )
        ekf.predict(u=i)

    def _correct(self, v: float, i: float) -> None:
        self.ekf.update(v, self._voltage_jacobian, self._predicted_voltage, hx_args=(i,))
        self.ekf.x[0, 0] = min(1.0, max(0.0, self.ekf.x[0, 0]))

    def _voltage_jacobian(self, x: np.ndarray) -> np.ndarray:
        """d(pack V)/d[SoC, v_rc] at the state column ``x``: ``[[dOCV/dSoC, -1]]``."""
        return np.array([[self.ocv_slope(x[0, 0]), -1.0]])

    def _predicted_voltage(self, x: np.ndarray, i: float) -> np.ndarray:
        """Pack voltage (V, 1x1) the model expects at state ``x`` and current ``i`` (A)."""
        return np.array([[self.ocv(x[0, 0]) - i * self.p.r0_ohm - x[1, 0]]])

    def _output(self, now: float, i: float, dt: float) -> BatteryEstimate:
        p = self.p
        alpha = 1.0 - math.exp(-dt / p.draw_tau_s)
        self._draw += alpha * (i - self._draw)
        soc = float(self.x[0])
        cap = self.capacity.capacity_ah
        usable_s = max(0.0, soc - p.empty_soc) * cap * _S_PER_H
        est = BatteryEstimate(
            t=now,
            soc=soc,
            soc_sigma=math.sqrt(max(0.0, float(self.P[0, 0]))),
            soc_coulomb=self._soc0 - self._charge_ah / cap,
            v_rc=float(self.x[1]),
            capacity_ah=cap,
            charge_used_ah=self._charge_ah,
            draw_a=self._draw,
            remaining_s=usable_s / self._draw if self._draw > 1e-6 else math.inf,
            remaining_nominal_s=usable_s / p.nominal_current_a,
            low=self._low.update(soc < p.low_soc, now),
            critical=self._critical.update(soc < p.critical_soc, now),
        )
        self.last = est
        return est
