"""The rover twin: MuJoCo plant + drive chain + battery truth + virtual sensors, advanced one
tick at a time in lockstep. It never reads the wall clock; ``now`` is simulated time.

One tick (``physics.tick`` s, a whole number of physics steps) is one call into the C drive
chain (sim/native_drive.py), which runs sim/drive.py's driver model for both motors at every
physics step, from that step's motor speeds, with the setpoints and the pack voltage held over
the tick; then a battery step with the tick-mean pack current, and sensor truth recording. So
the tick length sets only how often setpoints, pack voltage and sensors are exchanged, not how
finely the drive chain is integrated. Scenario logic (what currents to ask for) lives in
``sim.runner``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hardware.rover import SHELL_RADIUS_M
from sim.battery import BatteryPack, PackParams, unit_variation
from sim.drive import DriveParams
from sim.native_drive import DriveChainDivergedError, NativeDriveChain, NativeDriveNotBuiltError
from sim.scenario import Scenario, ScenarioError
from sim.scene import HOLD_SERVO_KI, HOLD_SERVO_KP, HOLD_SERVO_KV, build_scene
from sim.sensor_suite import SensorBatch, SensorSuite
from sim.sensors import AdcSpec, ImuSpec

_IMU_SENSORS = (
    "imu_pendulum_gyro",
    "imu_pendulum_accel",
    "imu_differential_gyro",
    "imu_differential_accel",
)


class SimulationError(RuntimeError):
    """The physics diverged (non-finite state), or the twin cannot run."""


@dataclass(frozen=True)
class Truth:
    """Ground truth at one instant (world frame, SI units)."""

    t: float  # simulated time, s
    pos: tuple[float, float, float]  # shell centre, m
    vel: tuple[float, float, float]  # shell centre velocity, m/s
    speed: float  # signed horizontal speed along the heading (+ = forward), m/s
    heading: float  # yaw of the forward direction, rad
    forward: float  # pendulum-assembly forward angle from the downward vertical, rad
    lateral: float  # pendulum lateral angle out of the forward-vertical plane, rad
    forward_rate: float  # pendulum_forward joint rate relative to the shell, rad/s
    lateral_rate: float  # pendulum_lateral joint rate, rad/s
    shell_spin: float  # shell angular velocity about the main shaft (+ rolls forward), rad/s
    shell_angvel: tuple[float, float, float]  # shell angular velocity, rad/s
    motor_speed: tuple[float, float]  # motor shaft speeds, rad/s
    motor_current: tuple[float, float]  # actual motor currents, A
    motor_setpoint: tuple[float, float]  # requested motor currents, A
    motor_voltage: tuple[float, float]  # motor terminal voltages, V
    pack_current: float  # current drawn from the pack, A (+ = discharge)
    pack_voltage: float  # pack terminal voltage, V
    soc: float  # battery state of charge, 0..1


def assembly_angles(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pendulum-assembly angles from body orientations.

    ``frames`` is (n, 3, 9): row-major world rotation matrices of the shell, the differential
    and the pendulum. Returns the forward angle (rad, the differential's downward axis from the
    vertical, + towards the heading), the lateral angle (rad, the pendulum's downward axis out
    of the forward-vertical plane, + to the left) and the horizontal heading unit vectors
    (n, 3), the forward direction perpendicular to the main shaft.
    """
    shaft = frames[:, 0, [1, 4, 7]]  # shell y axis = main shaft
    fwd = np.stack([shaft[:, 1], -shaft[:, 0], np.zeros(len(shaft))], axis=1)  # shaft × up
    norm = np.hypot(fwd[:, 0], fwd[:, 1])
    fwd = np.where(norm[:, None] > 1e-9, fwd / np.maximum(norm, 1e-12)[:, None], [1.0, 0.0, 0.0])
    left = np.stack([-fwd[:, 1], fwd[:, 0], np.zeros(len(fwd))], axis=1)
    down_d = -frames[:, 1, [2, 5, 8]]
    down_p = -frames[:, 2, [2, 5, 8]]
    forward = np.arctan2(np.einsum("ij,ij->i", down_d, fwd), -down_d[:, 2])
    lateral = np.arcsin(np.clip(np.einsum("ij,ij->i", down_p, left), -1.0, 1.0))
    return forward, lateral, fwd


SNAPSHOT_WIDTH = 50


