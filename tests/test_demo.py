"""``spherebench demo``: twin + bridge + ground station on loopback, and its mission."""

from __future__ import annotations

import json

import pytest

from groundstation.input.script import load_script
from protocol.mission_log import MissionLog
from sim.runner import run_scenario
from sim.scenario import load_scenario
from sim.scene import ramp_rest_height
from spherebench.commands.demo import SCENARIO, SCRIPT, run_demo

SHORT = """
duration = 9.0
reference = [[0.0, 0.0, 0.0], [2.0, 1.0, 0.0], [5.0, 1.0, 12.0], [7.0, 0.0, 0.0]]
enable = [[1.2, 8.5]]
arm = [1.0]
disarm = [8.6]
"""


@pytest.mark.live
@pytest.mark.slow
def test_the_demo_writes_its_log_recording_summary_and_plot(tmp_path):
    script = tmp_path / "short.toml"
    script.write_text(SHORT)
    s = run_demo(tmp_path / "out", script=script)
    out = tmp_path / "out"
    assert json.loads((out / "demo.json").read_text())["distance_m"] == pytest.approx(
        s["distance_m"]
    )
    assert s["distance_m"] > 2.0 and 0.8 < s["top_speed_mps"] < 1.2
    assert s["estimator"]["rms_deg"] < 1.0  # scored against the twin's truth
    assert s["battery"]["charge_used_ah"] > 0
    log = MissionLog.open(out / "demo.tlog")
    assert log.complete and log.meta["scenario"]["name"] == SCENARIO
    assert (out / "demo.rrd").stat().st_size > 10_000
    assert (out / "demo.png").stat().st_size > 20_000


def test_the_twins_reference_table_is_the_demo_scripts():
    # the lockstep twin of the demo flies the same references as the live ground station
    script, sc = load_script(SCRIPT), load_scenario(SCENARIO)
    assert [tuple(r) for r in script.reference] == [tuple(r) for r in sc.drive.reference]


def test_the_demo_mission_climbs_the_ramp_and_holds_on_it_in_lockstep():
    sc = load_scenario(SCENARIO)
    result = run_scenario(sc)
    assert result.summary["warnings"] == []
    t, x, z, v = (result.trace[k] for k in ("t", "x", "z", "speed"))
    hold = (t > 34.0) & (t < 37.0)  # stopped on the incline
    foot, top = sc.terrain.ramp_start, sc.terrain.ramp_top_x
    assert ((x[hold] > foot + 1.0) & (x[hold] < top)).all()
    assert abs(v[hold]).max() < 0.05
    # resting on the incline: the shell centre is where the closed form puts it
    assert z[hold].mean() == pytest.approx(ramp_rest_height(sc.terrain, x[hold].mean()), abs=0.01)
    assert abs(x[-1] - x[hold].mean()) > 1.0  # and it came back down
