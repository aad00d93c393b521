"""Fault: the pack run down to the critical level (lockstep, firmware in the loop). The ground
station's battery warnings (groundstation.station.GroundStation with its battery estimator, on
the downlink) fire low then critical, each a debounce after its level was crossed, and the
firmware's own low-voltage limit stops and disarms the rover before the pack's cut-off.

The pack is small (0.35 Ah, ``cell_capacity_ah = 0.175``) so that the run-down takes 6 minutes
of simulated time; its voltages are the real pack's (OCV per cell, R0, RC pair). The estimator
is given what the team would have: the fit of that pack's pulse-rest OCV test
(estimator.battery_calibration.fit_ocv_log, the test at C/2 with a precise logger)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from estimator.battery import BatteryEstimator, EstimatorParams
from estimator.battery_calibration import fit_ocv_log
from groundstation.station import GroundStation, StationParts
from sim.battery import PackParams
from sim.firmware import default_params
from sim.runner import RunResult, run_scenario
from sim.scenario import load_scenario
from sim.sensors import ImuSpec
from sim.sil import GroundLink
from sim.twin import Twin
from spherebench.bench.battery import simulated_ocv_test

PACK = PackParams(cell_capacity_ah=0.175)
CUTOFF_V = PACK.cells_series * PACK.ocv_cell_v[0]
"""The pack's cut-off: its empty point, 3.2 V per cell (SoC 0 of the OCV table)."""


class RecordingEstimator:
    """The ground station's battery estimator, with every estimate it gave kept."""

    def __init__(self, params: EstimatorParams) -> None:
        self.inner = BatteryEstimator(params)
        self.params = params
        self.estimates: list[Any] = []

    def on_message(self, msg: Any) -> Any:
        est = self.inner.on_message(msg)
        if est is not None:
            self.estimates.append(est)
        return est


class StationTap:
    """A GroundLink handing every downlink byte to a listen-only GroundStation."""

    def __init__(self, inner: GroundLink, estimator: RecordingEstimator) -> None:
        self.inner = inner
        self.station = GroundStation(None, StationParts(battery=estimator))

    def to_rover(self, now: float) -> bytes:
        return self.inner.to_rover(now)

    def from_rover(self, data: bytes, now: float) -> None:
        self.station.on_downlink(data, now)
        self.inner.from_rover(data, now)

    def summary(self) -> dict:
        return self.inner.summary()


@pytest.fixture(scope="module")
def run() -> tuple[RunResult, StationTap, RecordingEstimator]:
    sc = load_scenario("fault_battery_rundown")
    twin = Twin(sc, imu=ImuSpec(rate_hz=1.0 / sc.firmware.tick), record_sensors=False, pack=PACK)
    fit = fit_ocv_log(*simulated_ocv_test(PACK), rest_current_a=0.02)  # C/2 = 0.175 A pulses
    est = RecordingEstimator(EstimatorParams.from_fit(fit))
    taps: list[StationTap] = []

    def wrap(op: GroundLink) -> GroundLink:
        taps.append(StationTap(op, est))
        return taps[-1]

    res = run_scenario(sc, twin=twin, wrap_operator=wrap)
    return res, taps[0], est


def _warning_time(tap: StationTap, level: str) -> float | None:
    hits = [e.t for e in tap.station.events if e.text == f"battery {level} warning on"]
    return hits[0] if hits else None


def _mode_time(res: RunResult, mode: str, after: float = 0.0) -> float | None:
    hits = [
        m["t"] for m in res.summary["firmware"]["modes"] if m["mode"] == mode and m["t"] > after
    ]
    return hits[0] if hits else None


