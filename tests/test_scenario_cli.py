"""Scenario files and the ``spherebench`` CLI: bad input gets one clear line and exit 2."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from sim.runner import run_scenario
from sim.scenario import ScenarioError, list_builtin, load_scenario
from spherebench.cli import main

from .helpers import scenario

GOOD = """
duration = 1.0
seed = 3
[terrain]
kind = "flat"
[drive]
mode = "open-loop"
currents = [[0.0, 1.0, 1.0]]
"""


CLOSED = """
duration = 2.0
[drive]
mode = "closed-loop"
reference = [[0.0, 0.0, 0.0]]
"""


def _write(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, field",
    [
        (GOOD + "\nbogus = 1\n", "bogus"),
        (GOOD.replace('kind = "flat"', 'kind = "flat"\nsteepness = 3'), "[terrain] steepness"),
        (GOOD.replace("duration = 1.0", 'duration = "long"'), "duration"),
        (GOOD.replace("duration = 1.0\n", ""), "duration"),
        (GOOD.replace('"flat"', '"moon"'), "[terrain] kind"),
        (GOOD.replace("[[0.0, 1.0, 1.0]]", "[[0.0, 1.0]]"), "[drive] currents"),
        (
            GOOD.replace("[[0.0, 1.0, 1.0]]", "[[1.0, 1.0, 1.0], [0.5, 0.0, 0.0]]"),
            "[drive] currents",
        ),
        (
            GOOD.replace('mode = "open-loop"\ncurrents = [[0.0, 1.0, 1.0]]', 'mode = "hold"'),
            "[drive] hold",
        ),
        (GOOD + "[physics]\ntick = 0.0015\n", "[physics] tick"),
        (GOOD + "[initial]\nsoc = 1.5\n", "[initial] soc"),
        (GOOD + "[trace]\nperiod = 0.005\n", "[trace] period"),
        ("duration = [", "not valid TOML"),
        (CLOSED.replace("reference = [[0.0, 0.0, 0.0]]\n", ""), "[drive] reference"),
        (CLOSED + "[firmware.params]\nspeed_kq = 1.0\n", "[firmware.params] speed_kq"),
        (CLOSED + '[firmware.params]\nspeed_kp = "fast"\n', "[firmware.params] speed_kp"),
        (CLOSED + '[firmware.params]\nsteer_mode = "fast"\n', "[firmware.params] steer_mode"),
        (CLOSED + "[firmware]\ntick = 0.005\n[physics]\ntick = 0.002\n", "[firmware] tick"),
        (CLOSED + "[firmware]\ntick = 0.5\n", "[firmware] tick"),
        (CLOSED.replace("[drive]", "[drive]\nlink_down = [[3.0, 2.0]]"), "[drive] link_down"),
        (CLOSED.replace("[drive]", "[drive]\ncommand_period = 0"), "[drive] command_period"),
        (CLOSED.replace("[[0.0, 0.0, 0.0]]", "[[0.0, 9.0, 0.0]]"), "[drive] reference"),
        # within the first check's +-5 m/s, beyond what MANUAL_CONTROL carries: file and row
        (
            CLOSED.replace("[[0.0, 0.0, 0.0]]", "[[0.0, 0.0, 0.0], [0.5, 4.0, 0.0]]"),
            "[drive] reference at t = 0.5 s (row 2) asks 4 m/s",
        ),
        (CLOSED + "[initial]\nrelease_s = 5.0\n", "[initial] release_s"),
        (CLOSED + '[radio]\nmodel = "wifi"\n', "[radio] model"),
        (CLOSED + "[radio]\nair_rate = 500000\n", "[radio] air_rate"),
        (CLOSED + "[radio]\nloss = 0.9\nmean_burst = 4.0\n", "[radio] loss"),
        (CLOSED + "[radio]\nard_us = 300.0\n", "[radio] ard_us"),
        (CLOSED + "[radio]\narc = 16\n", "[radio] arc"),
        # a key of another terrain kind would be ignored: refused, naming the kind's own keys
        (
            GOOD.replace('kind = "flat"', 'kind = "slope"\nslope_deg = 5.0\nheight = 0.1'),
            "[terrain] height does not apply to kind 'slope' (its keys: slope_deg)",
        ),
    ],
)
def test_bad_scenario_gets_one_line_naming_the_field_and_exit_2(tmp_path, capsys, text, field):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError, match=None) as exc:
        load_scenario(path)
    assert field in str(exc.value)
    assert main(["sim", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]


@pytest.mark.parametrize("flag, value", [("--seed", "-1"), ("--duration", "-2")])
def test_bad_cli_override_gets_one_line_naming_the_flag(capsys, flag, value):
    assert main(["sim", "demo", flag, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]


def test_missing_scenario_file_names_the_builtins(capsys):
    assert main(["sim", "no_such_scenario"]) == 2
    err = capsys.readouterr().err
    assert "no_such_scenario" in err and "demo" in err


def test_sim_json_has_the_documented_keys(tmp_path, capsys):
    assert main(["sim", str(_write(tmp_path, GOOD)), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "sim_seconds",
        "wall_seconds",
        "realtime_factor",
        "max_motor_current_a",
        "charge_used_mah",
        "warnings",
    ):
        assert key in out
    for key in (
        "x",
        "y",
        "z",
        "speed",
        "pendulum_forward_deg",
        "pendulum_lateral_deg",
        "battery_soc",
        "battery_voltage",
    ):
        assert isinstance(out["final"][key], float)
    assert out["sim_seconds"] == pytest.approx(1.0)
    assert out["warnings"] == []
    assert out["final"]["x"] > 0.0  # 1 A each way rolls it forward
    assert out["charge_used_mah"] > 0.0


def test_trace_csv_and_plot_png_are_written(tmp_path, capsys):
    csv_path, png_path = tmp_path / "t.csv", tmp_path / "p.png"
    assert (
        main(
            ["sim", str(_write(tmp_path, GOOD)), "--trace", str(csv_path), "--plot", str(png_path)]
        )
        == 0
    )
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 101  # t = 0 plus 100 rows at 10 ms
    assert float(rows[-1]["t"]) == pytest.approx(1.0)
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "1.0 s simulated" in capsys.readouterr().out


def test_list_shows_the_thesis_open_loop_tests(capsys):
    assert main(["sim", "--list"]) == 0
    out = capsys.readouterr().out
    assert "thesis_test1_straight" in out and "thesis_test2_turn" in out


@pytest.mark.parametrize("name", list_builtin())
def test_every_builtin_scenario_loads(name):
    sc = load_scenario(name)
    assert sc.name == name and sc.description


def test_thesis_test2_opposite_currents_tilt_the_pendulum_sideways():
    result = run_scenario(load_scenario("thesis_test2_turn"))
    lat = result.trace["lateral_deg"]
    assert lat.max() > 5.0  # motor1 +, motor2 - tilts towards +y
    assert np.abs(result.trace["forward_deg"]).max() < np.abs(lat).max()


def test_same_scenario_and_seed_give_identical_trace_and_sensor_samples():
    sc = scenario(duration=2.0, drive={"mode": "open-loop", "currents": [[0.0, 2.0, 1.0]]})
    runs = []
    for _ in range(2):
        r = run_scenario(sc)
        runs.append(r)
    for col in runs[0].trace:
        assert np.array_equal(runs[0].trace[col], runs[1].trace[col]), col


def test_sensor_samples_repeat_for_a_seed_and_differ_across_seeds():
    from sim.twin import Twin

    def samples(seed: int, drain_every: int):
        tw = Twin(
            scenario(
                duration=1.0, seed=seed, drive={"mode": "open-loop", "currents": [[0.0, 2.0, 2.0]]}
            )
        )
        gyro = []
        for k in range(500):
            tw.tick((2.0, 2.0))
            if k % drain_every == 0:
                gyro.append(tw.drain_sensors().imu["pendulum"].gyro_raw)
        gyro.append(tw.drain_sensors().imu["pendulum"].gyro_raw)
        return np.concatenate(gyro)

    a, b, c = samples(1, 1), samples(1, 97), samples(2, 1)
    assert len(a) == 250  # 1 s at the 250 Hz IMU rate
    assert np.array_equal(a, b)  # draining often or rarely: same samples
    assert not np.array_equal(a, c)


def test_sim_json_of_a_closed_loop_run_has_metrics_and_firmware_modes(capsys):
    assert main(["sim", "speed_step_1mps", "--duration", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    m = out["metrics"]
    for key in (
        "rise_time_s",
        "settling_time_s",
        "overshoot_pct",
        "steady_state_error",
        "pendulum_swing_deg",
        "max_motor_current_a",
    ):
        assert key in m
    assert [x["mode"] for x in out["firmware"]["modes"]][-1] == "armed"


def test_missing_firmware_library_is_one_line_naming_the_fix(tmp_path):
    from sim.firmware import FirmwareError, load_library

    with pytest.raises(FirmwareError, match="make firmware"):
        load_library(tmp_path / "librover_core.so")


def test_a_parameter_the_firmware_refuses_is_one_line_and_exit_2(tmp_path, capsys):
    path = _write(tmp_path, CLOSED + "[firmware.params]\ncurrent_limit_a = 0.0\n")
    assert main(["sim", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "firmware" in err and "refused" in err


def test_targets_command_reports_every_row_and_writes_plots(tmp_path, capsys):
    assert main(["targets", "--json", "--plot", str(tmp_path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["all_pass"] is True
    assert len(report["rows"]) == 7
    for name in ("speed_steps.png", "circle.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "row, field",
    [
        ("[2.0, 3.5, 0.0]", "MANUAL_CONTROL"),
        ("[2.0, 0.0, 50.0]", "yaw_rate_max_rad_s"),  # deg/s under the default steering
        ('[2.0, 0.0, 28.0]]\n[firmware.params]\nsteer_mode = "lateral"\n#', "lateral_max_rad"),
    ],
)
def test_a_reference_the_firmware_would_refuse_is_refused_before_running(
    tmp_path, capsys, row, field
):
    text = CLOSED.replace("[[0.0, 0.0, 0.0]]", f"[[0.0, 0.0, 0.0], {row}]")
    assert main(["sim", str(_write(tmp_path, text))]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[drive] reference at t = 2 s" in err and field in err


def test_every_error_in_a_file_is_reported_in_one_pass_one_line_each(tmp_path, capsys):
    text = (
        'duration = -1.0\n[terrain]\nkind = "slope"\nslope_deg = 50.0\nheight = 0.1\n'
        '[drive]\nmode = "closed-loop"\nreference = [[0.0, 0.0, 0.0], [0.5, 4.0, 0.0]]\n'
        "[radio]\narc = 16\n[physics]\nspeed = 3\n"
    )
    path = _write(tmp_path, text)
    assert main(["sim", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    wanted = [
        "duration must be > 0", "[terrain] height does not apply", "[terrain] slope_deg",
        "[drive] reference at t = 0.5 s (row 2)", "[radio] arc", "unknown key [physics] speed",
    ]  # fmt: skip
    assert len(err) == len(wanted), err
    for w in wanted:
        assert sum(w in line for line in err) == 1, (w, err)
    assert all(line.startswith(f"spherebench: error: {path}: ") for line in err)
