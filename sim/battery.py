"""Battery truth model for the spherebench twin: pure logic, no I/O, no MuJoCo, no wall clock.

The rover carries two MaxAmps Li-ion 8S1P 28.8 V 5 Ah packs wired in parallel, i.e.
electrically one 8S2P pack (10 Ah, 28.8 V nominal). It is modelled as a first-order
Thevenin equivalent circuit::

    V_terminal = OCV(SoC) - I * R0 - v_rc,    dv_rc/dt = (I * R1 - v_rc) / (R1 * C1)

Sign convention: current ``I`` in amperes, positive = discharge, negative = charge or
regeneration. Per-cell values are modelling choices typical of a 5 Ah Li-ion cell
(R0 = 20 mOhm, R1 = 15 mOhm, C1 = 2000 F, tau = 30 s); they are scaled to the pack:
``cells_series`` multiplies R and divides C, ``strings_parallel`` divides R and multiplies
C and capacity (so tau is the same for cell and pack).

SoC is clamped to [0, 1]; the OCV table is interpolated linearly and held at its end values
(no extrapolation). The model does not limit current: the cut-off belongs to the BMS model.

The label facts (cell count, strings, nominal capacity) come from
:mod:`estimator.cell_chemistry`, which the ground station's estimator reads too; the OCV table,
R0, R1 and C1 here are the twin's own truth, which no estimator may read.

Unit-to-unit variation (:func:`unit_variation`): a real pack differs from its type. Drawn from
the scenario seed, uniform: every cell's OCV curve offset by up to +-20 mV (one offset per unit,
the worst case for an estimator: it does not average out over the 16 cells), capacity +-5 %,
R0 +-20 %. The twin applies it to the thesis pack unless the scenario says
``[battery] unit_variation = false`` (closed-form tests).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np

from estimator import cell_chemistry as chem

_SECONDS_PER_HOUR = 3600.0
OCV_OFFSET_MAX_V = 0.020
"""Unit variation: per-cell OCV offset bound (V, uniform +-)."""
CAPACITY_VARIATION = 0.05
"""Unit variation: capacity bound (fraction, uniform +-)."""
R0_VARIATION = 0.20
"""Unit variation: R0 bound (fraction, uniform +-)."""


@dataclass(frozen=True)
class PackParams:
    """Pack configuration and per-cell equivalent-circuit parameters.

    Fields: ``cells_series`` / ``strings_parallel`` (counts), ``cell_capacity_ah`` (Ah),
    ``cell_r0_ohm`` / ``cell_r1_ohm`` (ohm), ``cell_c1_f`` (F), ``ocv_soc`` (SoC, 0..1,
    strictly increasing from 0 to 1), ``ocv_cell_v`` (V per cell, non-decreasing) and
    ``ocv_offset_cell_v`` (V per cell added to the whole table: this unit's offset).
    """

    cells_series: int = chem.CELLS_SERIES
    strings_parallel: int = chem.STRINGS_PARALLEL
    cell_capacity_ah: float = chem.CELL_CAPACITY_AH
    cell_r0_ohm: float = 0.020
    cell_r1_ohm: float = 0.015
    cell_c1_f: float = 2000.0
    ocv_soc: tuple[float, ...] = (
        0.0,
        0.05,
        0.10,
        0.20,
        0.30,
        0.40,
        0.50,
        0.60,
        0.70,
        0.80,
        0.90,
        1.0,
    )
    ocv_cell_v: tuple[float, ...] = (
        3.20, 3.45, 3.55, 3.64, 3.70, 3.75, 3.80, 3.87, 3.95, 4.03, 4.10, 4.19,
    )  # fmt: skip
    ocv_offset_cell_v: float = 0.0

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the field and the fix."""
        for name in ("cells_series", "strings_parallel"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        for name, allow_zero in (
            ("cell_capacity_ah", False),
            ("cell_r0_ohm", True),
            ("cell_r1_ohm", True),
            ("cell_c1_f", False),
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
                need = ">= 0" if allow_zero else "> 0"
                raise ValueError(f"{name} must be finite and {need}, got {value!r}")
        socs = tuple(float(s) for s in self.ocv_soc)
        volts = tuple(float(v) for v in self.ocv_cell_v)
        object.__setattr__(self, "ocv_soc", socs)
        object.__setattr__(self, "ocv_cell_v", volts)
        if len(socs) != len(volts) or len(socs) < 2:
            raise ValueError(
                f"ocv_soc and ocv_cell_v must have the same length >= 2, "
                f"got {len(socs)} and {len(volts)}"
            )
        if socs[0] != 0.0 or socs[-1] != 1.0 or any(b <= a for a, b in pairwise(socs)):
            raise ValueError("ocv_soc must increase strictly from 0.0 to 1.0, got " + repr(socs))
        if not all(math.isfinite(v) and v > 0.0 for v in volts) or any(
            b < a for a, b in pairwise(volts)
        ):
            raise ValueError("ocv_cell_v must be positive and non-decreasing, got " + repr(volts))
        if not (math.isfinite(self.ocv_offset_cell_v) and abs(self.ocv_offset_cell_v) < 0.5):
            raise ValueError(
                "ocv_offset_cell_v must be finite and within +-0.5 V, got "
                + repr(self.ocv_offset_cell_v)
            )

    @property
    def capacity_ah(self) -> float:
        """Pack capacity (Ah): cell capacity times parallel strings."""
        return self.cell_capacity_ah * self.strings_parallel

    @property
    def r0_ohm(self) -> float:
        """Pack series resistance R0 (ohm)."""
        return self.cell_r0_ohm * self.cells_series / self.strings_parallel

    @property
    def r1_ohm(self) -> float:
        """Pack RC-pair resistance R1 (ohm)."""
        return self.cell_r1_ohm * self.cells_series / self.strings_parallel

    @property
    def c1_f(self) -> float:
        """Pack RC-pair capacitance C1 (F)."""
        return self.cell_c1_f * self.strings_parallel / self.cells_series


def unit_variation(params: PackParams, seed: int) -> PackParams:
    """``params`` as one unit drawn from seed ``seed`` (module docstring): OCV offset uniform
    within +-OCV_OFFSET_MAX_V (V per cell), capacity x (1 +- CAPACITY_VARIATION), R0 x (1 +-
    R0_VARIATION). Deterministic in the seed; independent of every other seeded stream."""
    u = np.random.default_rng([int(seed), 0xBA77]).uniform(-1.0, 1.0, size=3)
    return replace(
        params,
        ocv_offset_cell_v=params.ocv_offset_cell_v + float(u[0]) * OCV_OFFSET_MAX_V,
        cell_capacity_ah=params.cell_capacity_ah * (1.0 + float(u[1]) * CAPACITY_VARIATION),
        cell_r0_ohm=params.cell_r0_ohm * (1.0 + float(u[2]) * R0_VARIATION),
    )


class BatteryPack:
    """Stateful pack truth model: SoC (0..1), RC-pair voltage (V) and last terminal voltage (V).

    ``params`` is the pack description; ``soc`` is the initial state of charge (0..1).
    """

    def __init__(self, params: PackParams = PackParams(), soc: float = 1.0) -> None:
        """Build a pack at rest (v_rc = 0 V) at the given initial SoC (0..1)."""
        if not 0.0 <= soc <= 1.0:
            raise ValueError(f"soc must be within [0, 1], got {soc!r}")
        self.params = params
        self._soc = float(soc)
        self._charge_used_ah = 0.0
        self._v_rc = 0.0
        self._r0 = params.r0_ohm
        self._r1 = params.r1_ohm
        self._tau = params.r1_ohm * params.c1_f
        self._soc_per_amp_second = 1.0 / (_SECONDS_PER_HOUR * params.capacity_ah)
        self._socs = params.ocv_soc
        self._volts = tuple(
            (v + params.ocv_offset_cell_v) * params.cells_series for v in params.ocv_cell_v
        )
        self._slopes = tuple(
            (v1 - v0) / (s1 - s0)
            for (s0, v0), (s1, v1) in pairwise(zip(self._socs, self._volts, strict=True))
        )
        self._last_dt = math.nan
        self._decay = 1.0
        self._voltage = self._ocv(self._soc)

    def _ocv(self, soc: float) -> float:
        """Pack OCV (V) at a SoC already known to be finite; held at the table ends."""
        if soc <= 0.0:
            return self._volts[0]
        if soc >= 1.0:
            return self._volts[-1]
        i = bisect_right(self._socs, soc) - 1  # 0 <= i <= n - 2 since 0 < soc < 1
        return self._volts[i] + self._slopes[i] * (soc - self._socs[i])

    def step(self, current_a: float, dt: float) -> float:
        """Advance by dt seconds drawing current_a (A, positive = discharge, negative =
        charge/regeneration). Returns the terminal voltage (V) at the end of the step."""
        if dt != self._last_dt:
            if not (math.isfinite(dt) and dt >= 0.0):
                raise ValueError(f"dt must be finite and >= 0 s, got {dt!r}")
            self._last_dt = dt
            self._decay = math.exp(-dt / self._tau) if self._tau > 0.0 else 0.0
        if not math.isfinite(current_a):
            raise ValueError(f"current_a must be finite, got {current_a!r}")
        decay = self._decay
        self._v_rc = self._v_rc * decay + current_a * self._r1 * (1.0 - decay)
        amp_seconds = current_a * dt
        self._charge_used_ah += amp_seconds / _SECONDS_PER_HOUR
        soc = self._soc - amp_seconds * self._soc_per_amp_second
        soc = 0.0 if soc < 0.0 else (1.0 if soc > 1.0 else soc)
        self._soc = soc
        self._voltage = self._ocv(soc) - current_a * self._r0 - self._v_rc
        return self._voltage

    def terminal_voltage(self, current_a: float) -> float:
        """Terminal voltage (V) if current_a (A, + = discharge) flowed now; state unchanged."""
        return self._ocv(self._soc) - current_a * self._r0 - self._v_rc

    def ocv(self) -> float:
        """Pack open-circuit voltage (V) at the present SoC."""
        return self._ocv(self._soc)

    def ocv_at(self, soc: float) -> float:
        """Pack open-circuit voltage (V) at the given SoC (0..1, clamped, no extrapolation)."""
        if not math.isfinite(soc):
            raise ValueError(f"soc must be finite, got {soc!r}")
        return self._ocv(soc)

    @property
    def soc(self) -> float:
        """State of charge (0..1, clamped)."""
        return self._soc

    @property
    def charge_used_ah(self) -> float:
        """Net charge drawn since construction (Ah, + = discharged), i.e. a coulomb counter.

        It is not clamped, so after SoC saturated at 0 or 1 it differs from the SoC change.
        """
        return self._charge_used_ah

    @property
    def v_rc(self) -> float:
        """Voltage across the RC pair (V, positive while discharging)."""
        return self._v_rc

    @property
    def voltage(self) -> float:
        """Terminal voltage (V) returned by the last step; the OCV before the first step."""
        return self._voltage
