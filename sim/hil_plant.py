"""The plant side of hardware in the loop over CAN: the closed-loop twin without its firmware.

Each control period the twin's virtual sensors are sampled live (sim.sensor_stream, as the
software-in-the-loop pilot does) and sent as the seven sample frames of protocol.hil_frames; the
board's SETPOINT frames set the drive chain's currents from the next twin tick on (the latest
one wins: the ESCON holds a setpoint until told otherwise). The scenario's scripted ground
station (sim.sil.ScriptedOperator: HEARTBEAT, MANUAL_CONTROL from the reference table, arm until
acknowledged) talks to the board's MAVLink side through the CAN tunnel frames; there is no radio
model in between, the CAN tunnel is the link.

``HilPlant`` is pure (frames in, frames out, the twin's own simulated clock); ``run_hil`` is
the thin edge that moves its frames over a python-can bus, paced to real time by sim.live.Pacer.
A ``FaultPlan`` withholds or delays sample frames, to prove the board's loss handling.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from protocol import hil_frames as hf
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS
from sim.firmware import MODES, default_params, steer_full_scale
from sim.live import MIN_SLEEP_S, Pacer
from sim.metrics import compute_metrics
from sim.runner import trace_columns
from sim.scenario import Scenario, Schedule
from sim.sensor_stream import SensorStream
from sim.sil import MAVLINK_PARAM_IDS, ScriptedOperator, closed_loop_twin, unit_calibration
from sim.twin import SNAPSHOT_WIDTH, SimulationError

BOARD_TICK_S = 0.01
"""The board's control period (rc_params_default tick_s): the plant samples at this rate."""


class HilError(ValueError):
    """A HIL run that cannot start or went wrong: one line naming the problem and the fix."""


class _Inbox(can.BufferedReader):
    """The frames python-can's receive thread hands over, and the error that stopped it."""

    def __init__(self) -> None:
        super().__init__()
        self.error: Exception | None = None

    def on_error(self, exc: Exception) -> None:
        """Called in the receive thread: keep the first error for the run loop to report."""
        if self.error is None:
            self.error = exc


@dataclass(frozen=True)
class FaultPlan:
    """Sample frames the plant withholds (``drop``: [t0, t1) windows, simulated s) or delays
    (``late``: (t, delay_s): the PEND_GYRO frame of the first sample at or after t goes out
    delay_s later)."""

    drop: tuple[tuple[float, float], ...] = ()
    late: tuple[tuple[float, float], ...] = ()


def parse_fault(text: str) -> tuple[str, tuple[float, float]]:
    """``drop:T0:T1`` or ``late:T:DELAY`` (seconds) -> (kind, (a, b)); HilError otherwise."""
    parts = text.split(":")
    usage = f"--fault {text!r}: expected drop:T0:T1 or late:T:DELAY (seconds)"
    if len(parts) != 3 or parts[0] not in ("drop", "late"):
        raise HilError(usage)
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise HilError(usage) from None
    if not (math.isfinite(a) and math.isfinite(b) and a >= 0):
        raise HilError(usage)
    if parts[0] == "drop" and not b > a:
        raise HilError(f"--fault {text!r}: the drop window must end after it starts")
    if parts[0] == "late" and not b > 0:
        raise HilError(f"--fault {text!r}: the delay must be > 0 s")
    return parts[0], (a, b)


@dataclass
class CanCounters:
    """What crossed the bus, from the plant's side."""

    tx: dict[str, int] = field(default_factory=lambda: {"sample": 0, "tunnel": 0})
    rx: dict[str, int] = field(
        default_factory=lambda: {"setpoint": 0, "status": 0, "tunnel": 0, "other": 0, "bad": 0}
    )
    tx_bytes_tunnel: int = 0
    rx_bytes_tunnel: int = 0
    tx_bits: int = 0  # worst-case wire bits (protocol.hil_frames.frame_bits), both ways
    rx_bits: int = 0
    samples_dropped: int = 0  # by the fault plan
    frames_delayed: int = 0  # by the fault plan
    setpoint_lag_max: int = 0  # samples sent after the one a setpoint answered, at its arrival
    setpoints_behind: int = 0  # setpoints answering an older sample than the latest sent


