"""The rover's parts (thesis chapter 3 tables 3.1-3.6 and table 4.1; the datasheets named).

Names end in their unit. Values are the design's, not tuned: the twin draws its per-unit
variation around them, the estimators assume them.
"""

from __future__ import annotations

G0_MPS2 = 9.80665
"""Standard gravity, m/s² (the MPU-6050's 1 g)."""

# --- shell and pendulum (table 4.1) ---------------------------------------------------------

SHELL_RADIUS_M = 0.25
"""Shell radius R, m (a 0.5 m ball; geom ``shell`` in sim/models/rover.xml)."""
PENDULUM_COM_M = 0.1336
"""Pendulum centre of mass below the main shaft, m (rover.xml body ``pendulum_mass``)."""

# --- pendulum drive chain: Maxon RE 40, GP 42 C, belt, differential (table 3.1) -------------

MOTOR_KT_NM_PER_A = 0.0302
"""Pendulum motor torque constant k_T, N m/A (Maxon RE 40, 30.2 mN m/A)."""
MOTOR_KV_RPM_PER_V = 317.0
"""Pendulum motor speed constant k_V, rpm/V."""
MOTOR_RA_OHM = 0.299
"""Pendulum motor terminal resistance R_a, Ω."""
MOTOR_EFFICIENCY = 0.91
"""η_M: shaft torque = η_M k_T I (eq. 3.5)."""
GEAR_RATIO = 81.0
"""GP 42 C gearhead ratio, motor turns per output turn (81:1)."""
ETA_GEARHEAD = 0.72
"""η_G, GP 42 C gearhead efficiency."""
ETA_BELT = 0.95
"""η_B, belt efficiency."""
ETA_DIFFERENTIAL = 0.98
"""η_D, differential box efficiency."""

# --- ESCON 50/5 in current mode (datasheet) -------------------------------------------------

DRIVER_I_CONTINUOUS_A = 5.0
"""ESCON 50/5 continuous output current, A."""
DRIVER_I_PEAK_A = 15.0
"""ESCON 50/5 peak output current, A."""

# --- sensors --------------------------------------------------------------------------------

ACCEL_LSB_PER_G = 8192.0
"""MPU-6050 accelerometer at AFS_SEL = 1 (±4 g): LSB per g."""
GYRO_LSB_PER_DPS = 65.5
"""MPU-6050 gyro at FS_SEL = 1 (±500 °/s): LSB per °/s."""
ENCODER_COUNTS_PER_TURN = 2000
"""HEDL 5540 quadrature counts per motor turn (500 CPT x 4)."""
