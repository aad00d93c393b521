"""What a scenario is: the frozen, validated sections ``sim.scenario`` builds from TOML, and the
piecewise-constant ``Schedule`` of its tables. Each field declares its type, default and the
values it accepts (``sim.scenario_fields``: pydantic checks them); reading TOML and the checks
that span fields live in ``sim.scenario`` and ``sim.scenario_checks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated

from sim.scenario_fields import (
    PYDANTIC_CONFIG,
    Flag,
    Integer,
    Number,
    Rows2,
    Rows3,
    Text,
    one_of,
    rule,
    timed_rows,
    within,
)

TERRAINS = ("flat", "slope", "grid", "step", "ramp")
DRIVE_MODES = ("open-loop", "hold", "closed-loop")
# ramp: how far the incline's box reaches below the floor, perpendicular to its face, m; its
# underside then stays below the floor up to the top edge, so no side of it overhangs
RAMP_SINK_M = 0.05
RAMP_SLOPE_DEG = 8.0  # ramp: the parser's slope_deg when a ramp scenario does not give one
TERRAIN_KEYS: dict[str, set[str]] = {
    "flat": set(),
    "slope": {"slope_deg"},
    "grid": {"amplitude", "size"},
    "step": {"height", "gap"},
    "ramp": {"slope_deg", "ramp_start", "ramp_length", "plateau_length", "ramp_width",
             "crest_radius"},
}  # fmt: skip
"""The [terrain] keys each kind uses; another one is an error (it would be silently ignored)."""


@dataclass(frozen=True)
class Terrain:
    """Ground under the rover."""

    __pydantic_config__ = PYDANTIC_CONFIG

    kind: Annotated[Text, one_of(TERRAINS)] = "flat"
    # slope, ramp: degrees, positive = uphill towards +x (a ramp scenario without the key gets
    # RAMP_SLOPE_DEG: the firmware climbs 8 deg at 1 m/s, not 15 deg, within its 5 A limit)
    slope_deg: Annotated[Number, within(-30.0, 30.0, "deg")] = 15.0
    # step: height above the ground, m
    height: Annotated[Number, within(0.0, 0.2, "m", above=True)] = 0.02
    # step: gap between the shell and the step edge at t = 0 along +x, m
    gap: Annotated[Number, within(0.0, 5.0, "m")] = 0.0
    amplitude: Annotated[Number, within(0.0, 1.0, "m")] = 0.2  # grid: sinusoid's peak height, m
    size: Annotated[Number, within(2.0, 200.0, "m")] = 20.0  # grid: square heightfield's side, m
    # ramp: flat floor, then an incline of slope_deg rising towards +x, then a plateau at its
    # top height ramp_length * tan(slope_deg), then a drop back to the floor
    # ramp: x of the incline's foot, where it leaves the floor, m
    ramp_start: Annotated[Number, within(-100.0, 100.0, "m")] = 6.0
    # ramp: horizontal run of the incline, foot to top edge, m
    ramp_length: Annotated[Number, within(0.5, 100.0, "m")] = 4.0
    # ramp: run of the plateau along +x after the top edge, m
    plateau_length: Annotated[Number, within(0.5, 200.0, "m")] = 20.0
    # ramp: width of incline and plateau across y, centred on y = 0, m
    ramp_width: Annotated[Number, within(1.0, 100.0, "m")] = 10.0
    # ramp: radius of the rounded top edge (a cylinder tangent to the incline and the plateau),
    # m; 0 = a sharp edge, which two boxes share and the shell rolls over on two contacts
    crest_radius: Annotated[Number, within(0.0, 5.0, "m")] = 2.0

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

    __pydantic_config__ = PYDANTIC_CONFIG

    mode: Annotated[Text, one_of(DRIVE_MODES)] = "open-loop"
    # [t s, motor1 A, motor2 A]
    currents: Annotated[
        Rows3, timed_rows(lambda r: abs(r[1]) <= 50 and abs(r[2]) <= 50, "must be within +-50 A")
    ] = ((0.0, 0.0, 0.0),)
    hold: Annotated[Rows3, timed_rows()] = ()  # [t s, forward deg, lateral deg]
    # closed-loop: operator references for the C firmware, [t s, speed m/s, lateral deg]
    reference: Annotated[
        Rows3,
        timed_rows(
            lambda r: abs(r[1]) <= 5 and abs(r[2]) <= 60,
            "speeds must be within +-5 m/s and lateral angles within +-60 deg",
        ),
    ] = ()
    # s between MANUAL_CONTROL frames (QGroundControl: 25 Hz)
    command_period: Annotated[Number, within(0.0, 1.0, "s", above=True)] = 0.04
    # [t_from, t_to] s: no commands arrive
    link_down: Annotated[
        Rows2,
        rule(
            lambda rows: all(b > a >= 0 for a, b in rows),
            "rows must be [t_from, t_to] with 0 <= t_from < t_to",
        ),
    ] = ()


@dataclass(frozen=True)
class Physics:
    """Integration and model options."""

    __pydantic_config__ = PYDANTIC_CONFIG

    timestep: Annotated[Number, within(0.0001, 0.005, "s")] = 0.001  # physics step, s
    # twin tick (drive chain, battery, sensor sampling), s: a whole number of timesteps
    tick: Number = 0.002
    dissipation: Flag = True  # False: no rolling/torsional friction, no joint damping
    # pendulum lateral travel allowed by the main shaft, deg
    lateral_limit_deg: Annotated[Number, within(0.0, 60.0, "deg", above=True)] = 30.0
    # shell-ground torsional (drilling) friction, m: MuJoCo's condim-6 second coefficient, a
    # torque limit of torsional_friction * N inside the elliptic cone (rover.xml's value)
    torsional_friction: Annotated[
        Number,
        within(0.0001, 0.25, "m", note=" (the shell radius)"),
    ] = 0.005


_HALF_TURN = rule(lambda v: v is None or abs(v) <= 180, "must be within -180..180 deg")


@dataclass(frozen=True)
class Initial:
    """State at t = 0."""

    __pydantic_config__ = PYDANTIC_CONFIG

    # pendulum forward angle; None = first hold row, else 0
    forward_deg: Annotated[Number | None, _HALF_TURN] = None
    lateral_deg: Annotated[Number | None, _HALF_TURN] = None
    soc: Annotated[Number, within(0.0, 1.0)] = 1.0  # battery state of charge, 0..1
    # the shell is held in place (by hand) until this time, s (0..duration)
    release_s: Number = 0.0
    # heading at t = 0, deg CCW from +x (+x is uphill on a slope)
    heading_deg: Annotated[Number, _HALF_TURN] = 0.0


@dataclass(frozen=True)
class Sensors:
    """Virtual sensor options."""

    __pydantic_config__ = PYDANTIC_CONFIG

    noise: Flag = True  # False: ideal sensors (no noise, bias, drift or scale error)


@dataclass(frozen=True)
class Battery:
    """The twin's pack options (sim.battery)."""

    __pydantic_config__ = PYDANTIC_CONFIG

    # True: the thesis pack as one unit drawn from the seed (OCV offset, capacity, R0:
    # sim.battery.unit_variation); False: the type's exact values (closed-form tests)
    unit_variation: Flag = True


