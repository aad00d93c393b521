"""Build a compiled MuJoCo model for a scenario: pick the scene file, then set the terrain,
rover options and (for ``hold``) the validation servos through ``MjSpec``.

Physics only: nothing here knows about drive modes beyond adding the ideal servo actuators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hardware.rover import SHELL_RADIUS_M
from sim.scenario import Physics, Terrain

MODELS_DIR = Path(__file__).parent / "models"
HOLD_SERVO_KP = 8000.0  # N m / rad, ideal validation servo stiffness
HOLD_SERVO_KV = 300.0  # N m s / rad, its (implicitly integrated) damping
HOLD_SERVO_KI = 80000.0  # N m / (rad s), its integral gain
GRID_WAVENUMBER = 6.0 * math.pi / 10.0  # rad/m: the thesis's +-6 pi meshgrid over +-10 m
GRID_SURROUND_BELOW_M = 0.002  # the level floor around the grid, below its lowest trough, m
# Time constant and damping ratio of the shell contact's friction rows (sliding, torsional,
# rolling). With the normal's stiff 4 ms, a saturated rolling-friction row (the shell rolls,
# so it always slides in the rolling dimension) makes the normal force chatter from step to
# step above about 1 m/s: the contact drops out on a third of the steps and the IMUs read
# +-1 g of vibration. 50 ms friction rows remove it; noslip keeps the sliding rows hard and
# the rolling resistance torque is unchanged. Only explicit contact pairs carry this setting.
FRICTION_SOLREF = (0.05, 1.0)


@dataclass(frozen=True)
class BuiltScene:
    """A compiled model and where the shell starts."""

    model: mujoco.MjModel
    start_pos: tuple[float, float, float]  # shell centre at t = 0, world frame, m
    hold_servos: bool  # True when the model carries the two ideal hold servos
    hand: bool = False  # True when a mocap "hand" can hold the shell (weld "hand_hold")


def scene_path(kind: str) -> Path:
    """Path of the MJCF scene file for a terrain kind."""
    return MODELS_DIR / f"scene_{kind}.xml"


def grid_height(x: np.ndarray, y: np.ndarray, amplitude: float) -> np.ndarray:
    """Height (m) of the sinusoidal grid of section 4.4.2 at world (x, y) in m."""
    return amplitude * np.sin(GRID_WAVENUMBER * np.hypot(x, y))


def step_edge_x(height: float, gap: float) -> float:
    """x (m) of a step's front face so a shell at rest at the origin is ``gap`` m from its edge:
    the edge touches the shell where sqrt(2 R h - h^2) = horizontal distance (h < R)."""
    r = SHELL_RADIUS_M
    return math.sqrt(2.0 * r * height - height * height) + gap


def ramp_crest(terrain: Terrain) -> tuple[float, float, float]:
    """The ramp's rounded top edge: x (m) where it leaves the incline's face, x (m) where it
    meets the plateau, and the height (m) of its centre, which lies below the second point.
    The arc of radius crest_radius is tangent to both faces, crest_radius tan(slope / 2) from
    the sharp edge at ramp_top_x along each."""
    a = math.radians(terrain.slope_deg)
    run = terrain.crest_radius * math.tan(a / 2.0)
    x1 = terrain.ramp_top_x
    return x1 - run * math.cos(a), x1 + run, terrain.ramp_height - terrain.crest_radius


def ramp_surface_z(terrain: Terrain, x: float) -> float:
    """Height (m) of the ramp terrain's ground at world x (m), for |y| < ramp_width / 2: the
    floor (0), the incline (x - ramp_start) tan(slope), the crest arc, the plateau, the floor."""
    x_t1, x_t2, z_c = ramp_crest(terrain)
    rho = terrain.crest_radius
    if terrain.ramp_start <= x <= x_t1:
        return (x - terrain.ramp_start) * math.tan(math.radians(terrain.slope_deg))
    if x_t1 < x < x_t2:
        return z_c + math.sqrt(rho * rho - (x - x_t2) ** 2)
    if x_t2 <= x <= terrain.ramp_top_x + terrain.plateau_length:
        return terrain.ramp_height
    return 0.0


def ramp_rest_height(terrain: Terrain, x: float) -> float:
    """Height (m) of the shell centre resting on the ramp terrain at world x (m), y = 0: the
    lowest centre that clears the floor, the incline's face, the crest arc, the plateau and
    its far edge. On the incline's face it is (x - ramp_start) tan(slope) + R / cos(slope);
    over the crest, z_c + sqrt((rho + R)^2 - (x - x_t2)^2) (rho = crest_radius)."""
    r = SHELL_RADIUS_M
    a = math.radians(terrain.slope_deg)
    h = terrain.ramp_height
    x_t1, x_t2, z_c = ramp_crest(terrain)
    x2 = terrain.ramp_top_x + terrain.plateau_length
    best = r  # the floor (and the foot's concave corner, which never holds the shell higher)
    # the incline's face: the contact point sits R sin(a) uphill of the centre
    if terrain.ramp_start <= x + r * math.sin(a) <= x_t1:
        best = max(best, (x - terrain.ramp_start) * math.tan(a) + r / math.cos(a))
    reach = terrain.crest_radius + r
    if -reach * math.sin(a) <= x - x_t2 <= 0.0:  # over the crest arc
        best = max(best, z_c + math.sqrt(reach * reach - (x - x_t2) ** 2))
    if x_t2 <= x <= x2:  # the plateau's face
        best = max(best, h + r)
    if abs(x - x2) <= r:  # the plateau's far edge
        best = max(best, h + math.sqrt(r * r - (x - x2) ** 2))
    return best


def _add_box(
    spec: mujoco.MjSpec,
    name: str,
    start: tuple[float, float],
    angle: float,
    length: float,
    half_width: float,
    thickness: float,
) -> None:
    """Place the scene's terrain box ``name`` so its top face runs ``length`` m from ``start``
    (x, z) at ``angle`` rad above +x, ``thickness`` m deep below that face, centred on y = 0."""
    tangent = np.array([math.cos(angle), 0.0, math.sin(angle)])
    normal = np.array([-math.sin(angle), 0.0, math.cos(angle)])
    face_mid = np.array([start[0], 0.0, start[1]]) + tangent * length / 2.0
    geom = spec.geom(name)
    geom.size = [length / 2.0, half_width, thickness / 2.0]
    geom.pos = (face_mid - normal * thickness / 2.0).tolist()
    geom.quat = [math.cos(-angle / 2), 0.0, math.sin(-angle / 2), 0.0]  # about y by -angle


def _place_ramp(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    """Size and place the ramp: the incline box, whose top face leaves the floor exactly at
    (ramp_start, 0) and ends where the crest arc begins; the crest, a cylinder across y tangent
    to both faces (a sharp edge when crest_radius is 0); and the plateau box, flush with the
    arc's end. Neighbouring top faces meet tangentially or at the floor's level, and every
    other face lies under the floor, inside a neighbour or under the cylinder, so the shell
    only ever meets the top faces, the arc and the concave corner at the foot."""
    a = math.radians(terrain.slope_deg)
    h = terrain.ramp_height
    half_w = terrain.ramp_width / 2.0
    x_t1, x_t2, z_c = ramp_crest(terrain)
    incline = (x_t1 - terrain.ramp_start) / math.cos(a)
    _add_box(spec, "ramp", (terrain.ramp_start, 0.0), a, incline, half_w, terrain.ramp_thickness)
    plateau = terrain.ramp_top_x + terrain.plateau_length - x_t2
    _add_box(spec, "plateau", (x_t2, h), 0.0, plateau, half_w, h)
    crest = spec.geom("ramp_crest")
    if terrain.crest_radius > 0.0:
        crest.size = [terrain.crest_radius, half_w, 0.0]  # radius, half-length of the axis
        crest.pos = [x_t2, 0.0, z_c]
    else:
        spec.delete(crest)


def _rest_height_on_grid(amplitude: float) -> float:
    """Height (m) of the shell centre resting on the grid above the origin: the lowest z at which
    the sphere clears every terrain point within one radius."""
    r = SHELL_RADIUS_M
    xs = np.linspace(-r, r, 81)
    gx, gy = np.meshgrid(xs, xs)
    d2 = gx * gx + gy * gy
    inside = d2 <= r * r
    z = grid_height(gx[inside], gy[inside], amplitude) + np.sqrt(r * r - d2[inside])
    return float(z.max())


def _add_shell_pairs(spec: mujoco.MjSpec) -> None:
    """One explicit contact pair between the shell and each terrain geom (every geom of the
    world body), carrying the shell_contact class's parameters plus FRICTION_SOLREF (explicit
    pairs replace the automatic geom-geom contact, so there is still one contact per touch)."""
    shell = spec.geom("shell")
    slide, torsion, roll = (float(v) for v in shell.friction)
    for geom in spec.worldbody.geoms:
        name = geom.name
        pair = spec.add_pair()
        pair.name = f"shell_{name}"
        pair.geomname1 = "shell"
        pair.geomname2 = name
        pair.condim = int(shell.condim)
        pair.friction = [slide, slide, torsion, roll, roll]
        pair.solref = list(shell.solref)
        pair.solimp = list(shell.solimp)
        pair.solreffriction = list(FRICTION_SOLREF)


def build_scene(
    terrain: Terrain, physics: Physics, hold_servos: bool = False, hand: bool = False
) -> BuiltScene:
    """Compile the scene for ``terrain`` with the ``physics`` options applied. ``hand`` adds a
    mocap body welded to the shell (equality "hand_hold", active at start): an operator holding
    the rover still while its firmware boots, released by the twin at ``initial.release_s``."""
    spec = mujoco.MjSpec.from_file(str(scene_path(terrain.kind)))
    spec.option.timestep = physics.timestep
    start = (0.0, 0.0, SHELL_RADIUS_M)

    lim = math.radians(physics.lateral_limit_deg)
    spec.joint("pendulum_lateral").range = [-lim, lim]
    shell = spec.geom("shell")
    if physics.dissipation:
        shell.friction = [shell.friction[0], physics.torsional_friction, shell.friction[2]]
    else:
        # No torsional or rolling rows at all (condim 3), not zeroed ones: MuJoCo raises a zero
        # coefficient to its floor mjMINMU = 1e-5, and the noslip pass then holds those rows
        # as if they were stuck (a 6-10 N m rolling torque in a free swing), so the shell never
        # rolls. Sliding only, with noslip kept: the ball rolls without slip, hence without
        # the slip losses that the soft 50 ms friction rows would dissipate without noslip.
        shell.condim = 3
        shell.friction = [shell.friction[0], 0.0, 0.0]
        for name in ("pendulum_forward", "pendulum_lateral"):
            spec.joint(name).damping = np.zeros(3)

    floor = spec.geom("floor")
    if terrain.kind == "slope":
        a = math.radians(terrain.slope_deg)
        # rotate the plane about y by -a: its normal tilts towards -x, so +x is uphill
        floor.quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
        start = (0.0, 0.0, SHELL_RADIUS_M / math.cos(a))
    elif terrain.kind == "step":
        x0 = step_edge_x(terrain.height, terrain.gap)
        half = 50.0  # a long plateau, so a climbing rover does not fall off its far edge
        step = spec.geom("step")
        step.size = [half, half, terrain.height / 2.0]
        step.pos = [x0 + half, 0.0, terrain.height / 2.0]
    elif terrain.kind == "ramp":
        _place_ramp(spec, terrain)
        start = (0.0, 0.0, ramp_rest_height(terrain, 0.0))
    elif terrain.kind == "grid":
        hf = spec.hfield("terrain")
        half = terrain.size / 2.0
        amp = max(terrain.amplitude, 1e-6)
        hf.size = [half, half, 2.0 * amp, 0.1]
        floor.pos = [0.0, 0.0, -amp]
        spec.geom("surround").pos = [0.0, 0.0, -amp - GRID_SURROUND_BELOW_M]
        n = int(hf.nrow)
        xs = np.linspace(-half, half, n)
        gx, gy = np.meshgrid(xs, xs)  # row = y, column = x (MuJoCo hfield layout)
        z = grid_height(gx, gy, terrain.amplitude)
        hf.userdata = ((z + amp) / (2.0 * amp)).ravel().tolist()
        start = (0.0, 0.0, _rest_height_on_grid(terrain.amplitude))

    _add_shell_pairs(spec)  # after the terrain: a sharp-crested ramp has no ramp_crest geom

    if hold_servos:
        for joint in ("pendulum_forward", "pendulum_lateral"):
            act = spec.add_actuator()
            act.name = f"hold_{joint}"
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.target = joint
            act.set_to_position(kp=HOLD_SERVO_KP, kv=HOLD_SERVO_KV)
    if hand:
        # at the shell's reference pose, so the weld's relative pose is the identity; the twin
        # moves the mocap to the start position
        body = spec.worldbody.add_body(name="hand", mocap=True, pos=[0.0, 0.0, SHELL_RADIUS_M])
        del body
        eq = spec.add_equality(name="hand_hold")
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = "shell"
        eq.name2 = "hand"
        eq.active = True
    model = spec.compile()
    return BuiltScene(model=model, start_pos=start, hold_servos=hold_servos, hand=hand)


def rolling_mass_kg(model: mujoco.MjModel) -> float:
    """The rover's mass as a rolling shell sees it, kg: every body's mass plus the shell's
    inertia about its shaft over R^2 (the pendulum assembly translates with the centre)."""
    shell = model.body("shell")
    radius = float(model.geom("shell").size[0])
    mass = float(sum(model.body_mass[1:]))
    return mass + float(model.body_inertia[shell.id][1]) / radius**2
