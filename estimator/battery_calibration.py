"""Pack calibrations a user performs: the voltage divider (one voltmeter reading) and the pack's
own OCV curve, capacity and resistances (a pulse-rest discharge log, :func:`fit_ocv_log`).

Pure logic: text and values in, values out (the caller reads and writes the file).

Pulse-rest OCV test (the "incremental OCV" test of the battery literature, e.g. Plett,
*Battery Management Systems* vol. 1, ch. 2), run once per pack at room temperature:

1. charge the pack full (CC-CV to 4.20 V per cell) and let it rest :data:`OCV_TEST_REST_S`;
2. discharge at a constant :data:`OCV_TEST_CURRENT_A` for :data:`OCV_TEST_PULSE_S` (about 5 %
   of the nominal capacity), then rest :data:`OCV_TEST_REST_S`; repeat until a rest ends at or
   below the empty voltage (3.20 V per cell) or the pack stops falling;
3. log time (s), pack voltage (V) and current (A, + = discharge) at 1 Hz or faster: with the
   rover's own telemetry (SB_MOTORS, the divider calibration applied to the volts), so the fit
   sees the same divider and current sensor as the live estimator, or with a logging load.

:func:`fit_ocv_log` takes every rest of at least ``min_rest_s``: its last ``window_s`` mean
voltage is an OCV point, the counted charge since the start its depth. The capacity is the
charge from the first (charged) rest to the empty voltage (interpolated between the two rests
around it, or extrapolated from the last two); the SoC of each point is the remaining charge over
that capacity. R0 is the median voltage step over the current step at each load edge; the RC
pair (tau = R1 C1) is the median of straight-line fits of log(OCV - V) over each relaxation.
Not modelled: hysteresis between charge and discharge OCV, temperature (test at about 25 degC)
and relaxation slower than the rest (real cells: rest at least 30 min).

Why: the firmware scales the ADC code with the nominal 1/8 divider, but a real divider's ratio
is off by up to +-1 % (two 1 % resistors). On the OCV curve's flat middle (about 4 V per unit
SoC for the 8S pack) 1 % of 30 V is 0.3 V, i.e. ~7 % SoC: far beyond the 2 % target. So the team
calibrates each rover once:

1. rover powered, motors off (disarmed, resting for a minute so the RC pair has relaxed);
2. a reference voltmeter on the pack terminals reads ``reference_v``;
3. over the same seconds the ground station averages the telemetered SB_MOTORS
   ``pack_voltage`` into ``telemetered_v`` (both numbers go into the calibration file);
4. gain = reference_v / telemetered_v multiplies every telemetered voltage afterwards
   (:attr:`estimator.battery.EstimatorParams.voltage_scale`).

The file (TOML, written by :func:`format_calibration`)::

    reference_v = 30.412      # V, reference voltmeter on the pack terminals
    telemetered_v = 30.571    # V, mean of the telemetered pack_voltage over the same seconds
    samples = 50              # telemetry samples in that mean
    instrument = "DMM, 0.1 % + 2 digits"   # free text, for the record

Uncertainty left: the voltmeter's accuracy (a 0.1 % instrument: 30 mV at 30 V, ~0.75 % SoC at
mid charge) plus the mean's noise (telemetry quantised to one 10-bit code, 39 mV, with ~0.5 code
of noise: ~0.2 code / sqrt(samples), ~1 mV for 50 samples). A gain outside
:data:`GAIN_LIMITS` cannot come from a 1 % divider and is refused as a wrong reading.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from estimator import cell_chemistry as chem

GAIN_LIMITS = (0.97, 1.03)
"""Accepted reference / telemetered ratio: a +-1 % divider with margin; beyond it the reading
is wrong (e.g. taken under load, on the wrong pack, or a typo)."""


class CalibrationError(ValueError):
    """A calibration file or reading that cannot be used; the message is one line with the fix."""


@dataclass(frozen=True)
class DividerCalibration:
    """One reference reading: ``reference_v`` (V, voltmeter), ``telemetered_v`` (V, mean of the
    telemetered pack voltage over the same seconds), ``samples`` (count), ``instrument`` (text)."""

    reference_v: float
    telemetered_v: float
    samples: int = 1
    instrument: str = ""

    def __post_init__(self) -> None:
        """Refuse readings that cannot be a divider error (CalibrationError, one line)."""
        for name in ("reference_v", "telemetered_v"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 1.0):
                raise CalibrationError(
                    f"calibration {name} must be a pack voltage > 1 V, got {v!r}: "
                    "enter the reading in volts"
                )
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise CalibrationError(
                f"calibration samples must be an integer >= 1, got {self.samples!r}"
            )
        lo, hi = GAIN_LIMITS
        if not lo <= self.gain <= hi:
            raise CalibrationError(
                f"calibration gain {self.gain:.4f} (reference {self.reference_v:.3f} V / "
                f"telemetered {self.telemetered_v:.3f} V) is outside {lo}..{hi}: a 1 % divider "
                "cannot do that; measure again at rest, motors off, on the rover's own pack"
            )

    @property
    def gain(self) -> float:
        """True volts per telemetered volt (dimensionless)."""
        return self.reference_v / self.telemetered_v


def calibrate(
    reference_v: float, telemetered_v: list[float] | tuple[float, ...], instrument: str = ""
) -> DividerCalibration:
    """The calibration from one voltmeter reading (V) and the telemetered pack voltages (V)
    received over the same seconds at rest (their mean is used)."""
    vals = [float(v) for v in telemetered_v if math.isfinite(v) and v > 1.0]
    if not vals:
        raise CalibrationError(
            "no telemetered pack voltage to calibrate against: is the rover powered and "
            "sending SB_MOTORS?"
        )
    return DividerCalibration(
        float(reference_v), math.fsum(vals) / len(vals), len(vals), instrument
    )


def format_calibration(cal: DividerCalibration) -> str:
    """The calibration as the TOML text :func:`parse_calibration` reads."""
    inst = cal.instrument.replace("\\", "\\\\").replace('"', '\\"')
    return (
        f"reference_v = {cal.reference_v!r}  # V, reference voltmeter on the pack terminals\n"
        f"telemetered_v = {cal.telemetered_v!r}  # V, mean telemetered pack_voltage, same seconds\n"
        f"samples = {cal.samples}\n"
        f'instrument = "{inst}"\n'
    )


def parse_calibration(text: str, source: str = "calibration") -> DividerCalibration:
    """A calibration from its TOML text; ``source`` (e.g. the file name) starts every error."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{source}: not valid TOML ({exc})") from None
    known = {"reference_v", "telemetered_v", "samples", "instrument"}
    extra = sorted(set(d) - known)
    if extra:
        raise CalibrationError(
            f"{source}: unknown key {extra[0]!r} (known: {', '.join(sorted(known))})"
        )
    for key in ("reference_v", "telemetered_v"):
        if key not in d:
            raise CalibrationError(f"{source}: missing {key} (volts)")
        if isinstance(d[key], bool) or not isinstance(d[key], int | float):
            raise CalibrationError(f"{source}: {key} must be a number of volts, got {d[key]!r}")
    try:
        return DividerCalibration(
            float(d["reference_v"]),
            float(d["telemetered_v"]),
            d.get("samples", 1),
            str(d.get("instrument", "")),
        )
    except CalibrationError as exc:
        raise CalibrationError(f"{source}: {exc}") from None


