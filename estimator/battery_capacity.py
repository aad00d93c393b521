"""Online pack-capacity estimation between rest periods.

Pure logic: values and ``now`` in, values out.

At rest the pack's terminal voltage plus the relaxing RC-pair voltage is its OCV, and the OCV
curve gives the SoC independently of the capacity. Between two rest points A and B the
coulomb counter measures the charge drawn, so ::

    C_meas = (Q_B - Q_A) / (SoC_A - SoC_B)        (Ah)

Its error is dominated by the two OCV SoC readings: ``sigma_C / C = sqrt(2) soc_sigma / dSoC``
(a divider gain error is common to both and mostly cancels). A measurement is only taken when
``|dSoC| >= min_swing`` (default 0.15: 0.5 % SoC per reading gives <= 4.7 % on C, no worse than
the datasheet prior) and is fused with the prior capacity by inverse-variance weighting. Point
A is the start-up rest (the first OCV reading); B is the latest rest that lasted
``relax_s + window_s``: the mean of ``V + I R0`` over its samples after ``relax_s`` (120 s,
4 RC time constants: the RC voltage is then below 2 % of its loaded value; the EKF's own
``v_rc`` is not added, as it partly absorbs the EKF's SoC error).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class CapacityParams:
    """``prior_ah`` (Ah) and ``prior_sigma`` (fraction of it, 1 sigma), ``soc_sigma`` (SoC,
    1 sigma of one rest OCV reading), ``min_swing`` (SoC), ``rest_current_a`` (A, |I| below it
    counts as rest), ``relax_s`` (s, ignored start of a rest), ``window_s`` (s, averaged)."""

    prior_ah: float
    prior_sigma: float = 0.05
    soc_sigma: float = 0.005
    min_swing: float = 0.15
    rest_current_a: float = 0.3
    relax_s: float = 120.0
    window_s: float = 20.0

    def __post_init__(self) -> None:
        """Refuse values that make the fusion meaningless (ValueError)."""
        for name in ("prior_ah", "prior_sigma", "soc_sigma", "min_swing", "window_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")


class CapacityLearner:
    """Capacity (Ah) from the prior and the widest rest-to-rest swing seen so far."""

    def __init__(self, params: CapacityParams) -> None:
        """Start at the prior, with no anchor rest point."""
        self.p = params
        self.capacity_ah = params.prior_ah
        self.sigma_ah = params.prior_sigma * params.prior_ah
        self.measured_ah: float | None = None  # the latest rest-to-rest measurement, Ah
        self._anchor: tuple[float, float] | None = None  # (SoC, charge Ah)
        self._rest_since: float | None = None
        self._sum_v = 0.0
        self._n = 0

    def anchor(self, soc: float, charge_ah: float) -> None:
        """Set point A: an OCV SoC (0..1) at counted charge ``charge_ah`` (Ah)."""
        self._anchor = (soc, charge_ah)

    def update(
        self,
        now: float,
        ocv_v: float,
        current_a: float,
        charge_ah: float,
        soc_from_ocv: Callable[[float], float],
    ) -> float:
        """Feed one sample: ``now`` (s), the rest-corrected voltage ``ocv_v`` = V + I R0 (V),
        the offset-corrected current (A, + = discharge) and the counted charge (Ah);
        ``soc_from_ocv`` is the caller's inverse OCV curve (V -> SoC). Returns the capacity
        estimate (Ah)."""
        p = self.p
        if abs(current_a) >= p.rest_current_a:
            self._rest_since, self._sum_v, self._n = None, 0.0, 0
            return self.capacity_ah
        if self._rest_since is None:
            self._rest_since = now
        if now - self._rest_since < p.relax_s:
            return self.capacity_ah
        self._sum_v += ocv_v
        self._n += 1
        if now - self._rest_since >= p.relax_s + p.window_s and self._anchor is not None:
            self._measure(soc_from_ocv(self._sum_v / self._n), charge_ah)
        return self.capacity_ah

    def mean_rest_v(self) -> float:
        """Mean ``ocv_v`` (V) of the present rest window (NaN when none)."""
        return self._sum_v / self._n if self._n else math.nan

    def _measure(self, soc_of_ocv: float, charge_ah: float) -> None:
        p = self.p
        soc_a, q_a = self._anchor  # type: ignore[misc]
        swing = soc_a - soc_of_ocv
        if abs(swing) < p.min_swing or (charge_ah - q_a) * swing <= 0.0:
            return
        meas = (charge_ah - q_a) / swing
        var_m = (meas * math.sqrt(2.0) * p.soc_sigma / abs(swing)) ** 2
        var_p = (p.prior_sigma * p.prior_ah) ** 2
        self.measured_ah = meas
        self.capacity_ah = (p.prior_ah / var_p + meas / var_m) / (1.0 / var_p + 1.0 / var_m)
        self.sigma_ah = math.sqrt(1.0 / (1.0 / var_p + 1.0 / var_m))
