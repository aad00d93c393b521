"""The "ramp" terrain (flat floor, incline, rounded crest, plateau) against closed-form
geometry and statics, and the firmware flying the twin from the flat onto the plateau.

Every expectation is computed here from the terrain's parameters and the model's masses
(docs/twin.md), none copied from a run of the twin."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
import pytest

from sim.runner import run_scenario
from sim.scenario import RAMP_SLOPE_DEG, ScenarioError, Terrain, load_scenario
from sim.scene import ramp_rest_height, ramp_surface_z
from sim.sil import ClosedLoopPilot, closed_loop_twin
from sim.twin import Twin

from .helpers import R, scenario, slope_hold_angle_deg

G = 9.80665


def _crest_closed_form(t: Terrain) -> tuple[float, float, float]:
    """(x where the crest arc leaves the incline, x where it meets the plateau, height of its
    centre): the arc of radius rho is tangent to both faces rho tan(a / 2) from the edge."""
    a = math.radians(t.slope_deg)
    top = t.ramp_start + t.ramp_length
    run = t.crest_radius * math.tan(a / 2)
    h = t.ramp_length * math.tan(a)
    return top - run * math.cos(a), top + run, h - t.crest_radius


def _ray_down(model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float = 0.0) -> float:
    """Height of the first static geom under (x, y), from a ray cast straight down."""
    geomid = np.zeros(1, dtype=np.int32)
    top = 50.0
    dist = mujoco.mj_ray(
        model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, True, -1, geomid
    )
    assert dist >= 0.0, f"nothing under x = {x}"
    return top - dist


@pytest.mark.parametrize("slope_deg, crest", [(8.0, 1.0), (20.0, 0.5), (8.0, 0.0)])
def test_ground_height_along_the_ramp_is_the_closed_form_profile(slope_deg, crest):
    sc = scenario(
        duration=1.0,
        terrain={
            "kind": "ramp",
            "slope_deg": slope_deg,
            "ramp_start": 3.0,
            "ramp_length": 3.0,
            "crest_radius": crest,
        },
    )
    t = sc.terrain
    twin = Twin(sc)  # the shell sits at x = 0, away from every probed point
    a = math.radians(slope_deg)
    h = 3.0 * math.tan(a)
    x_t1, x_t2, z_c = _crest_closed_form(t)
    probes = [  # x, closed-form height
        *((x, 0.0) for x in (1.0, 2.5, 2.999)),
        *((x, (x - 3.0) * math.tan(a)) for x in np.linspace(3.001, x_t1 - 0.001, 7)),
        *((x, h) for x in np.linspace(x_t2 + 0.001, 3.0 + 3.0 + t.plateau_length - 0.01, 5)),
    ]
    if crest > 0:
        probes += [
            (x, z_c + math.sqrt(crest**2 - (x - x_t2) ** 2)) for x in np.linspace(x_t1, x_t2, 5)
        ]
    for x, z in probes:
        assert _ray_down(twin.model, twin.data, x) == pytest.approx(z, abs=1e-3), f"x = {x:.3f}"
        assert ramp_surface_z(t, x) == pytest.approx(z, abs=1e-9)
    # the incline and plateau span the width, and beyond it there is only the floor
    half_w = t.ramp_width / 2
    assert _ray_down(twin.model, twin.data, 4.5, half_w - 0.01) == pytest.approx(
        1.5 * math.tan(a), abs=1e-3
    )
    assert _ray_down(twin.model, twin.data, 4.5, half_w + 0.01) == pytest.approx(0.0, abs=1e-9)
    assert twin.warnings() == {}


def test_every_ramp_geom_meets_the_shell_through_an_explicit_pair():
    twin = Twin(scenario(duration=1.0, terrain={"kind": "ramp"}))
    m = twin.model
    world = {m.geom(i).name for i in range(m.ngeom) if m.geom_bodyid[i] == 0}
    assert world == {"floor", "ramp", "ramp_crest", "plateau"}
    shell = m.geom("shell").id
    pairs = [{int(m.pair_geom1[k]), int(m.pair_geom2[k])} for k in range(m.npair)]
    assert all(shell in p for p in pairs)
    assert sorted(m.geom((p - {shell}).pop()).name for p in pairs) == sorted(world)
    sharp = Twin(scenario(duration=1.0, terrain={"kind": "ramp", "crest_radius": 0.0})).model
    assert mujoco.mj_name2id(sharp, mujoco.mjtObj.mjOBJ_GEOM, "ramp_crest") == -1
    assert sharp.npair == 3


def _along_slope(x: np.ndarray, z: np.ndarray, slope_deg: float) -> np.ndarray:
    """Displacement along the incline from the start, + uphill (m)."""
    a = math.radians(slope_deg)
    return (x - x[0]) * math.cos(a) + (z - z[0]) * math.sin(a)


ON_INCLINE = {"kind": "ramp", "slope_deg": 12.0, "ramp_start": -3.0, "ramp_length": 6.0}


def test_the_shell_starts_resting_on_the_incline_at_r_over_cos_alpha():
    a = math.radians(ON_INCLINE["slope_deg"])
    twin = Twin(scenario(duration=1.0, terrain=ON_INCLINE))
    assert twin.data.qpos[2] == pytest.approx(3.0 * math.tan(a) + R / math.cos(a), abs=1e-9)
    assert twin.data.ncon == 1  # touching the incline, nothing else


@pytest.mark.parametrize("offset_deg, direction", [(0.0, 0), (2.0, +1), (-2.0, -1)])
def test_on_the_incline_the_pendulum_at_asin_r_sin_alpha_over_a_holds_still(
    offset_deg, direction, a_m
):
    slope = ON_INCLINE["slope_deg"]
    theta = slope_hold_angle_deg(slope, a_m) + offset_deg
    sc = scenario(
        duration=3.0, terrain=ON_INCLINE, drive={"mode": "hold", "hold": [[0.0, theta, 0.0]]}
    )
    tr = run_scenario(sc).trace
    moved = _along_slope(tr["x"], tr["z"], slope)[-1]
    if direction == 0:
        assert abs(moved) < 0.01, f"moved {moved:+.4f} m along the incline"
        a = math.radians(slope)
        # still on the incline's face: centre height (x - ramp_start) tan a + R / cos a
        z_face = (tr["x"][-1] + 3.0) * math.tan(a) + R / math.cos(a)
        assert tr["z"][-1] == pytest.approx(z_face, abs=1e-3)
    else:
        assert direction * moved > 0.05, f"moved {moved:+.3f} m along the incline"


def test_rest_height_follows_floor_incline_crest_and_plateau():
    t = Terrain(kind="ramp", slope_deg=10.0, ramp_start=2.0, ramp_length=2.0, crest_radius=1.0)
    a = math.radians(10.0)
    h = 2.0 * math.tan(a)
    _, x_t2, z_c = _crest_closed_form(t)
    assert ramp_rest_height(t, 1.0) == pytest.approx(R)
    assert ramp_rest_height(t, 3.0) == pytest.approx(1.0 * math.tan(a) + R / math.cos(a))
    x = x_t2 - 0.5 * (1.0 + R) * math.sin(a)  # halfway over the crest arc
    assert ramp_rest_height(t, x) == pytest.approx(
        z_c + math.sqrt((1.0 + R) ** 2 - (x - x_t2) ** 2)
    )
    assert ramp_rest_height(t, x_t2 + 1.0) == pytest.approx(h + R)


@dataclass
class _Climb:
    terrain: Terrain
    t: np.ndarray  # s
    x: np.ndarray  # shell centre, m
    z: np.ndarray
    v: np.ndarray  # speed of the centre, m/s
    n_floor: np.ndarray  # normal force of each terrain geom on the shell, N
    n_incline: np.ndarray
    n_crest: np.ndarray
    n_plateau: np.ndarray
    ncon: np.ndarray
    weight: float  # M g, N
    mass: float
    warnings: dict


@pytest.fixture(scope="module")
def climb() -> _Climb:
    """The firmware drives 0 -> 1 m/s from the flat over an 8 deg ramp onto its plateau; every
    physics step's contact forces are recorded (twin tick = physics step = 2 ms)."""
    sc = scenario(
        duration=9.0,
        terrain={"kind": "ramp", "slope_deg": 8.0, "ramp_start": 2.5, "ramp_length": 2.0},
        physics={"timestep": 0.002, "tick": 0.002},
        drive={"mode": "closed-loop", "reference": [[0.0, 0.0, 0.0], [1.5, 1.0, 0.0]]},
        # contact statics, not steering: the thesis's lateral reference holds the joint still
        # (the yaw-rate loop's roll-yaw wobble while climbing would add 5 % to the normal force)
        firmware={"params": {"steer_mode": "lateral"}},
    )
    twin = closed_loop_twin(sc)
    pilot = ClosedLoopPilot(sc, twin)
    m, d = twin.model, twin.data
    ids = {name: m.geom(name).id for name in ("floor", "ramp", "ramp_crest", "plateau")}
    steps = round(sc.duration / twin.tick_s)
    rec = np.zeros((steps, 9))
    f = np.zeros(6)
    for i in range(steps):
        twin.tick(pilot.setpoint_for_tick(twin))
        rec[i, :4] = d.time, d.qpos[0], d.qpos[2], math.hypot(d.qvel[0], d.qvel[2])
        for k in range(d.ncon):
            mujoco.mj_contactForce(m, d, k, f)
            other = set(d.contact.geom[k]) - {m.geom("shell").id}
            col = 4 + list(ids.values()).index(other.pop())
            rec[i, col] += f[0]
        rec[i, 8] = d.ncon
    mass = float(sum(m.body_mass))
    return _Climb(sc.terrain, *rec.T, weight=mass * G, mass=mass, warnings=twin.warnings())