class HilPlant:
    """The twin's plant of ``scenario`` (closed-loop) for a board on CAN; see the module
    docstring. Call ``outgoing`` then ``step`` once per twin tick, ``receive`` per frame."""

    def __init__(self, scenario: Scenario, faults: FaultPlan = FaultPlan()) -> None:
        if scenario.drive.mode != "closed-loop":
            raise HilError(
                f'{scenario.name or "scenario"}: HIL needs [drive] mode = "closed-loop" '
                f"(the board flies it), got {scenario.drive.mode!r}"
            )
        uploaded = {"steer_mode"}  # sent over MAVLink PARAM_SET below
        others = set(dict(scenario.firmware.params)) - uploaded
        if others or abs(scenario.firmware.tick - BOARD_TICK_S) > 1e-9:
            raise HilError(
                f"{scenario.name or 'scenario'}: the board runs its own parameters "
                f"(tick {BOARD_TICK_S:g} s): drop [firmware] tick / [firmware.params] from the "
                "scenario (set parameters on the board over MAVLink PARAM_SET)"
            )
        self.scenario = scenario
        self.twin = twin = closed_loop_twin(scenario)
        self.stream = SensorStream(twin.sensors, BOARD_TICK_S)
        self.every = max(1, round(BOARD_TICK_S / twin.tick_s))
        adc_rate = twin.sensors.adc_model.spec.rate_hz
        self.adc_every = max(1, round(1.0 / (adc_rate * BOARD_TICK_S)))
        # the board flies its defaults and what is uploaded below (its steering mode)
        full_scale = steer_full_scale({**default_params(), **dict(scenario.firmware.params)})
        for t, v, steer in scenario.drive.reference:
            if (
                abs(math.radians(steer)) > full_scale + 1e-6
                or abs(v) > MANUAL_SPEED_FULL_SCALE_MPS + 1e-6
            ):
                raise HilError(
                    f"[drive] reference at t = {t:g} s is beyond what the board accepts "
                    f"(|speed| <= {MANUAL_SPEED_FULL_SCALE_MPS:g} m/s, "
                    f"|steer| <= {math.degrees(full_scale):.1f})"
                )
        # the board boots with its defaults: upload this unit's stored accelerometer
        # calibration over MAVLink, as its ground station would
        cal = {MAVLINK_PARAM_IDS[k]: v for k, v in unit_calibration(scenario, twin).items()}
        steer = dict(scenario.firmware.params).get("steer_mode")
        if steer is not None:  # taken while the board is still calibrating
            cal["STEER_MODE"] = steer
        self.ground = ScriptedOperator(
            Schedule(scenario.drive.reference),
            scenario.drive.command_period,
            full_scale,
            1,
            upload_params=cal,
        )
        self.faults = faults
        idx = twin.sensor_truth_index
        self._imu_idx = np.asarray(idx[:12])
        self._enc_idx = np.asarray(idx[12:14])
        self._truth = np.empty(12)
        self._imu = np.zeros(12, dtype=np.int16)
        self._enc = np.zeros(2, dtype=np.int32)
        self._adc = np.zeros(2, dtype=np.uint16)
        self._n_ticks = 0
        self._n_control = 0
        self.seq = -1  # seq of the latest sample sent
        self._late_done: set[int] = set()
        self._delayed: list[tuple[float, hf.Frame]] = []
        self.setpoint = (0.0, 0.0)
        self.board_mode: int | None = None
        self.plant_lost = False
        self.mode_changes: list[tuple[float, str]] = []
        self.plant_lost_changes: list[tuple[float, bool]] = []
        self.board: dict[str, int] = {}
        self.counters = CanCounters()
        self.trace_every = max(1, round(scenario.trace_period / twin.tick_s))
        n_max = round(scenario.duration / twin.tick_s) // self.trace_every + 2
        self._raw = np.empty((n_max, SNAPSHOT_WIDTH))
        twin.snapshot(self._raw[0])
        self._rows = 1

    @property
    def now(self) -> float:
        """Simulated time, s."""
        return self.twin.now

    def _dropped(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.faults.drop)

    def outgoing(self) -> list[hf.Frame]:
        """Frames due before the next twin tick: at a control instant the sample set (unless
        the fault plan withholds it) and the ground station's MAVLink bytes; any delayed frame
        now due."""
        t = self.twin.now
        out: list[hf.Frame] = []
        if self._n_ticks % self.every == 0:
            out += self._sample(t)
            up = self.ground.to_rover(t)
            tunnel = hf.tunnel_frames(up, hf.ID_MAVLINK_UP)
            self.counters.tx["tunnel"] += len(tunnel)
            self.counters.tx_bytes_tunnel += len(up)
            out += tunnel
        if self._delayed and self._delayed[0][0] <= t + 1e-9:
            due = [f for when, f in self._delayed if when <= t + 1e-9]
            self._delayed = [(w, f) for w, f in self._delayed if w > t + 1e-9]
            self.counters.tx["sample"] += len(due)
            out += due
        self.counters.tx_bits += sum(hf.frame_bits(len(d)) for _, d in out)
        return out

    def _sample(self, t: float) -> list[hf.Frame]:
        twin = self.twin
        sd = twin.data.sensordata
        np.take(sd, self._imu_idx, out=self._truth)
        self.stream.imu_into(self._truth, self._imu)
        self.stream.encoders_into(sd[self._enc_idx], self._enc)
        fresh = self._n_control % self.adc_every == 0
        if fresh:
            self.stream.adc_into(twin.battery.voltage, twin.pack_current, self._adc)
        self._n_control += 1
        self.seq = (self.seq + 1) & 0xFF
        if self._dropped(t):
            self.counters.samples_dropped += 1
            return []
        sample = hf.Sample(
            self.seq,
            round(t * 1e6) & 0xFFFFFFFF,
            tuple(int(v) for v in self._imu),
            (int(self._enc[0]), int(self._enc[1])),
            (int(self._adc[0]), int(self._adc[1])),
            fresh,
        )
        frames = hf.pack_sample(sample)
        for k, (t_late, delay) in enumerate(self.faults.late):
            if k not in self._late_done and t >= t_late - 1e-9:
                self._late_done.add(k)
                self._delayed.append((t + delay, frames[0]))
                self._delayed.sort(key=lambda e: e[0])
                self.counters.frames_delayed += 1
                frames = frames[1:]
                break
        self.counters.tx["sample"] += len(frames)
        return frames

    def receive(self, frame_id: int, data: bytes) -> None:
        """A frame from the board (any time between ticks)."""
        c, t = self.counters, self.twin.now
        c.rx_bits += hf.frame_bits(min(len(data), 8))
        try:
            if frame_id == hf.ID_SETPOINT:
                sp = hf.unpack_setpoint(data)
                c.rx["setpoint"] += 1
                self.setpoint = sp.current_a
                lag = (self.seq - sp.seq) & 0xFF
                c.setpoint_lag_max = max(c.setpoint_lag_max, lag)
                c.setpoints_behind += lag > 0
                if sp.mode != self.board_mode:
                    self.board_mode = sp.mode
                    name = MODES[sp.mode] if sp.mode < len(MODES) else str(sp.mode)
                    self.mode_changes.append((t, name))
                if sp.plant_lost != self.plant_lost:
                    self.plant_lost = sp.plant_lost
                    self.plant_lost_changes.append((t, sp.plant_lost))
            elif frame_id in (hf.ID_STATUS_A, hf.ID_STATUS_B):
                self.board.update(hf.unpack_status(frame_id, data))
                c.rx["status"] += 1
            elif frame_id == hf.ID_MAVLINK_DOWN:
                c.rx["tunnel"] += 1
                c.rx_bytes_tunnel += len(data)
                self.ground.from_rover(data, t)
            else:
                c.rx["other"] += 1
        except hf.HilFrameError:
            c.rx["bad"] += 1

    def step(self) -> None:
        """One twin tick on the setpoint in force, recording the trace."""
        twin = self.twin
        twin.tick(self.setpoint)
        self._n_ticks += 1
        if self._n_ticks % self.trace_every == 0 and self._rows < len(self._raw):
            twin.snapshot(self._raw[self._rows])
            self._rows += 1
        if self._n_ticks % 500 == 0 and not np.isfinite(twin.data.qpos).all():
            raise SimulationError(f"physics diverged at t = {twin.now:.3f} s (non-finite state)")

    def summary(self, wall_s: float, bitrate: int) -> dict:
        """Metrics of the run (sim.metrics), the board's last counters, the bus figures."""
        sc, twin, c = self.scenario, self.twin, self.counters
        trace = trace_columns(self._raw[: self._rows])
        metrics = compute_metrics(sc.drive.reference, trace, twin.now, sc.initial.release_s)
        metrics["max_motor_current_a"] = twin.max_motor_current
        load = (c.tx_bits + c.rx_bits) / wall_s / bitrate if wall_s > 0 else None
        return {
            "scenario": sc.name,
            "seed": sc.seed,
            "sim_seconds": twin.now,
            "wall_seconds": wall_s,
            "realtime_factor": twin.now / wall_s if wall_s > 0 else math.inf,
            "metrics": metrics,
            "modes": [{"t": t, "mode": m} for t, m in self.mode_changes],
            "plant_lost": [{"t": t, "lost": v} for t, v in self.plant_lost_changes],
            "can": {
                "frames_tx": dict(c.tx),
                "frames_rx": dict(c.rx),
                "tunnel_bytes_up": c.tx_bytes_tunnel,
                "tunnel_bytes_down": c.rx_bytes_tunnel,
                "samples_dropped_by_fault": c.samples_dropped,
                "frames_delayed_by_fault": c.frames_delayed,
                "setpoint_lag_max_ticks": c.setpoint_lag_max,
                "setpoints_behind": c.setpoints_behind,
                "bus_load_worst_case": load,
                "bitrate": bitrate,
            },
            "board": dict(self.board),
            "link": self.ground.summary(),
            "trace": trace,
        }


