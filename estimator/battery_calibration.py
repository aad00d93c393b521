"""Pack-voltage divider calibration from one reference voltmeter reading.

Pure logic: text and values in, values out (the caller reads and writes the file).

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