def test_closed_loop_climbs_from_the_flat_onto_the_plateau_without_warnings(climb):
    t = climb.terrain
    assert climb.x[-1] > t.ramp_start + t.ramp_length + 1.0
    assert climb.z[-1] == pytest.approx(t.ramp_length * math.tan(math.radians(8.0)) + R, abs=1e-3)
    assert climb.warnings == {}


def test_climb_keeps_contact_except_one_step_where_the_load_changes_geom(climb):
    """The shell never leaves the ground; the only contactless physics steps allowed are
    single ones where the load passes from one geom to the next at a tangent point of the
    crest (two coincident soft contacts can push the shell a few microns off for a step)."""
    t = climb.terrain
    a = math.radians(t.slope_deg)
    x_t1, x_t2, _ = _crest_closed_form(t)
    off = (climb.ncon == 0) & (climb.t > 1.0)
    assert not (off[1:] & off[:-1]).any(), "contact lost for two steps in a row"
    handover = np.minimum(np.abs(climb.x - (x_t1 - R * math.sin(a))), np.abs(climb.x - x_t2))
    assert (handover[off] < 0.02).all(), f"contact lost at x = {climb.x[off]}"


def test_climb_normal_force_matches_statics_on_every_face_at_every_step(climb):
    """Away from where the contact moves from one geom to the next, the normal force is the
    closed form at every physics step: M g on the floor and plateau, M g cos(a) on the
    incline (the centre does not accelerate across the face), M (g cos(psi) - v^2 / (rho + R))
    over the crest arc of radius rho (the centre turns on a circle of radius rho + R)."""
    t = climb.terrain
    a = math.radians(t.slope_deg)
    rho = t.crest_radius
    x_t1, x_t2, _ = _crest_closed_form(t)
    foot = t.ramp_start - R * math.tan(a / 2)  # centre x when the shell first touches the incline
    w = climb.weight
    x, moving = climb.x, climb.t > 2.0
    total = climb.n_floor + climb.n_incline + climb.n_crest + climb.n_plateau
    # centre x over the tangent points, where both neighbours carry the shell: left out
    c1, c2 = x_t1 - R * math.sin(a), x_t2
    zones = {
        "floor": (moving & (x < foot - 0.01), climb.n_floor, np.full_like(x, w)),
        "incline": (
            (x > foot + 0.1) & (x < c1 - 0.02),
            climb.n_incline,
            np.full_like(x, w * math.cos(a)),
        ),
        "plateau": (x > c2 + 0.05, climb.n_plateau, np.full_like(x, w)),
    }
    psi = np.arcsin(np.clip((x_t2 - x) / (rho + R), -1.0, 1.0))
    crest = w * np.cos(psi) - climb.mass * climb.v**2 / (rho + R)
    zones["crest"] = ((x > c1 + 0.02) & (x < c2 - 0.02), climb.n_crest, crest)
    for name, (sel, force, expect) in zones.items():
        assert sel.sum() > 10, name
        err = np.abs(force[sel] - expect[sel]) / w
        assert err.max() < 0.05, (
            f"{name}: normal force off the closed form by {err.max():.1%} of M g"
        )
        # the one geom of the zone carries it all
        assert np.abs(total[sel] - force[sel]).max() < 1e-9 * w, name


