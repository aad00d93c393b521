"""The scenario fields' own checks (sim/scenario_fields.py, declared on sim/scenario_model.py's
dataclasses): TOML values are taken only as their own type, and a sidecar's scenario goes
through the same checks as a scenario file."""

from __future__ import annotations

import json

import pytest

from protocol.mission_log import MissionLogError
from sim.scenario import ScenarioError, load_scenario, parse_scenario
from sim.scenario_record import scenario_from_record, scenario_record


@pytest.mark.parametrize(
    "raw, line",
    [
        ({"duration": "1.0"}, "duration must be a number, got '1.0'"),
        ({"duration": True}, "duration must be a number, got True"),
        ({"duration": float("nan")}, "duration must be a number, got nan"),
        ({"duration": 1.0, "seed": 3.0}, "seed must be an integer, got 3.0"),
        ({"duration": 1.0, "sensors": {"noise": 1}}, "[sensors] noise must be true or false"),
        (
            {"duration": 1.0, "drive": {"currents": []}},
            "[drive] currents must be a list of [t, a, b] rows of numbers, got []",
        ),
    ],
)
def test_a_toml_value_is_taken_only_as_its_own_type(raw, line):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(raw, src="s.toml")
    assert str(exc.value).startswith(f"s.toml: {line}")


def test_integers_are_taken_as_numbers_and_rows_become_tuples():
    sc = parse_scenario({"duration": 2, "drive": {"currents": [[0, 1, 2]]}})
    assert type(sc.duration) is float and sc.drive.currents == ((0.0, 1.0, 2.0),)
    assert all(type(v) is float for v in sc.drive.currents[0])


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda f: f["drive"].update(currents=[[0.0, "a", 1.0]]), "scenario.drive.currents"),
        (lambda f: f["terrain"].update(height=0.5), "scenario.terrain.height: must be within"),
        (lambda f: f.update(terrain=3), "scenario.terrain is not a table"),
    ],
)
def test_a_sidecar_scenario_the_file_checks_would_refuse_is_one_line(edit, words):
    rec = json.loads(json.dumps(scenario_record(load_scenario("demo"))))
    edit(rec["fields"])
    with pytest.raises(MissionLogError, match=r"x\.tlog\.json: bad scenario") as exc:
        scenario_from_record(rec, "x.tlog.json")
    assert words in str(exc.value) and "\n" not in str(exc.value)