def run_hil(
    bus: can.BusABC,
    scenario: Scenario,
    stop: threading.Event,
    duration_s: float | None = None,
    faults: FaultPlan = FaultPlan(),
    bitrate: int = 500_000,
    clock: Callable[[], float] = time.monotonic,
) -> dict:
    """Fly ``scenario``'s plant against the board on ``bus`` (a python-can BusABC), paced to
    real time, for ``duration_s`` simulated seconds (the scenario's by default) or until
    ``stop``. Returns HilPlant.summary plus the pacing figures; ``"trace"`` holds the ground
    truth columns (sim.runner.TRACE_COLUMNS)."""
    duration = scenario.duration if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise HilError(f"--duration must be > 0 s, got {duration}")
    plant = HilPlant(scenario, faults)
    reader = _Inbox()
    notifier = can.Notifier(bus, [reader], timeout=0.05)
    end = duration - 0.5 * plant.twin.tick_s
    pacer = Pacer(1.0, clock)
    resync_at: list[float] = []
    try:
        while not stop.is_set() and plant.now < end:
            for fid, data in plant.outgoing():
                try:
                    bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                except can.CanError as exc:
                    raise HilError(f"CAN send failed ({exc}): check the adapter and bus") from None
            plant.step()
            resyncs = pacer.resyncs
            wait = pacer.delay(plant.now)
            if pacer.resyncs != resyncs:
                resync_at.append(plant.now)
            if wait >= MIN_SLEEP_S:
                stop.wait(wait)
            while (msg := reader.get_message(0.0)) is not None:
                if not msg.is_extended_id and not msg.is_remote_frame:
                    plant.receive(msg.arbitration_id, bytes(msg.data))
            if reader.error is not None:
                raise HilError(
                    f"CAN receive failed ({reader.error}): the adapter or its line went away"
                )
    finally:
        notifier.stop()
    summary = plant.summary(clock() - pacer.wall0, bitrate)
    summary["max_lag_s"] = pacer.max_lag_s
    summary["resyncs"] = pacer.resyncs
    summary["resync_at_s"] = resync_at
    return summary
