"""Datasheet facts of the rover's pack and a published OCV curve for its cell chemistry.

Pure data and arithmetic: no I/O, no MuJoCo, no ``sim`` import. Both the twin
(:mod:`sim.battery`) and the ground station's estimator (:mod:`estimator.battery`) import the
facts a user can read off the pack's label and datasheet from here, so that they agree on what
is known; nothing here is the twin's private truth (its OCV table, RC pair, unit variation).

The pack (thesis section 3.7): two MaxAmps Li-ion 8S1P 28.8 V 5 Ah packs in parallel, i.e. an
8S2P pack of 3.6 V nominal Li-ion cells (NMC/graphite class, 4.2 V charge voltage), 5 Ah per
string. SoC is counted over the usable window: 1 = charged (CC-CV to 4.20 V per cell, rested),
0 = a resting cell voltage of :data:`CELL_EMPTY_OCV_V` (3.20 V per cell, 25.6 V for the pack,
below the firmware's 26.4 V low-voltage stop under load).

Published OCV curve (:func:`published_ocv_cell_v`): the LG INR21700-M50 (5 Ah, NMC 811 /
graphite-SiOx, 2.5-4.2 V) full-cell open-circuit voltage at 25 degC, built from the electrode
open-circuit potential fits and stoichiometry limits of

    C.-H. Chen, F. Brosa Planella, K. O'Regan, D. Gastol, W. D. Widanage, E. Kendrick,
    "Development of Experimental Techniques for Parameterization of Multi-scale Lithium-ion
    Battery Models", J. Electrochem. Soc. 167 (2020) 080534 (the "Chen2020" parameter set):
    OCV(z) = U_p(y0 + (y100 - y0) z) - U_n(x0 + (x100 - x0) z), with x0 = 0.0279,
    x100 = 0.9014, y0 = 0.9084, y100 = 0.2661 (z = 0 at 2.50 V, z = 1 at 4.19 V),

re-normalised onto this pack's window (z at 3.20 V -> SoC 0, z = 1 -> SoC 1). It is the
curve of another maker's cell of the same chemistry class, not of this pack: expect tens of
millivolts of difference below 60 % SoC. A user who needs the 2 % SoC target fits the pack's
own curve with the pulse-rest test of :func:`estimator.battery_calibration.fit_ocv_log`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CELLS_SERIES = 8
"""Cells in series (8S, thesis section 3.7)."""
STRINGS_PARALLEL = 2
"""Parallel strings: two 8S1P packs in parallel."""
CELL_CAPACITY_AH = 5.0
"""Nominal capacity of one string / cell (Ah, pack label)."""
CELL_NOMINAL_V = 3.6
"""Nominal cell voltage (V): 28.8 V / 8."""
CELL_CHARGE_V = 4.20
"""Charge (CV) voltage per cell (V)."""
CELL_EMPTY_OCV_V = 3.20
"""Resting cell voltage counted as SoC 0 (V)."""
CELL_CUTOFF_V = 2.50
"""Datasheet discharge cut-off per cell under load (V): never to be reached in service."""

# Assumed cell equivalent-circuit values for a 5 Ah 21700-class Li-ion cell (V/A = ohm, F); a
# datasheet gives only an AC impedance, so these are typical values, refined by the pulse test
# fit (estimator.battery_calibration.fit_ocv_log) when the user runs it.
CELL_R0_OHM = 0.024
CELL_R1_OHM = 0.015
CELL_C1_F = 2000.0

# Chen2020 stoichiometry limits (module docstring): negative x, positive y at z = 0 and z = 1.
_X0, _X100, _Y0, _Y100 = 0.0279, 0.9014, 0.9084, 0.2661


@dataclass(frozen=True)
class PackSpec:
    """What the label says: ``cells_series``, ``strings_parallel`` (counts) and
    ``cell_capacity_ah`` (Ah per string)."""

    cells_series: int = CELLS_SERIES
    strings_parallel: int = STRINGS_PARALLEL
    cell_capacity_ah: float = CELL_CAPACITY_AH

    @property
    def capacity_ah(self) -> float:
        """Nominal pack capacity (Ah)."""
        return self.cell_capacity_ah * self.strings_parallel

    @property
    def empty_v(self) -> float:
        """Resting pack voltage at SoC 0 (V)."""
        return CELL_EMPTY_OCV_V * self.cells_series


def _u_positive(y: float) -> float:
    """NMC 811 open-circuit potential vs Li (V) at stoichiometry y (Chen2020 fit)."""
    return (
        -0.8090 * y
        + 4.4875
        - 0.0428 * math.tanh(18.5138 * (y - 0.5542))
        - 17.7326 * math.tanh(15.7890 * (y - 0.3117))
        + 17.5842 * math.tanh(15.9308 * (y - 0.3120))
    )


def _u_negative(x: float) -> float:
    """Graphite-SiOx open-circuit potential vs Li (V) at stoichiometry x (Chen2020 fit)."""
    return (
        1.9793 * math.exp(-39.3631 * x)
        + 0.2482
        - 0.0909 * math.tanh(29.8538 * (x - 0.1234))
        - 0.04478 * math.tanh(14.9159 * (x - 0.2769))
        - 0.0205 * math.tanh(30.4444 * (x - 0.6103))
    )


def chen2020_cell_ocv_v(z: float) -> float:
    """LG M50 full-cell OCV (V) at its own SoC z (0 = 2.50 V, 1 = 4.19 V), 25 degC."""
    return _u_positive(_Y0 + (_Y100 - _Y0) * z) - _u_negative(_X0 + (_X100 - _X0) * z)


def _z_at(volts: float) -> float:
    """The Chen2020 SoC z whose OCV is ``volts`` (bisection; the curve increases in z)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if chen2020_cell_ocv_v(mid) < volts else (lo, mid)
    return 0.5 * (lo + hi)


_Z_EMPTY = _z_at(CELL_EMPTY_OCV_V)

PUBLISHED_SOC: tuple[float, ...] = (
    0.0, 0.025, 0.05, 0.075, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50,
    0.55, 0.60, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90, 0.95, 1.0,
)  # fmt: skip
"""SoC knots (0..1) of the tabulated published curve."""


def published_ocv_cell_v(soc: float) -> float:
    """Published cell OCV (V) at the pack's SoC (0..1, window of the module docstring)."""
    return chen2020_cell_ocv_v(_Z_EMPTY + (1.0 - _Z_EMPTY) * min(1.0, max(0.0, soc)))


def published_ocv_table(
    spec: PackSpec | None = None,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The published curve tabulated at :data:`PUBLISHED_SOC`: (SoC knots, pack volts)."""
    n = (spec or PackSpec()).cells_series
    return PUBLISHED_SOC, tuple(n * published_ocv_cell_v(s) for s in PUBLISHED_SOC)
