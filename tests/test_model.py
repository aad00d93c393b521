"""The MJCF model: table 4.1 constants, names, and every scene stepping cleanly."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.runner import run_scenario
from sim.scenario import TERRAINS, Physics, Terrain
from sim.scene import build_scene, scene_path
from sim.twin import Twin

from .helpers import R, scenario

TABLE_4_1 = {  # body: (mass kg, (Ixx, Iyy, Izz) kg m^2 about its COM)
    "shell": (3.65323, (0.13944067462, 0.11423048545, 0.13945905983)),
    "differential": (1.78945, (0.001868420801851, 0.009453074272454, 0.010584618029037)),
    "electronics": (1.0, (0.002551039209892, 0.006465944705112, 0.007588376182422)),
    "pendulum": (15.44337, (0.118358255573059, 0.088903297974851, 0.149463371597378)),
}


def test_bodies_carry_table_4_1_masses_and_inertias():
    m = build_scene(Terrain(), Physics()).model
    for body, (mass, inertia) in TABLE_4_1.items():
        b = m.body(body)
        assert b.mass[0] == pytest.approx(mass, rel=1e-6)
        assert np.allclose(np.sort(b.inertia), np.sort(inertia), rtol=1e-6)


def test_com_offsets_match_table_4_1(a_m):
    m = build_scene(Terrain(), Physics()).model
    assert m.body("electronics").pos[2] == pytest.approx((34.6 + 31) / 1000)
    assert m.body("pendulum").ipos[2] == pytest.approx(-0.133643612)
    total = sum(v[0] for v in TABLE_4_1.values())
    a = (15.44337 * 0.133643612 - 1.0 * 0.0656) / total
    assert a_m == pytest.approx(a, rel=1e-6)
    assert a_m == pytest.approx(0.0913, abs=5e-4)  # docs/twin.md


def test_every_element_is_named():
    m = build_scene(Terrain(kind="step"), Physics(), hold_servos=True).model
    for kind, count in (
        (mujoco.mjtObj.mjOBJ_BODY, m.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
        (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
        (mujoco.mjtObj.mjOBJ_SENSOR, m.nsensor),
        (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        (mujoco.mjtObj.mjOBJ_TENDON, m.ntendon),
    ):
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(start, count):
            assert mujoco.mj_id2name(m, kind, i), f"unnamed {kind.name} #{i}"


def test_lateral_travel_is_limited_by_a_named_parameter():
    m = build_scene(Terrain(), Physics(lateral_limit_deg=20.0)).model
    j = m.joint("pendulum_lateral")
    assert j.limited[0]
    assert np.degrees(j.range) == pytest.approx([-20.0, 20.0])


def test_shell_contact_has_sliding_torsional_and_rolling_friction():
    m = build_scene(Terrain(), Physics()).model
    g = m.geom("shell")
    assert g.condim[0] == 6
    assert all(f > 0 for f in g.friction)
    assert g.priority[0] > m.geom("floor").priority[0]


@pytest.mark.parametrize("kind", TERRAINS)
def test_gravity_is_table_4_1_standard_gravity_in_every_scene(kind: str) -> None:
    """Table 4.1's g = 9.80665 m/s^2, the same value the accelerometer models use for 1 g."""
    from sim.sensors import G0_M_S2

    assert G0_M_S2 == 9.80665
    m = build_scene(Terrain(kind=kind), Physics()).model
    assert list(m.opt.gravity) == [0.0, 0.0, -G0_M_S2]


def test_without_dissipation_the_contact_has_no_torsional_or_rolling_rows() -> None:
    """Zeroed coefficients would be raised to MuJoCo's 1e-5 floor and held by noslip (a locked
    shell); dissipation = false drops those rows instead: condim 3, sliding only."""
    m = build_scene(Terrain(), Physics(dissipation=False)).model
    assert m.geom("shell").condim[0] == 3
    assert list(m.pair_dim) == [3]
    assert m.pair_friction[0][:2] == pytest.approx([1.0, 1.0])
    assert m.opt.noslip_iterations >= 1  # the rows it keeps roll without slip
    assert not m.dof_damping[m.joint("pendulum_forward").dofadr[0]]


@pytest.mark.parametrize("kind", TERRAINS)
def test_every_terrain_geom_meets_the_shell_through_one_explicit_pair(kind):
    from sim.scene import FRICTION_SOLREF

    m = build_scene(Terrain(kind=kind), Physics()).model
    shell = m.geom("shell")
    terrain = [
        n
        for n in ("floor", "surround", "step", "ramp", "ramp_crest", "plateau")
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0
    ]
    assert m.npair == len(terrain)
    for k, name in enumerate(terrain):
        assert {m.pair_geom1[k], m.pair_geom2[k]} == {shell.id, m.geom(name).id}
        assert m.pair_dim[k] == shell.condim[0]
        f = shell.friction
        assert list(m.pair_friction[k]) == pytest.approx([f[0], f[0], f[1], f[2], f[2]])
        assert list(m.pair_solref[k]) == pytest.approx(list(shell.solref))
        assert list(m.pair_solreffriction[k]) == pytest.approx(FRICTION_SOLREF)


@pytest.mark.parametrize("kind", TERRAINS)
def test_every_scene_steps_5s_under_random_currents_without_warnings(kind):
    assert scene_path(kind).exists()
    rng = np.random.default_rng(7)
    times = np.arange(0.0, 5.0, 0.25)
    rows = [[float(t), *rng.uniform(-8.0, 8.0, 2).round(2)] for t in times]
    sc = scenario(
        duration=5.0, terrain={"kind": kind}, drive={"mode": "open-loop", "currents": rows}
    )
    twin = Twin(sc)
    result = run_scenario(sc, twin=twin)
    assert result.summary["warnings"] == []
    assert np.isfinite(result.trace["x"]).all()
    d = twin.data
    if d.ncon:  # violent currents may make it hop; when it touches, it must not sink in
        assert d.contact.dist[: d.ncon].min() > -0.002


def test_hold_servos_exist_only_in_hold_mode():
    open_loop = Twin(scenario(duration=1.0))
    with pytest.raises(RuntimeError, match="hold"):
        open_loop.hold(0.0, 0.0)
    held = Twin(scenario(duration=1.0, drive={"mode": "hold", "hold": [[0.0, 10.0, 0.0]]}))
    assert held.model.nu == 4
    assert math.degrees(held.pendulum_angles()[0]) == pytest.approx(10.0, abs=1e-6)


def test_the_grid_lies_on_a_level_floor_a_rover_can_drive_off_onto():
    from sim.scene import GRID_SURROUND_BELOW_M

    amp = 0.08
    m = build_scene(Terrain(kind="grid", amplitude=amp, size=10.0), Physics()).model
    d = mujoco.MjData(m)
    # the shell placed 2 m past the grid's edge, just above the floor: it settles on it
    shell_q = m.jnt_qposadr[m.body("shell").jntadr[0]]
    d.qpos[shell_q : shell_q + 3] = [7.0, 0.0, -amp - GRID_SURROUND_BELOW_M + R + 0.01]
    for _ in range(2000):
        mujoco.mj_step(m, d)
    z = d.qpos[shell_q + 2]
    assert z == pytest.approx(-amp - GRID_SURROUND_BELOW_M + R, abs=0.005)
