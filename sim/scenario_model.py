"""What a scenario is: the frozen, validated sections ``sim.scenario`` builds from TOML, and the
piecewise-constant ``Schedule`` of its tables. Values only; parsing and checks live in
``sim.scenario``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

TERRAINS = ("flat", "slope", "grid", "step", "ramp")
DRIVE_MODES = ("open-loop", "hold", "closed-loop")
# ramp: how far the incline's box reaches below the floor, perpendicular to its face, m; its
# underside then stays below the floor up to the top edge, so no side of it overhangs
RAMP_SINK_M = 0.05
RAMP_SLOPE_DEG = 8.0  # ramp: the parser's slope_deg when a ramp scenario does not give one


@dataclass(frozen=True)
class Terrain:
    """Ground under the rover."""

    kind: str = "flat"  # flat | slope | grid | step | ramp
    # slope, ramp: degrees, positive = uphill towards +x (a ramp scenario without the key gets
    # RAMP_SLOPE_DEG: the firmware climbs 8 deg at 1 m/s, not 15 deg, within its 5 A limit)
    slope_deg: float = 15.0
    height: float = 0.02  # step: height above the ground, m
    gap: float = 0.0  # step: gap between the shell and the step edge at t = 0 along +x, m
    amplitude: float = 0.2  # grid: peak height of the sinusoid, m
    size: float = 20.0  # grid: side of the square heightfield, m
    # ramp: flat floor, then an incline of slope_deg rising towards +x, then a plateau at its
    # top height ramp_length * tan(slope_deg), then a drop back to the floor
    ramp_start: float = 6.0  # ramp: x of the incline's foot, where it leaves the floor, m
    ramp_length: float = 4.0  # ramp: horizontal run of the incline, foot to top edge, m
    plateau_length: float = 20.0  # ramp: run of the plateau along +x after the top edge, m
    ramp_width: float = 10.0  # ramp: width of incline and plateau across y, centred on y = 0, m
    # ramp: radius of the rounded top edge (a cylinder tangent to the incline and the plateau),
    # m; 0 = a sharp edge, which two boxes share and the shell rolls over on two contacts
    crest_radius: float = 2.0

    @property
    def ramp_top_x(self) -> float:
        """ramp: x of the incline's top edge, where the plateau begins, m."""
        return self.ramp_start + self.ramp_length

    @property
    def ramp_height(self) -> float:
        """ramp: height of the plateau above the floor, ramp_length * tan(slope_deg), m."""
        return self.ramp_length * math.tan(math.radians(self.slope_deg))

    @property
    def ramp_thickness(self) -> float:
        """ramp: thickness of the incline's box perpendicular to its face, m: deep enough that
        its underside is below the floor everywhere from the foot to the top edge."""
        return self.ramp_height * math.cos(math.radians(self.slope_deg)) + RAMP_SINK_M

    @property
    def ramp_min_plateau(self) -> float:
        """ramp: shortest plateau_length (m): the plateau must cover the incline box's lower
        end, which leans forward under it by thickness * sin(slope_deg), and the crest's
        cylinder, which reaches crest_radius * (tan(slope_deg / 2) + 1) past the top edge."""
        a = math.radians(self.slope_deg)
        crest = self.crest_radius * (math.tan(a / 2.0) + 1.0)
        return max(self.ramp_thickness * math.sin(a), crest)


@dataclass(frozen=True)
class Drive:
    """What moves the pendulum: open-loop motor currents, or the ideal validation servo."""

    mode: str = "open-loop"
    currents: tuple[tuple[float, float, float], ...] = (
        (0.0, 0.0, 0.0),
    )  # [t s, motor1 A, motor2 A]
    hold: tuple[tuple[float, float, float], ...] = ()  # [t s, forward deg, lateral deg]
    # closed-loop: operator references for the C firmware, [t s, speed m/s, lateral deg]
    reference: tuple[tuple[float, float, float], ...] = ()
    command_period: float = 0.04  # s between MANUAL_CONTROL frames (QGroundControl: 25 Hz)
    link_down: tuple[tuple[float, float], ...] = ()  # [t_from, t_to] s: no commands arrive


