"""The pack voltage divider's calibration file, read from disk (the TOML that
``estimator.battery_calibration`` writes at calibration and parses)."""

from __future__ import annotations

from pathlib import Path

from estimator.battery_calibration import CalibrationError, DividerCalibration, parse_calibration


def read_calibration(path: str | Path) -> DividerCalibration:
    """A calibration file (TOML, :mod:`estimator.battery_calibration`); one-line errors."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(
            f"{p}: cannot read the calibration file ({getattr(exc, 'strerror', None) or exc}); "
            "give the path of the TOML written at calibration"
        ) from None
    return parse_calibration(text, str(p))