OCV_TEST_CURRENT_A = 5.0
"""Pulse-rest test: discharge current (A, C/2 of the 10 Ah pack)."""
OCV_TEST_PULSE_S = 360.0
"""Pulse-rest test: pulse length (s): 0.5 Ah, 5 % of the nominal capacity."""
OCV_TEST_REST_S = 1800.0
"""Pulse-rest test: rest after the charge and after every pulse (s)."""


@dataclass(frozen=True)
class OcvFit:
    """A pack model fitted from a pulse-rest log: ``capacity_ah`` (Ah, charged to empty),
    ``r0_ohm`` / ``r1_ohm`` (ohm), ``c1_f`` (F), ``ocv_soc`` (0..1, increasing from 0 to 1),
    ``ocv_v`` (pack V, strictly increasing), ``rests`` (OCV points used)."""

    capacity_ah: float
    r0_ohm: float
    r1_ohm: float
    c1_f: float
    ocv_soc: tuple[float, ...]
    ocv_v: tuple[float, ...]
    rests: int


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def fit_ocv_log(
    t_s: np.ndarray,
    voltage_v: np.ndarray,
    current_a: np.ndarray,
    spec: chem.PackSpec | None = None,
    rest_current_a: float = 0.3,
    min_rest_s: float = 600.0,
    window_s: float = 120.0,
) -> OcvFit:
    """The pack model from a pulse-rest log (module docstring): times (s, increasing), pack
    voltages (V) and currents (A, + = discharge) of equal length. ``rest_current_a`` (A): |I|
    below it is rest (after removing the zero offset seen in the first rest); ``min_rest_s``
    (s): shortest rest taken; ``window_s`` (s): averaged end of each rest. Raises
    CalibrationError (one line) for a log that does not hold the test."""
    t, v, i = (np.asarray(a, dtype=np.float64) for a in (t_s, voltage_v, current_a))
    if not (t.ndim == v.ndim == i.ndim == 1 and t.size == v.size == i.size and t.size > 10):
        raise CalibrationError("OCV log: time, voltage and current must be equal-length 1-D")
    if np.any(np.diff(t) <= 0.0) or not np.isfinite(v).all() or not np.isfinite(i).all():
        raise CalibrationError("OCV log: times must increase and values be finite")
    spec = spec or chem.PackSpec()
    empty_v, min_drop = spec.empty_v, 0.002 * spec.cells_series  # V: 2 mV per cell
    zero = float(np.mean(i[t - t[0] < min_rest_s]))  # the current sensor's zero, charged rest
    i = i - zero
    rest = _median5(np.abs(i)) < rest_current_a  # a lone noisy sample does not end a rest
    first = _runs(rest)
    if (
        abs(zero) >= rest_current_a
        or not first
        or first[0][0] != 0
        or (t[first[0][1] - 1] - t[0] < min_rest_s)
    ):
        raise CalibrationError(
            f"OCV log: it must start with the charged pack at rest for >= {min_rest_s:.0f} s"
        )
    i = np.where(rest, 0.0, i)  # no current flows at rest: what is left there is sensor error
    dt = np.diff(t, append=t[-1])
    q = np.concatenate(([0.0], np.cumsum(i[:-1] * dt[:-1]))) / 3600.0  # Ah drawn before k
    pts: list[tuple[float, float]] = []  # (charge Ah, OCV V)
    relax: list[tuple[float, float]] = []  # (tau s, R1 ohm) per relaxation
    for a, b in _runs(rest):
        if t[b - 1] - t[a] < min_rest_s:
            continue
        end = t >= t[b - 1] - window_s
        ocv = float(np.mean(v[a:b][end[a:b]]))
        if pts and ocv > pts[-1][1] - min_drop:
            break  # the pack no longer falls: it is at its end, the test ends here
        pts.append((float(q[b - 1]), ocv))
        if a > 0 and i[a - 1] > rest_current_a:
            relax += _relaxation(t, ocv - v, i, a, b)
        if ocv <= empty_v:
            break  # past empty: the last point, to interpolate to
    if len(pts) < 4:
        raise CalibrationError(f"OCV log: {len(pts)} rests of >= {min_rest_s:.0f} s; need >= 4")
    (q1, v1), (q2, v2) = pts[-2], pts[-1]
    if v2 - empty_v > 0.15 * spec.cells_series:
        raise CalibrationError(
            f"OCV log: the last rest reads {v2:.2f} V, far above empty ({empty_v:.2f} V): "
            "discharge further"
        )
    q_empty = q2 + (v2 - empty_v) * (q2 - q1) / (v1 - v2)
    cap = q_empty - pts[0][0]
    table = sorted(
        {(1.0 - (qk - pts[0][0]) / cap, vk) for qk, vk in pts if vk > empty_v} | {(0.0, empty_v)}
    )
    socs = [s for s, _ in table]
    socs[-1] = 1.0  # the first rest is full by definition
    return OcvFit(
        capacity_ah=float(cap),
        r0_ohm=_r0(v, i, rest_current_a),
        r1_ohm=float(np.median([r for _, r in relax])) if relax else chem.CELL_R1_OHM * 4,
        c1_f=float(np.median([tau / r for tau, r in relax])) if relax else chem.CELL_C1_F / 4,
        ocv_soc=tuple(float(s) for s in socs),
        ocv_v=tuple(float(x) for _, x in table),
        rests=len(pts),
    )


