"""Random closed-loop missions (sim/mission_random.py, ``spherebench mission random``)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sim.mission_random import (
    SLOPE_MAX_DEG,
    SPEED_MAX_MPS,
    TERRAIN_KINDS,
    THIRD_MAX,
    mission_toml,
    random_mission,
    speed_cap_mps,
)
from sim.runner import run_scenario
from sim.scenario import load_scenario, parse_scenario
from sim.scene import GRID_WAVENUMBER
from spherebench.cli import main

SEEDS = range(0, 200)
SHELL_RADIUS_M = 0.25


def _steepest_deg(ter: dict) -> float:
    """Steepest slope (deg) of a generated [terrain] table, from its own parameters."""
    if ter["kind"] == "flat":
        return 0.0
    if ter["kind"] == "grid":
        return math.degrees(math.atan(ter["amplitude"] * GRID_WAVENUMBER))
    return float(ter["slope_deg"])


def test_same_seed_same_toml_other_seed_other_mission() -> None:
    for seed in (0, 5, 1000):
        for terrain in (None, *TERRAIN_KINDS):
            assert mission_toml(random_mission(seed, terrain)) == mission_toml(
                random_mission(seed, terrain)
            )
    texts = {mission_toml(random_mission(s)) for s in range(20)}
    assert len(texts) == 20


def test_every_seed_picks_terrains_of_every_kind() -> None:
    kinds = {random_mission(s)["terrain"]["kind"] for s in SEEDS}
    assert kinds == set(TERRAIN_KINDS)


def test_ranges_on_many_seeds() -> None:
    saw = {"reversal": 0, "stop": 0, "turn": 0, "fast": 0, "steep": 0}
    for seed in SEEDS:
        m = random_mission(seed)
        ref = np.asarray(m["drive"]["reference"], dtype=float)
        t, v, third = ref[:, 0], ref[:, 1], ref[:, 2]
        steep = _steepest_deg(m["terrain"])
        assert 0.0 <= steep <= SLOPE_MAX_DEG + 0.01
        assert m["drive"]["mode"] == "closed-loop"
        assert "initial" not in m  # no hand at boot, so no release_s
        assert ref[0].tolist() == [0.0, 0.0, 0.0]  # at rest through the boot calibration
        assert t[1] >= 1.0
        assert ref[-1, 1] == 0.0 and ref[-1, 2] == 0.0  # stops at the end
        assert t[-1] <= m["duration"] - 2.0  # and has time to come to rest
        assert np.all(np.diff(t) > 0.0)
        assert np.max(np.abs(v)) <= SPEED_MAX_MPS
        assert np.max(np.abs(v)) <= speed_cap_mps(steep) + 1e-9
        assert np.max(np.abs(third)) <= THIRD_MAX
        signs = np.sign(v[v != 0.0])
        saw["reversal"] += int(np.any(signs[1:] != signs[:-1]))
        saw["stop"] += int(np.any(v[1:-1] == 0.0))
        saw["turn"] += int(np.any(third != 0.0))
        saw["fast"] += int(np.max(np.abs(v)) > 2.0)
        saw["steep"] += int(steep > 10.0)
    # the mix the issue asks for shows up on most seeds (and fast / steep ones do exist)
    assert saw["reversal"] > 0.8 * len(SEEDS)
    assert saw["stop"] > 0.5 * len(SEEDS)
    assert saw["turn"] > 0.9 * len(SEEDS)
    assert saw["fast"] > 0 and saw["steep"] > 0


def test_every_generated_scenario_parses() -> None:
    for seed in SEEDS:
        for terrain in (None, "ramp", "grid"):
            m = random_mission(seed, terrain)
            raw = tomllib.loads(mission_toml(m))
            sc = parse_scenario(raw, src=f"seed {seed}")
            assert sc.drive.mode == "closed-loop"
            assert sc.seed == seed
            assert sc.terrain.kind == m["terrain"]["kind"]
            assert sc.duration == m["duration"]
            assert len(sc.drive.reference) == len(m["drive"]["reference"])


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="seed"):
        random_mission(-1)
    with pytest.raises(ValueError, match="terrain"):
        random_mission(1, "moon")
    with pytest.raises(ValueError, match="duration"):
        random_mission(1, duration_s=5.0)


def test_cli_writes_a_toml_that_spherebench_sim_loads(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["mission", "random", "--seed", "42", "--terrain", "slope"]) == 0
    text = capsys.readouterr().out
    assert text == mission_toml(random_mission(42, "slope"))
    path = tmp_path / "m.toml"
    path.write_text(text)
    sc = load_scenario(path)
    assert sc.terrain.kind == "slope" and sc.drive.mode == "closed-loop"
    assert sc.initial.release_s == 0.0  # no hand at boot
    assert main(["mission", "random", "--seed", "-3"]) == 2
    assert "seed" in capsys.readouterr().err


def _margin_m(m: dict, x: np.ndarray, y: np.ndarray) -> float:
    """How far (m) the shell centre stayed inside the bounded terrain's edges (negative: off)."""
    ter = m["terrain"]
    if ter["kind"] == "grid":
        return ter["size"] / 2.0 - max(float(np.max(np.abs(x))), float(np.max(np.abs(y))))
    on = x > ter["ramp_start"] - SHELL_RADIUS_M  # on the incline or the plateau
    far = ter["ramp_start"] + ter["ramp_length"] + ter["plateau_length"]
    side = ter["ramp_width"] / 2.0 - float(np.max(np.abs(y[on]), initial=0.0))
    return min(side, far - float(np.max(x)))


@pytest.mark.parametrize("terrain,seed", [("ramp", 1), ("ramp", 3), ("grid", 2), ("grid", 6)])
def test_bounded_terrains_stay_in_bounds_in_the_twin(terrain: str, seed: int) -> None:
    m = random_mission(seed, terrain)
    res = run_scenario(parse_scenario(m, src=m["name"]))
    x, y = np.asarray(res.trace["x"]), np.asarray(res.trace["y"])
    assert _margin_m(m, x, y) > SHELL_RADIUS_M
    assert float(np.max(np.hypot(np.diff(x), np.diff(y)))) < 0.1  # no jump: it rolled