RADIO_MODELS = ("nrf24", "ideal")


@dataclass(frozen=True)
class Radio:
    """The air link between the ground station and the rover (drive.mode = "closed-loop")."""

    __pydantic_config__ = PYDANTIC_CONFIG

    # nrf24: Enhanced ShockBurst model (protocol/nrf24.py); ideal: a pipe
    model: Annotated[Text, one_of(RADIO_MODELS)] = "nrf24"
    # bit/s: 250000, 1000000 or 2000000
    air_rate: Annotated[
        Integer,
        rule(
            lambda v: v in (250_000, 1_000_000, 2_000_000),
            "must be 250000, 1000000 or 2000000 bit/s, got {v}",
        ),
    ] = 250_000
    # long-run fraction of packets lost on air, 0..0.99 (with bursts: sim.scenario_checks)
    loss: Annotated[Number, within(0.0, 1.0)] = 0.0
    # mean loss burst, packets (1 = independent losses)
    mean_burst: Annotated[Number, rule(lambda v: v >= 1.0, "must be >= 1, got {v}")] = 1.0
    arc: Annotated[Integer, within(0, 15)] = 15  # auto-retransmit count, 0..15
    # auto-retransmit delay, 250..4000 us in 250 us steps
    ard_us: Annotated[
        Number,
        rule(
            lambda v: 1 <= round(v / 250.0) <= 16 and abs(v / 250.0 - round(v / 250.0)) < 1e-9,
            "must be 250..4000 us in steps of 250 us, got {v}",
        ),
    ] = 1500.0


def _calibrations() -> tuple[str, ...]:
    from sim.imu_calibration import CALIBRATIONS  # numpy: asked only when a scenario is checked

    return tuple(CALIBRATIONS)


@dataclass(frozen=True)
class Firmware:
    """The C firmware core in the loop (drive.mode = "closed-loop")."""

    __pydantic_config__ = PYDANTIC_CONFIG

    # control period, s (a whole number of twin ticks)
    tick: Annotated[Number, within(0.001, 0.1, "s")] = 0.01
    # overrides of the core's parameter table, (name, value) sorted by name
    params: tuple[tuple[Text, Number], ...] = ()
    # MAVLink signing key file for the core's link (docs/signing.md; spherebench keygen), "" = off.
    # The path only: the scenario is published and logged, the key never is.
    signing_key_file: Text = ""
    # The Mega's timing in the loop (sim/mega_timing.py): 1 = the flight image, 2 = every delay
    # doubled (margin), 0 = the ideal instantaneous loop. The parts, each at its datasheet or
    # simavr value by default: MPU-6050 DLPF_CFG, sample-to-setpoint time, ESCON set-value lag.
    timing_scale: Annotated[Number, within(0.0, 10.0, note=" (1 = the Mega, 0 = no delays)")] = 1.0
    # The box accelerometer's stored per-unit calibration (sim/imu_calibration.py):
    # "six_position" = the twin unit's offsets and sensitivities within the procedure's
    # residual, "none" = the datasheet nominals (a unit nobody calibrated).
    accel_calibration: Annotated[Text, one_of(_calibrations, quoted=True)] = "six_position"
    dlpf_cfg: Annotated[
        Integer, rule(lambda v: 0 <= v <= 6, "must be an MPU-6050 DLPF_CFG 0..6, got {v}")
    ] = 3
    compute_delay_s: Annotated[Number, within(0.0, 0.05, "s")] = 0.0053
    escon_tau_s: Annotated[Number, within(0.0, 0.05, "s")] = 0.000512


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    __pydantic_config__ = PYDANTIC_CONFIG

    duration: Annotated[Number, rule(lambda v: v > 0, "must be > 0 s, got {given}")]  # s
    seed: Annotated[Integer, rule(lambda v: v >= 0, "must be >= 0, got {v}")] = 1
    name: Text = ""
    description: Text = ""
    trace_period: Number = 0.01  # s between trace rows (a whole number of twin ticks)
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