def _median5(x: np.ndarray) -> np.ndarray:
    """Running median of 5 samples (the ends padded with their edge values)."""
    p = np.pad(x, 2, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(p, 5), axis=1)


def _r0(v: np.ndarray, i: np.ndarray, rest_current_a: float) -> float:
    """Median -dV / dI (ohm) over the samples where the current steps by more than half the
    largest step and by more than the rest band (the load edges)."""
    di = np.diff(i)
    big = max(rest_current_a, 0.5 * float(np.abs(di).max()))
    k = np.flatnonzero(np.abs(di) > big)
    if k.size == 0:
        raise CalibrationError("OCV log: no current step to measure R0 on")
    return float(np.median(-np.diff(v)[k] / di[k]))


def _relaxation(
    t: np.ndarray, y: np.ndarray, i: np.ndarray, a: int, b: int
) -> list[tuple[float, float]]:
    """(tau s, R1 ohm) from the relaxation over samples [a, b): ``y`` = the rest's OCV - V (V),
    after a pulse of current ``i[a - 1]`` (A) that began at the last sample below half of it.
    y = v0 exp(-t / tau) is fitted by least squares over the rest's first 600 s (tau on a log
    grid, v0 in closed form for each); v0 = I R1 (1 - exp(-T / tau)) for a pulse of T s."""
    tr, yr = t[a:b] - t[a - 1], y[a:b]
    first = tr <= 600.0
    tr, yr = tr[first], yr[first]
    if tr.size < 10 or yr[0] <= 0.0:
        return []
    taus = np.geomspace(1.0, 300.0, 400)
    e = np.exp(-tr[None, :] / taus[:, None])
    v0 = (e @ yr) / np.einsum("ij,ij->i", e, e)
    k = int(np.argmin(((yr[None, :] - v0[:, None] * e) ** 2).sum(axis=1)))
    if not 0 < k < taus.size - 1 or v0[k] <= 0.0:
        return []  # at the edge of the grid: no relaxation of that kind in this rest
    tau = float(taus[k])
    before = np.flatnonzero(i[:a] < 0.5 * i[a - 1])
    t_pulse = t[a - 1] - t[int(before[-1])] if before.size else t[a - 1] - t[0]
    return [(tau, float(v0[k]) / (float(i[a - 1]) * -math.expm1(-t_pulse / tau)))]