def decode_snapshots(raw: np.ndarray) -> dict[str, np.ndarray]:
    """Named ground-truth columns (SI units, angles in rad) from (n, SNAPSHOT_WIDTH) rows
    written by ``Twin.snapshot``."""
    frames = raw[:, 10:37].reshape(-1, 3, 9)
    forward, lateral, fwd = assembly_angles(frames)
    rot = frames[:, 0].reshape(-1, 3, 3)
    w_world = np.einsum("nij,nj->ni", rot, raw[:, 7:10])  # free-joint angular velocity is local
    shaft = frames[:, 0, [1, 4, 7]]
    vel = raw[:, 4:7]
    cols = {
        "t": raw[:, 0], "x": raw[:, 1], "y": raw[:, 2], "z": raw[:, 3],
        "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2],
        "speed": np.einsum("ij,ij->i", vel, fwd),
        "heading": np.arctan2(fwd[:, 1], fwd[:, 0]),
        "forward": forward, "lateral": lateral,
        "forward_rate": raw[:, 37], "lateral_rate": raw[:, 38],
        "shell_spin": np.einsum("ij,ij->i", w_world, shaft),
        "wx": w_world[:, 0], "wy": w_world[:, 1], "wz": w_world[:, 2],
    }  # fmt: skip
    names = (
        "motor1_speed_rad_s", "motor2_speed_rad_s", "motor1_setpoint_a", "motor2_setpoint_a",
        "motor1_current_a", "motor2_current_a", "motor1_voltage_v", "motor2_voltage_v",
        "pack_current_a", "pack_voltage_v", "soc",
    )  # fmt: skip
    for k, name in enumerate(names):
        cols[name] = raw[:, 39 + k]
    return cols


