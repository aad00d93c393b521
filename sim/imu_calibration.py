"""The box accelerometer's per-unit calibration, as a user stores it before the first flight.

The MPU-6050's zero-g offset (+-50 mg X/Y, +-80 mg Z, datasheet) is up to 4.6 deg of tilt and
its sensitivity tolerance (+-3 %) up to 1.5 deg at a 30 deg tilt, so the firmware cannot learn
either at boot on unknown ground (a boot on a slope is not level). A user calibrates each unit
once on a fixture, the standard six-position procedure (each axis up and down, as ArduPilot's
accelerometer calibration and the MPU-6050 application notes do): the mean of the up and down
readings is the offset, half their difference over 1 g the sensitivity. The results go into
the firmware parameters ACC_OFF_X/Y/Z (m/s^2) and ACC_SCL_X/Y/Z.

What is left after it: the fixture's own tilt (0.1 deg of a machinist's level is 1.7 mg) and
the noise of a 2 s average (3 mg rms at 44 Hz over 500 samples, 0.13 mg) bound the offset
residual at about 2 mg per axis; the sensitivity residual at 0.2 %. ``six_position_params``
draws that residual around the twin unit's true errors, so the firmware flies with what a
careful user would have stored, never with the truth.
"""

from __future__ import annotations

import numpy as np

from hardware.rover import G0_MPS2

G0_M_S2 = G0_MPS2
OFFSET_RESIDUAL_MG = 2.0  # +- per axis after a six-position calibration, mg
SCALE_RESIDUAL = 0.002  # +- per axis, fraction
CALIBRATIONS = ("six_position", "none")


def six_position_params(
    bias_m_s2: np.ndarray, scale_error: np.ndarray, rng: np.random.Generator
) -> dict[str, float]:
    """Firmware parameters (accel_off_* m/s^2, accel_scl_*) for a unit whose true zero-g
    offsets are ``bias_m_s2`` (3, m/s^2) and sensitivity errors ``scale_error`` (3, fraction),
    each within the procedure's residual (uniform) of the truth."""
    u = rng.uniform(-1.0, 1.0, size=(2, 3))
    off = np.asarray(bias_m_s2, dtype=float) + u[0] * OFFSET_RESIDUAL_MG * 1e-3 * G0_M_S2
    scl = 1.0 + np.asarray(scale_error, dtype=float) + u[1] * SCALE_RESIDUAL
    out: dict[str, float] = {}
    for k, axis in enumerate("xyz"):
        out[f"accel_off_{axis}"] = float(off[k])
        out[f"accel_scl_{axis}"] = float(scl[k])
    return out
