"""Lockstep scenario runner: drives the twin through a scenario as fast as it can and returns a
summary and a ground-truth trace. No wall clock enters the simulation; wall time is measured
only to report the real-time factor.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.metrics import compute_metrics
from sim.scenario import Scenario, Schedule
from sim.sil import TELEMETRY_COLUMNS, ClosedLoopPilot, GroundLink, closed_loop_twin
from sim.twin import SNAPSHOT_WIDTH, SimulationError, Twin, decode_snapshots

TRACE_COLUMNS = (
    "t", "x", "y", "z", "speed", "heading_deg", "forward_deg", "lateral_deg", "shell_spin",
    "motor1_setpoint_a", "motor2_setpoint_a", "motor1_current_a", "motor2_current_a",
    "motor1_speed_rad_s", "motor2_speed_rad_s", "motor1_voltage_v", "motor2_voltage_v",
    "pack_current_a", "pack_voltage_v", "soc", "lateral_joint_deg", "roll_rate_deg_s",
)  # fmt: skip


def trace_columns(raw: np.ndarray) -> dict[str, np.ndarray]:
    """The trace (TRACE_COLUMNS, degrees where the name says so) from snapshot rows."""
    c = decode_snapshots(raw)
    heading = c["heading"]
    for name in ("heading", "forward", "lateral"):
        c[f"{name}_deg"] = np.degrees(c.pop(name))
    frames = raw[:, 10:37].reshape(-1, 3, 3, 3)
    # pendulum relative to the differential: a rotation about the differential's x axis
    rel = np.einsum("nji,njk->nik", frames[:, 1], frames[:, 2])
    c["lateral_joint_deg"] = np.degrees(np.arctan2(rel[:, 2, 1], rel[:, 1, 1]))
    roll = c["wx"] * np.cos(heading) + c["wy"] * np.sin(heading)  # about the heading axis
    c["roll_rate_deg_s"] = np.degrees(roll)
    return {k: c[k] for k in TRACE_COLUMNS}


@dataclass(frozen=True)
class RunResult:
    """What one scenario run produced."""

    scenario: Scenario
    summary: dict
    trace: dict[str, np.ndarray]  # TRACE_COLUMNS -> (n,) arrays, SI units except *_deg


def run_scenario(
    scenario: Scenario,
    twin: Twin | None = None,
    progress: Callable[[float], None] | None = None,
    wrap_operator: Callable[[GroundLink], GroundLink] | None = None,
) -> RunResult:
    """Run ``scenario`` to its end; ``progress`` is called with the simulated seconds done.
    Closed-loop runs: ``wrap_operator`` wraps the scripted ground station (ClosedLoopPilot)."""
    if twin is None:
        twin = (
            closed_loop_twin(scenario) if scenario.drive.mode == "closed-loop" else Twin(scenario)
        )
    n_ticks = round(scenario.duration / twin.tick_s)
    trace_every = max(1, round(scenario.trace_period / twin.tick_s))
    per_second = max(1, round(1.0 / twin.tick_s))
    hold = scenario.drive.mode == "hold"
    pilot = (
        ClosedLoopPilot(scenario, twin, wrap_operator=wrap_operator)
        if scenario.drive.mode == "closed-loop"
        else None
    )
    schedule = Schedule(scenario.drive.hold if hold else scenario.drive.currents)
    n_max = n_ticks // trace_every + 1
    raw = np.empty((n_max, SNAPSHOT_WIDTH))
    tele = np.zeros((n_max, len(TELEMETRY_COLUMNS))) if pilot else None
    twin.snapshot(raw[0])
    n_rows = 1
    wall0 = time.perf_counter()
    setpoint = (0.0, 0.0)
    for i in range(1, n_ticks + 1):
        if pilot is not None:
            setpoint = pilot.setpoint_for_tick(twin)
        else:
            a, b = schedule.at(twin.now)
            if hold:
                twin.hold(math.radians(a), math.radians(b))
            else:
                setpoint = (a, b)
        twin.tick(setpoint)
        if i % trace_every == 0:
            twin.snapshot(raw[n_rows])
            if tele is not None:
                pilot.telemetry(tele[n_rows])  # type: ignore[union-attr]
            n_rows += 1
        if i % per_second == 0:
            if not np.isfinite(twin.data.qpos).all():
                raise SimulationError(
                    f"physics diverged at t = {twin.now:.3f} s (non-finite state)"
                )
            if pilot is None:
                twin.drain_sensors()  # keeps memory bounded; consumers drain themselves
            if progress:
                progress(twin.now)
    wall = time.perf_counter() - wall0
    trace = trace_columns(raw[:n_rows])
    summary = summarize(scenario, twin, trace, wall)
    if pilot is not None and tele is not None:
        for k, name in enumerate(TELEMETRY_COLUMNS):
            trace[name] = tele[:n_rows, k]
        summary["firmware"] = {
            "tick_s": scenario.firmware.tick,
            "modes": [{"t": t, "mode": m} for t, m in pilot.mode_changes],
        }
        summary["link"] = pilot.link_summary()
        summary["metrics"] = {
            **compute_metrics(
                scenario.drive.reference,
                trace,
                scenario.duration,
                scenario.initial.release_s,
                steer_mode=pilot.steer_mode,
                calibrated_s=_calibrated_at(pilot.mode_changes),
            ),
            "max_motor_current_a": twin.max_motor_current,
        }
    return RunResult(scenario, summary, trace)


def _calibrated_at(mode_changes: list[tuple[float, str]]) -> float:
    """When the firmware left calibration, s (the run's end if it never did)."""
    left = [t for t, m in mode_changes if m != "calibrating"]
    return left[0] if left else math.inf


def summarize(scenario: Scenario, twin: Twin, trace: dict[str, np.ndarray], wall_s: float) -> dict:
    """The JSON summary of a finished run."""
    tr = twin.truth()
    sim_s = tr.t
    xy = np.column_stack([trace["x"], trace["y"]])
    return {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "terrain": scenario.terrain.kind,
        "drive_mode": scenario.drive.mode,
        "physics": {"timestep_s": twin.model.opt.timestep, "tick_s": twin.tick_s},
        "sim_seconds": sim_s,
        "wall_seconds": wall_s,
        "realtime_factor": sim_s / wall_s if wall_s > 0 else math.inf,
        "final": {
            "x": tr.pos[0],
            "y": tr.pos[1],
            "z": tr.pos[2],
            "speed": tr.speed,
            "pendulum_forward_deg": math.degrees(tr.forward),
            "pendulum_lateral_deg": math.degrees(tr.lateral),
            "battery_soc": tr.soc,
            "battery_voltage": tr.pack_voltage,
        },
        "distance_m": float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0,
        "max_motor_current_a": twin.max_motor_current,
        "charge_used_mah": twin.battery.charge_used_ah * 1000.0,
        "warnings": [f"{name}: {n}" for name, n in twin.warnings().items()],
    }