@pytest.fixture(scope="module")
def figures(
    run: tuple[RunResult, StationTap, RecordingEstimator], fault_figures_dir: Path
) -> dict[str, Any]:
    res, tap, _ = run
    tr = res.trace
    armed = _mode_time(res, "armed")
    t_stop = _mode_time(res, "failsafe", armed or 0.0)
    t_disarm = _mode_time(res, "disarmed", t_stop or 0.0)

    def at(t: float | None) -> dict[str, float] | None:
        if t is None:
            return None
        return {"t_s": t, "soc_true": float(np.interp(t, tr["t"], tr["soc"])),
                "voltage_v": float(np.interp(t, tr["t"], tr["pack_voltage_v"]))}  # fmt: skip

    fig = {
        "fault": "battery_rundown",
        "pack_ah": PACK.capacity_ah,
        "cutoff_v": CUTOFF_V,
        "firmware_pack_low_v": default_params()["pack_low_v"],
        "low_warning": at(_warning_time(tap, "low")),
        "critical_warning": at(_warning_time(tap, "critical")),
        "firmware_stop": at(t_stop),
        "disarmed": at(t_disarm),
        "min_voltage_before_disarm_v": float(
            tr["pack_voltage_v"][tr["t"] <= (t_disarm or tr["t"][-1])].min()
        ),
    }
    print("\nbattery run-down:", json.dumps(fig, indent=1))
    (fault_figures_dir / "battery.json").write_text(json.dumps(fig, indent=2) + "\n")
    return fig


def test_warnings_fire_low_then_critical_then_the_firmware_stops(figures: dict) -> None:
    low, crit, stop = figures["low_warning"], figures["critical_warning"], figures["firmware_stop"]
    assert low is not None and crit is not None and stop is not None
    assert low["t_s"] < crit["t_s"] < stop["t_s"]
    assert low["soc_true"] > crit["soc_true"] > stop["soc_true"]


@pytest.mark.parametrize("level", ["low", "critical"])
def test_each_warning_waits_its_debounce_after_the_estimate_crossed(
    run: tuple[RunResult, StationTap, RecordingEstimator], level: str
) -> None:
    _, tap, est = run
    t_warn = _warning_time(tap, level)
    assert t_warn is not None
    threshold = getattr(est.params, f"{level}_soc")
    t = np.array([e.t for e in est.estimates])
    below = np.array([e.soc < threshold for e in est.estimates])
    k_warn = int(np.searchsorted(t, t_warn))
    above_before = np.flatnonzero(~below[: k_warn + 1])
    t_cross = t[above_before[-1] + 1]  # start of the run below the level that set it off
    assert below[above_before[-1] + 1 : k_warn + 1].all()
    period = float(np.median(np.diff(t)))
    assert est.params.debounce_s - 1e-6 <= t_warn - t_cross <= est.params.debounce_s + period
    # and the estimate is an estimate of the truth: the true SoC was near the level then
    res = run[0]
    assert abs(float(np.interp(t_cross, res.trace["t"], res.trace["soc"])) - threshold) < 0.03


def test_firmware_stops_on_its_low_voltage_limit_before_the_cut_off(
    run: tuple[RunResult, StationTap, RecordingEstimator], figures: dict
) -> None:
    res, _, _ = run
    tr = res.trace
    stop, disarmed = figures["firmware_stop"], figures["disarmed"]
    assert stop is not None and disarmed is not None
    # the failsafe came from the pack, not the link: commands flowed the whole time
    assert res.summary["link"]["bytes_lost"] == 0
    # what the firmware measured was below its limit when it stopped
    k = int(np.searchsorted(tr["t"], stop["t_s"]))
    assert tr["fw_pack_v"][k] < figures["firmware_pack_low_v"]
    # stopped (still) and disarmed, before the pack reached its cut-off
    after = tr["t"] > disarmed["t_s"]  # the row at the disarm tick was sampled before it
    assert np.abs(tr["speed"][after]).max() < 0.05
    assert (tr["fw_mode"][after] == 1).all()
    assert figures["min_voltage_before_disarm_v"] > CUTOFF_V
    assert disarmed["soc_true"] > 0.0
    # and it stays disarmed: the ScriptedOperator's commands are refused (arm latched off)
    assert _mode_time(res, "armed", disarmed["t_s"]) is None
