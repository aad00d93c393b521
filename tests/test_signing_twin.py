"""Signing with the twin: a scenario's ``[firmware] signing_key_file`` turns the SIL firmware's
signing on. In lockstep the scripted operator signs with the same key and drives as unsigned;
live, ``spherebench gcs --signing-key`` drives it and a ground station without the key cannot."""

from __future__ import annotations

import json

import pytest

from sim.runner import run_scenario
from sim.scenario import load_scenario
from spherebench.cli import main
from spherebench.commands.demo import loopback_twin_and_bridge

SCENARIO = """
name = "signed_step"
duration = 8.0
[drive]
mode = "closed-loop"
reference = [[0.0, 0.0, 0.0], [2.0, 1.0, 0.0]]
[firmware]
signing_key_file = "{key}"
"""
SCRIPT = """
duration = 7.0
reference = [[0.0, 0.0, 0.0], [2.5, 0.8, 0.0], [5.0, 0.0, 0.0]]
enable = [[2.2, 6.5]]
arm = [2.0]
"""


@pytest.fixture
def signed(tmp_path, capsys):
    key = tmp_path / "rover.key"
    assert main(["keygen", str(key)]) == 0
    capsys.readouterr()
    path = tmp_path / "signed.toml"
    path.write_text(SCENARIO.format(key=key))
    return load_scenario(str(path)), key


def test_a_signed_lockstep_run_drives_as_the_unsigned_one(signed):
    sc, _ = signed
    result = run_scenario(sc)
    plain = run_scenario(load_scenario("speed_step_1mps"))
    assert result.trace["speed"][-1] == pytest.approx(1.0, abs=0.05)
    assert result.summary["metrics"]["rise_time_s"] == pytest.approx(
        plain.summary["metrics"]["rise_time_s"], abs=0.05
    )


@pytest.mark.parametrize("with_key", [True, False])
def test_live_only_a_ground_station_with_the_key_arms_the_signed_twin(signed, tmp_path, capsys,
                                                                      with_key):  # fmt: skip
    sc, key = signed
    script = tmp_path / "s.toml"
    script.write_text(SCRIPT)
    with loopback_twin_and_bridge("signed1", sc) as (_, _, bridge_ep):
        argv = ["gcs", "--rover", "signed1", "--connect", bridge_ep, "--script", str(script),
                "--viewer", "none", "--no-log", "--json"]  # fmt: skip
        if with_key:
            argv += ["--signing-key", str(key)]
        capsys.readouterr()
        assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    texts = [e["text"] for e in s["events"]]
    if with_key:
        assert "arm accepted by the rover" in texts and s["top_speed_mps"] > 0.5
    else:
        # the rover takes nothing unsigned: it neither arms nor moves
        assert "arm accepted by the rover" not in texts and s["top_speed_mps"] < 0.05
