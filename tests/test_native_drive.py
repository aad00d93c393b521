"""The C drive chain (sim/native) against the Python reference model (sim/drive.py), alone and
inside the twin, and the twin's independence of its tick length now that the drivers update at
every physics step."""

from __future__ import annotations

import math
from dataclasses import fields

import mujoco
import numpy as np
import pytest

from sim.battery import PackParams
from sim.drive import DriveParams, DriverParams, MotorDriver, MotorParams, MotorState
from sim.native_drive import NativeDriveNotBuiltError, NativeMotorDriver, open_library
from sim.runner import run_scenario
from sim.sensors import ImuSpec
from sim.twin import SimulationError, Twin

from .helpers import scenario

KV = MotorParams().kv_rad_s_per_v
V_NOMINAL = 28.8
NO_LOAD_SPEED = DriverParams().v_out_ratio * V_NOMINAL * KV  # rad/s at the voltage limit, 0 A


def _assert_same_state(py: MotorState, c: MotorState, where: str) -> None:
    for f in fields(MotorState):
        a, b = getattr(py, f.name), getattr(c, f.name)
        if f.name == "limited":
            assert a == b, f"{where}: limited {a} != {b}"
        else:
            assert abs(a - b) <= 1e-9 * max(1.0, abs(a)), f"{where}: {f.name} {a!r} != {b!r}"