def test_crossing_the_foot_is_one_plastic_impact_of_m_v_sin_alpha(climb):
    """The foot is a sharp concave corner: the centre's path turns by a there, so the incline
    takes the shell's momentum across its face, M v sin(a), in one impact (no bounce), and
    the force is back at M g cos(a) right after it."""
    t = climb.terrain
    a = math.radians(t.slope_deg)
    first = int(np.argmax(climb.n_incline > 0.0))
    dt = float(climb.t[1] - climb.t[0])
    window = slice(first - 5, first + 25)  # 10 ms before to 50 ms after
    along_normal = (
        climb.n_floor[window] * math.cos(a) + climb.n_incline[window] - climb.weight * math.cos(a)
    )
    impulse = float(along_normal.sum() * dt)
    v = climb.v[first - 1]
    assert v > 0.8
    assert impulse == pytest.approx(climb.mass * v * math.sin(a), rel=0.15)
    after = slice(first + 25, first + 75)
    assert np.abs(climb.n_incline[after] / (climb.weight * math.cos(a)) - 1).max() < 0.05


def test_ramp_climb_builtin_stops_and_holds_still_on_the_incline():
    sc = load_scenario("ramp_climb")
    assert sc.terrain.kind == "ramp" and sc.drive.mode == "closed-loop"
    r = run_scenario(replace(sc, physics=replace(sc.physics, timestep=0.002, tick=0.002)))
    tr, ter = r.trace, sc.terrain
    a = math.radians(ter.slope_deg)
    stop = next(row[0] for row in sc.drive.reference if row[1] == 0.0 and row[0] > 0.0)
    go = next(row[0] for row in sc.drive.reference if row[0] > stop)
    still = (tr["t"] > go - 2.0) & (tr["t"] < go)
    x_still = tr["x"][still]
    # on the incline's face, not moving
    assert (x_still > ter.ramp_start + 0.5).all() and (
        x_still < ter.ramp_start + ter.ramp_length - 0.5
    ).all()
    assert np.abs(tr["speed"][still]).max() < 0.02
    assert np.ptp(x_still) < 0.02
    z_face = (x_still - ter.ramp_start) * math.tan(a) + R / math.cos(a)
    assert np.abs(tr["z"][still] - z_face).max() < 1e-3
    assert tr["x"][-1] > ter.ramp_start + ter.ramp_length + 1.0  # then on to the plateau
    assert r.summary["warnings"] == []