class Twin:
    """The rover plant, advanced in lockstep by ``tick``.

    ``imu`` and ``adc`` override the sensor specs (default: 250 Hz IMUs, 50 Hz ADC); their rates
    must divide the tick rate, so e.g. a 10 ms tick needs an IMU rate of 100 Hz or 50 Hz.
    ``record_sensors = False`` stops the batch recording (``drain_sensors``): for a consumer that
    samples the same sensor models live, one instant at a time (``sim.sensor_stream``).
    ``pack`` is the exact unit to fly; None: the thesis pack, varied per the scenario seed
    unless ``[battery] unit_variation = false`` (``sim.battery.unit_variation``)."""

    def __init__(
        self,
        scenario: Scenario,
        drive: DriveParams | None = None,
        pack: PackParams | None = None,
        imu: ImuSpec | None = None,
        adc: AdcSpec | None = None,
        record_sensors: bool = True,
    ) -> None:
        self.scenario = scenario
        ph = scenario.physics
        hold = scenario.drive.mode == "hold"
        built = build_scene(
            scenario.terrain, ph, hold_servos=hold, hand=scenario.initial.release_s > 0.0
        )
        self.model = built.model
        self.data = mujoco.MjData(self.model)
        self.substeps = round(ph.tick / ph.timestep)
        self.tick_s = self.substeps * self.model.opt.timestep
        self.ticks = 0
        try:
            self.drive_chain = NativeDriveChain(self.model, self.data, drive or DriveParams())
        except NativeDriveNotBuiltError as exc:
            raise SimulationError(str(exc)) from None
        self.drivers = self.drive_chain.drivers  # sim.drive.MotorDriver interface, C state
        self._advance = self.drive_chain.advance
        self._dc_out = self.drive_chain.out
        self._dc_st = (self.drivers[0].raw_state, self.drivers[1].raw_state)
        if pack is None:  # the thesis pack as one unit of the seed, unless the scenario says not
            pack = PackParams()
            if scenario.battery.unit_variation:
                pack = unit_variation(pack, scenario.seed)
        self.battery = BatteryPack(pack, soc=scenario.initial.soc)
        try:
            self.sensors = SensorSuite(
                scenario.seed, self.tick_s, noise=scenario.sensors.noise, imu=imu, adc=adc
            )
        except ValueError as exc:
            raise ScenarioError(
                f"[physics] tick = {ph.tick} s does not suit the sensors: {exc}"
            ) from None
        self.setpoint = (0.0, 0.0)
        self.pack_current = 0.0
        self.max_motor_current = 0.0

        m = self.model
        self._adr = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)}
        self._m_ang = (self._adr["motor1_angle"], self._adr["motor2_angle"])
        self.record_sensors = record_sensors
        self._truth_idx = np.array(
            [*(self._adr[n] + k for n in _IMU_SENSORS for k in range(3)), *self._m_ang],
            dtype=np.intp,
        )
        self._qadr_f = int(m.joint("pendulum_forward").qposadr[0])
        self._qadr_l = int(m.joint("pendulum_lateral").qposadr[0])
        self._dadr_f = int(m.joint("pendulum_forward").dofadr[0])
        self._dadr_l = int(m.joint("pendulum_lateral").dofadr[0])
        self._shell = m.body("shell").id
        self._diff = m.body("differential").id
        self._pend = m.body("pendulum").id
        self._bodies = np.array([self._shell, self._diff, self._pend], dtype=np.intp)
        self._hold_act = (
            (m.actuator("hold_pendulum_forward").id, m.actuator("hold_pendulum_lateral").id)
            if hold
            else None
        )
        self._hold_int = [0.0, 0.0]  # hold-servo integrators of the world-angle errors, rad s
        self._set_initial(built.start_pos)

    def _set_initial(self, start: tuple[float, float, float]) -> None:
        sc = self.scenario
        first_hold = sc.drive.hold[0] if sc.drive.hold else (0.0, 0.0, 0.0)
        fwd = sc.initial.forward_deg if sc.initial.forward_deg is not None else first_hold[1]
        lat = sc.initial.lateral_deg if sc.initial.lateral_deg is not None else first_hold[2]
        d = self.data
        d.qpos[:3] = start
        half = 0.5 * math.radians(sc.initial.heading_deg)  # a turn about the world vertical
        d.qpos[3:7] = (math.cos(half), 0.0, 0.0, math.sin(half))
        self._hand_eq: int | None = None
        if sc.initial.release_s > 0.0:
            d.mocap_pos[self.model.body("hand").mocapid[0]] = start
            self._hand_eq = self.model.equality("hand_hold").id
        d.qpos[self._qadr_f] = math.radians(fwd)
        d.qpos[self._qadr_l] = math.radians(lat)
        if self._hold_act is not None:
            d.ctrl[self._hold_act[0]] = d.qpos[self._qadr_f]
            d.ctrl[self._hold_act[1]] = d.qpos[self._qadr_l]
        mujoco.mj_forward(self.model, d)
        self.battery.step(0.0, 0.0)

    @property
    def now(self) -> float:
        """Simulated time, s."""
        return self.data.time

    def tick(self, setpoint_a: tuple[float, float]) -> None:
        """Advance one tick with motor current setpoints (A, motor 1 and motor 2), held over
        the tick's physics steps; the drivers update at every physics step."""
        d = self.data
        t0 = d.time
        if self._hand_eq is not None and t0 >= self.scenario.initial.release_s - 1e-9:
            d.eq_active[self._hand_eq] = 0  # the operator lets go
            self._hand_eq = None
        try:
            self._advance(
                float(setpoint_a[0]), float(setpoint_a[1]), self.battery.voltage, self.substeps
            )
        except DriveChainDivergedError as exc:
            t = t0 + self._dc_out.steps_done * self.model.opt.timestep
            raise SimulationError(f"physics diverged at t = {t:.3f} s ({exc})") from None
        out = self._dc_out
        if out.max_abs_current_a > self.max_motor_current:
            self.max_motor_current = out.max_abs_current_a
        self.setpoint = setpoint_a
        supply = out.supply_mean_a
        self.pack_current = supply
        v = self.battery.step(supply, self.tick_s)
        self.ticks += 1
        if self.record_sensors:
            self.sensors.record(self.ticks, d.time, d.sensordata, self._truth_idx, v, supply)

    def hold(self, forward_rad: float, lateral_rad: float) -> None:
        """Point the ideal validation servos so the pendulum assembly sits at ``forward_rad`` and
        ``lateral_rad`` from the vertical (world frame); only for ``drive.mode = "hold"``.

        The servos are MuJoCo position actuators on the relative joints; their stiffness acts
        on the world-angle error and, through a velocity feed-forward, their damping acts on
        the world angular rate, so a rolling shell does not drag the pendulum along."""
        if self._hold_act is None:
            raise RuntimeError("hold servos exist only in drive.mode = 'hold' scenarios")
        fwd, lat = self.pendulum_angles()
        d = self.data
        xm_shell = d.xmat[self._shell].reshape(3, 3)
        shaft = xm_shell[:, 1]
        w_shell = xm_shell @ d.qvel[3:6]
        w_diff = w_shell - d.qvel[self._dadr_f] * shaft  # pendulum_forward axis is -y
        lat_axis = d.xmat[self._diff].reshape(3, 3)[:, 0]
        ff = HOLD_SERVO_KV / HOLD_SERVO_KP
        err_f, err_l = forward_rad - fwd, lateral_rad - lat
        # integral action removes the steady error a finite stiffness leaves under gravity load
        self._hold_int[0] += err_f * self.tick_s
        self._hold_int[1] += err_l * self.tick_s
        ki = HOLD_SERVO_KI / HOLD_SERVO_KP
        d.ctrl[self._hold_act[0]] = (
            d.qpos[self._qadr_f] + err_f + ki * self._hold_int[0] + ff * float(w_shell @ shaft)
        )
        d.ctrl[self._hold_act[1]] = (
            d.qpos[self._qadr_l] + err_l + ki * self._hold_int[1] - ff * float(w_diff @ lat_axis)
        )

    def frames(self) -> np.ndarray:
        """Row-major rotation matrices (3, 9) of the shell, differential and pendulum now."""
        return self.data.xmat[self._bodies]

    def pendulum_angles(self) -> tuple[float, float]:
        """World forward and lateral angles of the pendulum assembly from the vertical, rad."""
        fwd, lat, _ = assembly_angles(self.frames()[None])
        return float(fwd[0]), float(lat[0])

    def snapshot(self, out: np.ndarray) -> None:
        """Write the raw state now into ``out`` (SNAPSHOT_WIDTH floats); cheap enough to call at
        the trace rate. ``decode_snapshots`` turns rows of these into named truth columns."""
        d = self.data
        dr0, dr1 = self._dc_st
        out[0] = d.time
        out[1:4] = d.qpos[:3]
        out[4:10] = d.qvel[:6]
        out[10:37] = d.xmat[self._bodies].ravel()
        out[37] = d.qvel[self._dadr_f]
        out[38] = d.qvel[self._dadr_l]
        out[39] = dr0.speed_rad_s  # the speed the drivers last worked at (eq. 3.6 consistent)
        out[40] = dr1.speed_rad_s
        out[41], out[42] = self.setpoint
        out[43] = dr0.current_a
        out[44] = dr1.current_a
        out[45] = dr0.voltage_v
        out[46] = dr1.voltage_v
        out[47] = self.pack_current
        out[48] = self.battery.voltage
        out[49] = self.battery.soc

    def truth(self) -> Truth:
        """Ground truth now (kept apart from the sensors, for checks and plots)."""
        row = np.empty((1, SNAPSHOT_WIDTH))
        self.snapshot(row[0])
        c = {k: float(v[0]) for k, v in decode_snapshots(row).items()}
        return Truth(
            t=c["t"],
            pos=(c["x"], c["y"], c["z"]),
            vel=(c["vx"], c["vy"], c["vz"]),
            speed=c["speed"],
            heading=c["heading"],
            forward=c["forward"],
            lateral=c["lateral"],
            forward_rate=c["forward_rate"],
            lateral_rate=c["lateral_rate"],
            shell_spin=c["shell_spin"],
            shell_angvel=(c["wx"], c["wy"], c["wz"]),
            motor_speed=(c["motor1_speed_rad_s"], c["motor2_speed_rad_s"]),
            motor_current=(c["motor1_current_a"], c["motor2_current_a"]),
            motor_setpoint=(c["motor1_setpoint_a"], c["motor2_setpoint_a"]),
            motor_voltage=(c["motor1_voltage_v"], c["motor2_voltage_v"]),
            pack_current=c["pack_current_a"],
            pack_voltage=c["pack_voltage_v"],
            soc=c["soc"],
        )

    def mechanical_energy(self) -> float:
        """Kinetic + potential energy of the plant (J), as MuJoCo computes it."""
        m, d = self.model, self.data
        m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        return float(d.energy[0] + d.energy[1])

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name, with their counts."""
        out = {}
        for w in mujoco.mjtWarning.__members__.values():
            if w.name == "mjNWARNING":
                continue
            n = int(self.data.warning[int(w)].number)
            if n:
                out[w.name] = n
        return out

    @property
    def sensor_truth_index(self) -> np.ndarray:
        """Indices into ``data.sensordata`` of the sensors' true inputs: pendulum gyro (3),
        accel (3), differential gyro (3), accel (3), motor 1 and 2 shaft angles (rad)."""
        return self._truth_idx

    def drain_sensors(self) -> SensorBatch:
        """Raw sensor samples taken since the last drain."""
        return self.sensors.drain()

    @property
    def radius(self) -> float:
        """Shell radius, m."""
        return SHELL_RADIUS_M
