"""``spherebench bench sim``: the twin's speed against bare ``mj_step`` on the same model and
the same trajectory, both measured in the same run (the machine is shared and noisy, so only
ratios mean much).

The full twin runs the scenario through ``run_scenario`` (drive chain in C at every physics
step, battery, sensors, trace) and logs the shaft torques its drivers set at every physics
step. The bare baseline then replays exactly those torques from the same initial state with
``mujoco.rollout`` (MuJoCo's own C loop of ``mj_step``, no Python inside): the same model on the
same trajectory, so any difference in speed is the twin's overhead. Replaying a trajectory
matters: MuJoCo's cost per step depends on the state (a rover rolling in contact costs about
twice one flying off the ground under unlimited torques), so a baseline that drives differently
is not a fair one. The replay is checked to end in the same state.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import mujoco
import numpy as np
from mujoco import rollout

from sim.runner import run_scenario
from sim.scenario import Physics, Scenario, load_scenario
from sim.sensor_suite import DEFAULT_IMU_RATE_HZ
from sim.sensors import ImuSpec
from sim.sil import closed_loop_twin
from sim.twin import Twin
from spherebench.output import emit

BENCH_SCENARIO = "bench_drive"
CLOSED_LOOP_SCENARIO = "bench_closed_loop"
# (label, scenario, physics timestep s, twin tick s, radio model or None for the scenario's)
CONFIGS = (
    ("open loop, 1 ms physics, 2 ms tick", BENCH_SCENARIO, 0.001, 0.002, None),
    ("open loop, 1 ms physics, 10 ms tick", BENCH_SCENARIO, 0.001, 0.010, None),
    ("open loop, 2 ms physics, 4 ms tick", BENCH_SCENARIO, 0.002, 0.004, None),
    ("firmware in the loop, 1 ms, ideal radio", CLOSED_LOOP_SCENARIO, 0.001, 0.010, "ideal"),
    ("firmware in the loop, 2 ms, ideal radio", CLOSED_LOOP_SCENARIO, 0.002, 0.010, "ideal"),
    ("firmware in the loop, 1 ms, NRF24 model", CLOSED_LOOP_SCENARIO, 0.001, 0.010, "nrf24"),
    ("firmware in the loop, 2 ms, NRF24 model", CLOSED_LOOP_SCENARIO, 0.002, 0.010, "nrf24"),
)


def _imu_for(tick_s: float) -> ImuSpec | None:
    """The default IMU, or 100 Hz where the default rate does not divide the tick rate."""
    n = 1.0 / (DEFAULT_IMU_RATE_HZ * tick_s)
    return None if n >= 1.0 - 1e-9 and abs(n - round(n)) < 1e-6 else ImuSpec(rate_hz=100.0)


def _twin(scenario: Scenario) -> Twin:
    if scenario.drive.mode == "closed-loop":
        return closed_loop_twin(scenario)
    return Twin(scenario, imu=_imu_for(scenario.physics.tick))


def _twin_run(scenario: Scenario) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Real-time factor of the full twin; with the per-step torques (N m) it set, its initial
    physics state and its final qpos."""
    twin = _twin(scenario)
    m = twin.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, twin.data, state0, spec)
    twin.drive_chain.log_torques(round(scenario.duration / m.opt.timestep))
    t0 = time.perf_counter()
    run_scenario(scenario, twin)
    wall = time.perf_counter() - t0
    return twin.now / wall, twin.drive_chain.logged_torques(), state0, twin.data.qpos.copy()


def _bare_rtf(scenario: Scenario, torques: np.ndarray, state0: np.ndarray) -> tuple[float, float]:
    """Real-time factor of MuJoCo alone replaying ``torques`` from ``state0`` on the twin's
    compiled model; with the replay's largest final |qpos| difference from the twin's."""
    twin = _twin(scenario)
    m, d = twin.model, twin.data
    if m.nu != torques.shape[1]:
        raise ValueError("bench: the replay needs a model whose only actuators are the motors")
    t0 = time.perf_counter()
    state, _ = rollout.rollout(m, d, state0, torques[None])
    wall = time.perf_counter() - t0
    return len(torques) * m.opt.timestep / wall, state[0, -1, 1 : 1 + m.nq]


def bench_sim(duration_s: float = 60.0, repeats: int = 3) -> dict:
    """Measure full-twin and bare-MuJoCo (replay) real-time factors for each configuration
    (best of ``repeats``, interleaved) and return them with their ratio."""
    out: dict = {"sim_seconds": duration_s, "configs": []}
    lines = [
        f"bench sim: {duration_s:g} s simulated per run, best of {repeats}; "
        "bare = mujoco.rollout replaying the twin's per-step motor torques"
    ]
    for label, name, step, tick, radio in CONFIGS:
        base = replace(load_scenario(name), duration=duration_s)
        if radio is not None:
            base = replace(base, radio=replace(base.radio, model=radio))
        sc = replace(
            base, physics=Physics(**{**base.physics.__dict__, "timestep": step, "tick": tick})
        )
        bare = twin = 0.0
        mismatch = 0.0
        for _ in range(repeats):
            rtf, torques, state0, qpos = _twin_run(sc)
            twin = max(twin, rtf)
            rtf, qpos_bare = _bare_rtf(sc, torques, state0)
            bare = max(bare, rtf)
            mismatch = max(mismatch, float(np.abs(qpos_bare - qpos).max()))
        row = {
            "label": label,
            "scenario": name,
            "radio": sc.radio.model if sc.drive.mode == "closed-loop" else None,
            "timestep_s": step,
            "tick_s": tick,
            "bare_mj_step_rtf": bare,
            "twin_rtf": twin,
            "twin_over_bare": twin / bare,
            "replay_max_qpos_diff": mismatch,
        }
        out["configs"].append(row)
        lines.append(
            f"  {label:40s} bare mj_step {bare:7.0f}x real time | full twin {twin:7.0f}x | "
            f"twin/bare {twin / bare:.2f}"
            + ("" if mismatch == 0.0 else f" | replay drifted {mismatch:.1e}")
        )
    out["lines"] = lines
    return out


def cmd_bench_sim(args: argparse.Namespace) -> int:
    """``spherebench bench sim``: the twin's speed against bare mj_step on the same model."""
    report = bench_sim(duration_s=args.duration, repeats=args.repeats)
    emit(report, args.json, drop=())
    return 0


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Add ``sim`` to the ``bench`` subparsers."""
    bs = bsub.add_parser("sim", help="twin speed against bare mj_step on the same model")
    bs.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    bs.add_argument("--repeats", type=int, default=3, help="runs per measurement (best is kept)")
    bs.add_argument("--json", action="store_true", help="print the report as JSON")
    bs.set_defaults(func=cmd_bench_sim)