def _random_inputs(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) rows of setpoint (A), motor speed (rad/s), pack voltage (V), dt (s): stretches of
    held peak current (drain the budget), of low current (refill it), random jumps, speeds up
    to beyond the no-load speed (voltage limit, braking-only), a dead pack now and then."""
    rows = np.empty((n, 4))
    k = 0
    while k < n:
        m = min(n - k, int(rng.integers(20, 400)))
        kind = rng.integers(4)
        if kind == 0:  # hold a peak current: the budget drains
            sp = np.full(m, rng.choice([-1.0, 1.0]) * rng.uniform(6.0, 40.0))
        elif kind == 1:  # at or below continuous: the budget refills
            sp = rng.uniform(-5.0, 5.0, m)
        else:
            sp = rng.uniform(-30.0, 30.0, m)
        w0 = rng.uniform(-1.3, 1.3) * NO_LOAD_SPEED
        w = w0 + np.cumsum(rng.normal(0.0, 5.0, m))
        v = rng.uniform(18.0, 34.0) + rng.normal(0.0, 0.05, m)
        v[rng.random(m) < 0.01] = 0.0
        rows[k : k + m] = np.column_stack([sp, w, v, rng.uniform(5e-4, 0.02, m)])
        k += m
    return rows


@pytest.mark.parametrize("seed", range(12))
def test_c_driver_matches_python_reference_back_to_back(seed):
    rng = np.random.default_rng(seed)
    # short budgets so a few thousand updates cross exhaustion and full recovery many times
    peak = rng.uniform(0.05, 0.5)
    params = DriveParams(
        motor=MotorParams(ra_ohm=rng.uniform(0.2, 0.4)),
        driver=DriverParams(peak_time_s=peak, peak_recovery_s=peak * rng.uniform(1.0, 5.0)),
    )
    py, c = MotorDriver(params), NativeMotorDriver(params)
    seen = set()
    cont, i_peak = params.driver.i_continuous_a, params.driver.i_peak_a
    was_exhausted = False
    for n, (sp, w, v, dt) in enumerate(_random_inputs(rng, 6000)):
        a = py.update(float(sp), float(w), float(v), float(dt))
        b = c.update(float(sp), float(w), float(v), float(dt))
        _assert_same_state(a, b, f"seed {seed} update {n}")
        assert (py.peak_budget_s, py.peak_exhausted) == (c.peak_budget_s, c.peak_exhausted)
        v_max = params.driver.v_out_ratio * v
        if abs(a.current_a) == i_peak:
            seen.add("peak limit")
        if py.peak_exhausted and abs(a.current_a) == cont and abs(sp) > cont:
            seen.add("continuous limit, budget exhausted")
        if abs(abs(a.voltage_v) - v_max) < 1e-9 and v > 0 and abs(a.current_a) < cont:
            seen.add("voltage limit")
        if was_exhausted and not py.peak_exhausted:
            seen.add("recovered")
        was_exhausted = py.peak_exhausted
        if a.power_w < 0:
            seen.add("regenerating")
    assert seen == {
        "peak limit",
        "continuous limit, budget exhausted",
        "voltage limit",
        "recovered",
        "regenerating",
    }


def test_c_driver_matches_unit_cases_of_the_reference():
    for args in [(2.0, 100.0, 28.8, 0.002), (40.0, 0.0, 28.8, 0.002), (-40.0, 0.0, 28.8, 0.002)]:
        _assert_same_state(MotorDriver().update(*args), NativeMotorDriver().update(*args), "")
    # no peak budget at all: continuous limit from the start
    p = DriveParams(driver=DriverParams(peak_time_s=0.0))
    assert NativeMotorDriver(p).update(12.0, 0.0, 28.8, 0.002).current_a == 5.0
    assert NativeMotorDriver(p).peak_exhausted


def test_c_rejects_parameters_the_physics_cannot_use():
    with pytest.raises(ValueError, match="out of range"):
        NativeMotorDriver(DriveParams(motor=MotorParams(ra_ohm=0.0)))


def test_missing_library_is_one_line_telling_how_to_build(tmp_path):
    with pytest.raises(NativeDriveNotBuiltError) as exc:
        open_library(tmp_path / "libdrive_chain.so")
    assert str(exc.value) == "native drive chain not built: run `make setup`"


def _reference_twin_trajectory(
    sc: object, drive: DriveParams, setpoints: list[tuple[float, float]]
) -> np.ndarray:
    """What Twin.tick must do, in Python: at every physics step mj_step1, both MotorDrivers from
    the fresh tendon velocities at the tick's pack voltage, ctrl, mj_step2; per tick a battery
    step with the mean pack current. Returns qpos after each tick."""
    twin = Twin(sc, drive=drive, imu=ImuSpec(rate_hz=100.0))  # model, initial state, battery
    m, d = twin.model, twin.data
    drivers = (MotorDriver(drive), MotorDriver(drive))
    ten = [m.tendon(f"motor{k}_chain").id for k in (1, 2)]
    act = [m.actuator(f"motor{k}").id for k in (1, 2)]
    dt = m.opt.timestep
    out = []
    for sp in setpoints:
        v = twin.battery.voltage
        total = 0.0
        for _ in range(twin.substeps):
            mujoco.mj_step1(m, d)
            supply = 0.0
            for k in (0, 1):
                st = drivers[k].update(sp[k], float(d.ten_velocity[ten[k]]), v, dt)
                d.ctrl[act[k]] = st.shaft_torque_nm
                supply += st.supply_current_a
            mujoco.mj_step2(m, d)
            total += supply
        twin.battery.step(total / twin.substeps, twin.tick_s)
        out.append(d.qpos.copy())
    return np.array(out)


def test_twin_tick_is_the_per_step_reference_loop():
    sc = scenario(duration=2.0, physics={"tick": 0.01}, sensors={"noise": False})
    drive = DriveParams(driver=DriverParams(peak_time_s=0.3, peak_recovery_s=0.6))
    setpoints = [(12.0, 12.0)] * 50 + [(3.0, -9.0)] * 50 + [(-15.0, -15.0)] * 50 + [(1.0, 1.0)] * 50
    ref = _reference_twin_trajectory(sc, drive, setpoints)
    twin = Twin(sc, drive=drive, imu=ImuSpec(rate_hz=100.0))
    max_i = 0.0
    for n, sp in enumerate(setpoints):
        twin.tick(sp)
        np.testing.assert_allclose(twin.data.qpos, ref[n], rtol=0, atol=1e-9)
        max_i = max(max_i, max(abs(twin.drivers[k].state.current_a) for k in (0, 1)))
    assert twin.max_motor_current >= max_i
    assert twin.max_motor_current == pytest.approx(DriverParams().i_peak_a)


def test_twin_physics_is_bare_mj_step_with_the_driver_torques():
    """Replaying the torques the drivers set, step by step, with plain mj_step reproduces the
    twin exactly: the C loop adds nothing to the physics but the motor torques."""
    sc = scenario(duration=1.0, drive={"mode": "open-loop", "currents": [[0.0, 8.0, 3.0]]})
    twin = Twin(sc)
    n = round(sc.duration / twin.model.opt.timestep)
    twin.drive_chain.log_torques(n)
    run_scenario(sc, twin)
    torques = twin.drive_chain.logged_torques()
    assert torques.shape == (n, 2)
    bare = Twin(sc)
    for tau in torques:
        bare.data.ctrl[:2] = tau
        mujoco.mj_step(bare.model, bare.data)
    assert np.array_equal(bare.data.qpos, twin.data.qpos)


def test_non_finite_state_raises_simulation_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its bad-state warning to MUJOCO_LOG.TXT here
    twin = Twin(scenario(duration=1.0))
    twin.tick((1.0, 1.0))
    twin.data.qvel[0] = math.nan
    with pytest.raises(SimulationError, match="diverged"):
        twin.tick((1.0, 1.0))


_DRIVE = {
    "mode": "open-loop",
    "currents": [[0.0, 4.0, 4.0], [3.0, 2.0, 3.0], [6.0, -1.0, -1.0], [7.5, 12.0, 12.0]],
}


def _traces(pack: PackParams, ticks: tuple[float, ...]) -> dict[float, dict[str, np.ndarray]]:
    out = {}
    for tick in ticks:
        sc = scenario(duration=8.0, physics={"tick": tick}, drive=_DRIVE)
        out[tick] = run_scenario(sc, Twin(sc, pack=pack, imu=ImuSpec(rate_hz=50.0))).trace
    return out


def test_tick_length_does_not_matter_on_a_stiff_pack():
    """With a pack that has no internal resistance, its voltage depends only on the SoC, which
    moves by at most I_max tick / capacity per tick; the tick then changes the motor current by
    at most v_out_ratio (dOCV/dSoC)max I_max tick / (capacity Ra), since the drivers update at
    every physics step whatever the tick."""
    pack = PackParams(cell_r0_ohm=0.0, cell_r1_ohm=0.0)
    tr = _traces(pack, (0.002, 0.01))
    a, b = tr[0.002], tr[0.01]
    assert np.array_equal(a["t"], b["t"])
    i_max = 4 * DriverParams().i_peak_a / DriverParams().efficiency  # generous pack current, A
    slope = max(
        (v1 - v0) * pack.cells_series / (s1 - s0)
        for s0, s1, v0, v1 in zip(
            pack.ocv_soc, pack.ocv_soc[1:], pack.ocv_cell_v, pack.ocv_cell_v[1:], strict=False
        )
    )
    dv = slope * i_max * 0.01 / (pack.capacity_ah * 3600.0)
    di = DriverParams().v_out_ratio * dv / MotorParams().ra_ohm
    for k in ("motor1_current_a", "motor2_current_a"):
        assert np.abs(a[k] - b[k]).max() <= di
    assert np.abs(a["pack_voltage_v"] - b["pack_voltage_v"]).max() <= dv
    travelled = a["x"][-1] - a["x"][0]
    assert travelled > 5.0
    assert np.abs(a["x"] - b["x"]).max() < 1e-6 * travelled


def test_tick_length_barely_matters_on_the_real_pack():
    """With the pack's internal resistance, the voltage the drivers see is held over a tick, the
    only thing the tick still changes; a 10 ms tick stays within 0.1 mm per metre travelled,
    1 % of the top speed and half a degree of pendulum angle of a 2 ms tick."""
    tr = _traces(PackParams(), (0.002, 0.01))
    a, b = tr[0.002], tr[0.01]
    travelled = a["x"][-1] - a["x"][0]
    assert travelled > 5.0
    assert np.abs(a["x"] - b["x"]).max() < 1e-4 * travelled
    assert np.abs(a["speed"] - b["speed"]).max() < 0.01 * np.abs(a["speed"]).max()
    assert np.abs(a["forward_deg"] - b["forward_deg"]).max() < 0.5


def test_bench_baseline_replays_the_twins_own_trajectory():
    from spherebench.bench.sim import CONFIGS, bench_sim

    report = bench_sim(duration_s=0.5, repeats=1)
    assert [r["tick_s"] for r in report["configs"]] == [c[3] for c in CONFIGS]
    assert 0.010 in [r["tick_s"] for r in report["configs"]]
    assert any(r["scenario"] == "bench_closed_loop" for r in report["configs"])
    for row in report["configs"]:
        assert row["replay_max_qpos_diff"] == 0.0  # same model, same trajectory
        assert row["twin_rtf"] > 0 and row["bare_mj_step_rtf"] > 0