def test_a_ramp_without_slope_deg_gets_the_default_ramp_slope():
    sc = scenario(duration=1.0, terrain={"kind": "ramp"})
    assert sc.terrain.slope_deg == RAMP_SLOPE_DEG
    assert (
        scenario(duration=1.0, terrain={"kind": "slope"}).terrain.slope_deg == Terrain().slope_deg
    )


@pytest.mark.parametrize(
    "terrain, field",
    [
        ({"kind": "ramp", "slope_deg": 0.0}, "[terrain] slope_deg"),
        ({"kind": "ramp", "slope_deg": -5.0}, "[terrain] slope_deg"),
        ({"kind": "ramp", "ramp_length": 0.1}, "[terrain] ramp_length"),
        ({"kind": "ramp", "ramp_start": 500.0}, "[terrain] ramp_start"),
        ({"kind": "ramp", "ramp_width": 0.2}, "[terrain] ramp_width"),
        ({"kind": "ramp", "crest_radius": -1.0}, "[terrain] crest_radius"),
        (
            {"kind": "ramp", "slope_deg": 30.0, "ramp_length": 0.5, "crest_radius": 5.0},
            "[terrain] crest_radius",
        ),
        ({"kind": "ramp", "crest_radius": 2.0, "plateau_length": 1.0}, "[terrain] plateau_length"),
        ({"kind": "ramp", "ramp_start": "far"}, "[terrain] ramp_start"),
    ],
)
def test_bad_ramp_values_are_one_line_naming_the_field(terrain, field):
    with pytest.raises(ScenarioError) as exc:
        scenario(duration=1.0, terrain=terrain)
    msg = str(exc.value)
    assert field in msg and "\n" not in msg