@dataclass(frozen=True)
class Physics:
    """Integration and model options."""

    timestep: float = 0.001  # physics step, s
    tick: float = 0.002  # twin tick (drive chain, battery, sensor sampling), s
    dissipation: bool = True  # False: no rolling/torsional friction, no joint damping
    lateral_limit_deg: float = 30.0  # pendulum lateral travel allowed by the main shaft, deg
    # shell-ground torsional (drilling) friction, m: MuJoCo's condim-6 second coefficient, a
    # torque limit of torsional_friction * N inside the elliptic cone (rover.xml's value)
    torsional_friction: float = 0.005


@dataclass(frozen=True)
class Initial:
    """State at t = 0."""

    forward_deg: float | None = None  # pendulum forward angle; None = first hold row, else 0
    lateral_deg: float | None = None
    soc: float = 1.0  # battery state of charge, 0..1
    release_s: float = 0.0  # the shell is held in place (by hand) until this time, s
    heading_deg: float = 0.0  # heading at t = 0, deg CCW from +x (+x is uphill on a slope)


@dataclass(frozen=True)
class Sensors:
    """Virtual sensor options."""

    noise: bool = True  # False: ideal sensors (no noise, bias, drift or scale error)


@dataclass(frozen=True)
class Battery:
    """The twin's pack options (sim.battery)."""

    # True: the thesis pack as one unit drawn from the seed (OCV offset, capacity, R0:
    # sim.battery.unit_variation); False: the type's exact values (closed-form tests)
    unit_variation: bool = True


RADIO_MODELS = ("nrf24", "ideal")


@dataclass(frozen=True)
class Radio:
    """The air link between the ground station and the rover (drive.mode = "closed-loop")."""

    model: str = "nrf24"  # nrf24: Enhanced ShockBurst model (protocol/nrf24.py); ideal: a pipe
    air_rate: int = 250_000  # bit/s: 250000, 1000000 or 2000000
    loss: float = 0.0  # long-run fraction of packets lost on air, 0..0.99
    mean_burst: float = 1.0  # mean loss burst, packets (1 = independent losses)
    arc: int = 15  # auto-retransmit count, 0..15
    ard_us: float = 1500.0  # auto-retransmit delay, 250..4000 us in 250 us steps


@dataclass(frozen=True)
class Firmware:
    """The C firmware core in the loop (drive.mode = "closed-loop")."""

    tick: float = 0.01  # control period, s (a whole number of twin ticks)
    params: tuple[tuple[str, float], ...] = ()  # overrides of the core's parameter table
    # MAVLink signing key file for the core's link (SIGNING.md; spherebench keygen), "" = off.
    # The path only: the scenario is published and logged, the key never is.
    signing_key_file: str = ""
    # The Mega's timing in the loop (sim/mega_timing.py): 1 = the flight image, 2 = every delay
    # doubled (margin), 0 = the ideal instantaneous loop. The parts, each at its datasheet or
    # simavr value by default: MPU-6050 DLPF_CFG, sample-to-setpoint time, ESCON set-value lag.
    timing_scale: float = 1.0
    # The box accelerometer's stored per-unit calibration (sim/imu_calibration.py):
    # "six_position" = the twin unit's offsets and sensitivities within the procedure's
    # residual, "none" = the datasheet nominals (a unit nobody calibrated).
    accel_calibration: str = "six_position"
    dlpf_cfg: int = 3
    compute_delay_s: float = 0.0053
    escon_tau_s: float = 0.000512


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    duration: float
    seed: int = 1
    name: str = ""
    description: str = ""
    trace_period: float = 0.01  # s between trace rows
    terrain: Terrain = field(default_factory=Terrain)
    drive: Drive = field(default_factory=Drive)
    physics: Physics = field(default_factory=Physics)
    initial: Initial = field(default_factory=Initial)
    sensors: Sensors = field(default_factory=Sensors)
    battery: Battery = field(default_factory=Battery)
    firmware: Firmware = field(default_factory=Firmware)
    radio: Radio = field(default_factory=Radio)


class Schedule:
    """A piecewise-constant table of ``[t, a, b]`` rows, each held until the next row."""

    def __init__(self, rows: tuple[tuple[float, float, float], ...]) -> None:
        self.rows = rows
        self._i = 0

    def at(self, t: float) -> tuple[float, float]:
        """The (a, b) in force at time ``t`` (s); before the first row, (0, 0). ``t`` must not
        decrease between calls."""
        rows = self.rows
        while self._i + 1 < len(rows) and rows[self._i + 1][0] <= t + 1e-12:
            self._i += 1
        r = rows[self._i]
        return (r[1], r[2]) if r[0] <= t + 1e-12 else (0.0, 0.0)
