"""Every hardware fact of the rover in one place: the thesis's tables and the datasheets.

Pure constants (SI units, the unit in every name), imported by the twin (``sim``), the
estimators (``estimator``) and the ground station alike, so a number typed once cannot drift
between them. The MJCF (``sim/models/rover.xml``) carries the masses and inertias; tests check
that the facts it shares with this package (the shell radius, the pendulum's centre of mass)
agree, and that the firmware's defaults (``firmware/src/rc_core.c``) agree with the drive chain.
"""
