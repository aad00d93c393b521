"""The twin against closed-form physics (docs/twin.md). No number here comes from a previous run
of the twin: every expectation is computed from the model's masses and the geometry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from sim.runner import run_scenario
from sim.sensors import G0_M_S2
from sim.twin import Twin

from .helpers import R, scenario, slope_hold_angle_deg


def _hold(terrain: dict, rows: list[list[float]], duration: float, **extra: object):
    sc = scenario(duration=duration, terrain=terrain, drive={"mode": "hold", "hold": rows}, **extra)
    return run_scenario(sc)


def _along_slope(trace: dict, slope_deg: float) -> np.ndarray:
    """Displacement along the slope, + uphill (m)."""
    a = math.radians(slope_deg)
    return trace["x"] * math.cos(a) + (trace["z"] - trace["z"][0]) * math.sin(a) - trace["x"][0]


def test_rolls_without_slip_in_steady_rolling():
    sc = scenario(duration=12.0, drive={"mode": "open-loop", "currents": [[0.0, 2.0, 2.0]]})
    tr = run_scenario(sc).trace
    late = tr["t"] > 8.0  # steady: back-EMF limited, speed near constant
    v = tr["speed"][late]
    assert v.mean() > 2.0
    assert np.abs(np.diff(v)).max() < 0.01  # really steady
    slip = np.abs(v - tr["shell_spin"][late] * R) / np.abs(v)
    assert slip.max() < 0.01


def test_equal_currents_go_straight():
    sc = scenario(duration=6.0, drive={"mode": "open-loop", "currents": [[0.0, 2.5, 2.5]]})
    tr = run_scenario(sc).trace
    travelled = tr["x"][-1] - tr["x"][0]
    assert travelled > 5.0
    drift_per_5m = np.abs(tr["y"]).max() * 5.0 / travelled
    assert drift_per_5m < 0.01


@pytest.mark.parametrize("slope_deg", [5.0, 15.0])
@pytest.mark.parametrize("offset_deg, direction", [(2.0, +1), (-2.0, -1)])
def test_slope_statics_pendulum_angle_decides_uphill_or_downhill(
    slope_deg, offset_deg, direction, a_m
):
    theta = slope_hold_angle_deg(slope_deg, a_m) + offset_deg
    tr = _hold({"kind": "slope", "slope_deg": slope_deg}, [[0.0, theta, 0.0]], 3.0).trace
    moved = _along_slope(tr, slope_deg)[-1]
    assert direction * moved > 0.05, f"moved {moved:+.3f} m along the slope"


def test_slope_statics_exact_angle_holds_still(a_m):
    theta = slope_hold_angle_deg(15.0, a_m)
    tr = _hold({"kind": "slope", "slope_deg": 15.0}, [[0.0, theta, 0.0]], 3.0).trace
    assert abs(_along_slope(tr, 15.0)[-1]) < 0.01


def test_steeper_than_asin_a_over_r_rolls_back_even_at_90_deg(a_m):
    limit = math.degrees(math.asin(a_m / R))
    slope = limit + 2.0
    tr = _hold({"kind": "slope", "slope_deg": slope}, [[0.0, 90.0, 0.0]], 3.0).trace
    assert _along_slope(tr, slope)[-1] < -0.05


def test_shallower_than_asin_a_over_r_holds(a_m):
    limit = math.degrees(math.asin(a_m / R))
    slope = limit - 2.0
    theta = slope_hold_angle_deg(slope, a_m)
    assert theta < 90.0
    tr = _hold({"kind": "slope", "slope_deg": slope}, [[0.0, theta, 0.0]], 3.0).trace
    assert abs(_along_slope(tr, slope)[-1]) < 0.01
    assert abs(tr["speed"][-1]) < 0.005


def _raise_to_90(seconds: float) -> list[list[float]]:
    n = 24
    return [[seconds * k / n, 90.0 * k / n, 0.0] for k in range(n + 1)]


@pytest.mark.parametrize("margin_m, climbs", [(-0.003, True), (0.003, False)])
def test_step_from_standstill_climbs_up_to_r_minus_sqrt_r2_minus_a2(margin_m, climbs, a_m):
    h_max = R - math.sqrt(R * R - a_m * a_m)
    h = h_max + margin_m
    sc = scenario(
        duration=7.0,
        terrain={"kind": "step", "height": h, "gap": 0.0},
        drive={"mode": "hold", "hold": _raise_to_90(3.0)},
    )
    tr = run_scenario(sc).trace
    on_top = tr["z"].max() > R + h - 0.001
    assert on_top == climbs, (
        f"h = {1000 * h:.1f} mm, max z - R = {1000 * (tr['z'].max() - R):.1f} mm"
    )
    if not climbs:
        assert tr["x"].max() < 0.01  # pressed against the step, never over it


@dataclass(frozen=True)
class _Planar:
    """The rover as a planar two-body system (shell + the rigid inner assembly swinging about the
    shaft), from the model's masses and inertias: everything the closed forms below need."""

    mass: float  # total mass M, kg
    s: float  # sum of m_k d_k over the inner bodies = M a, kg m (d_k below the centre)
    j: float  # inner assembly's inertia about the shaft, sum of I_k,yy + m_k d_k^2, kg m^2
    i_shell: float  # shell's inertia about the shaft, kg m^2
    j_a: float  # reflected rotor inertia (armature) of the forward joint, kg m^2

    @staticmethod
    def of(model: mujoco.MjModel) -> _Planar:
        inner = ("differential", "electronics", "pendulum")
        assert not model.body("differential").pos.any()  # the assembly hinges at the centre
        d = {b: -(model.body(b).pos[2] + model.body(b).ipos[2]) for b in inner}
        return _Planar(
            mass=float(sum(model.body_mass)),
            s=sum(model.body(b).mass[0] * d[b] for b in inner),
            j=sum(model.body(b).inertia[1] + model.body(b).mass[0] * d[b] ** 2 for b in inner),
            i_shell=float(model.body("shell").inertia[1]),
            j_a=float(model.dof_armature[model.joint("pendulum_forward").dofadr[0]]),
        )

    def energy(self, twin: Twin) -> float:
        """Kinetic + potential energy (J) of the planar system from the twin's joint state:
        T = M (x'^2 + z'^2) / 2 + S (cos th x' + sin th z') th' + J th'^2 / 2 + I_s w^2 / 2
        + J_a q'^2 / 2 and V = g (M z - S cos th), th the assembly's world forward angle, w the
        shell's pitch rate, q the forward joint (the rotors turn with q)."""
        m, d = twin.model, twin.data
        quat = d.qpos[3:7]
        assert abs(quat[1]) < 1e-6 and abs(quat[3]) < 1e-6  # the shell only pitches
        phi = 2.0 * math.atan2(quat[2], quat[0])  # shell rotation about +y
        jf = m.joint("pendulum_forward")
        q, qd = d.qpos[jf.qposadr[0]], d.qvel[jf.dofadr[0]]
        w = float((d.xmat[m.body("shell").id].reshape(3, 3) @ d.qvel[3:6])[1])
        th, thd = q - phi, qd - w  # the joint axis is -y
        xd, zd = d.qvel[0], d.qvel[2]
        kinetic = (
            0.5 * self.mass * (xd * xd + zd * zd)
            + self.s * (math.cos(th) * xd + math.sin(th) * zd) * thd
            + 0.5 * self.j * thd * thd
            + 0.5 * self.i_shell * w * w
            + 0.5 * self.j_a * qd * qd
        )
        return kinetic + G0_M_S2 * (self.mass * d.qpos[2] - self.s * math.cos(th))

    def rolling_travel(self, th: np.ndarray, th0: float) -> np.ndarray:
        """Shell travel (m) against the swing angle th when it rolls without slip from rest at
        th0: x is cyclic, so p_x = A x' + (S cos th + J_a / R) th' = 0 with
        A = M + (I_s + J_a) / R^2, hence x = -(S (sin th - sin th0) + J_a (th - th0) / R) / A."""
        a = self.mass + (self.i_shell + self.j_a) / R**2
        return -(self.s * (np.sin(th) - math.sin(th0)) + self.j_a * (th - th0) / R) / a


def _free_swing(timestep: float, duration: float) -> tuple[Twin, np.ndarray]:
    """Release the pendulum at 30 deg with no dissipation; rows of (t, x, forward angle, energy
    by the planar closed form) every 50 ms."""
    sc = scenario(
        duration=duration,
        physics={"dissipation": False, "timestep": timestep},
        initial={"forward_deg": 30.0},
        sensors={"noise": False},
    )
    twin = Twin(sc)
    planar = _Planar.of(twin.model)
    rows = []
    for _ in range(round(sc.duration / twin.tick_s)):
        if twin.ticks % 25 == 0:
            rows.append(
                (twin.now, twin.data.qpos[0], twin.pendulum_angles()[0], planar.energy(twin))
            )
        twin.tick((0.0, 0.0))
    return twin, np.array(rows)


def test_mechanical_energy_is_conserved_without_dissipation_and_the_shell_rolls(a_m: float) -> None:
    """A free swing with dissipation off. The shell must roll: its travel follows the exchange
    of momentum with the swing in closed form, x(th). The energy is computed in closed form
    from the joint state and the model's masses (not MuJoCo's own energy, which is cross-checked
    once). MuJoCo's semi-implicit Euler step loses energy in proportion to the timestep, so the
    swing runs at h and h / 2: the loss halves, and its h -> 0 limit 2 E(h/2) - E(h) is the
    model's own, < 0.5 % of the swing energy over 20 s."""
    th0 = math.radians(30.0)
    twin, fine = _free_swing(0.0001, 20.0)
    _, coarse = _free_swing(0.0002, 20.0)
    planar = _Planar.of(twin.model)
    assert planar.s == pytest.approx(planar.mass * a_m, rel=1e-9)

    mujoco.mj_forward(twin.model, twin.data)  # MuJoCo's energy reads the step's kinematics
    assert twin.mechanical_energy() == pytest.approx(planar.energy(twin), abs=1e-6)
    assert np.allclose(fine[:, 0], coarse[:, 0])  # sampled at the same instants

    swing = planar.mass * G0_M_S2 * a_m * (1.0 - math.cos(th0))  # M g a (1 - cos 30 deg), J
    loss_h, loss_h2 = coarse[:, 3] - coarse[0, 3], fine[:, 3] - fine[0, 3]
    assert np.abs(loss_h).max() / np.abs(loss_h2).max() == pytest.approx(2.0, rel=0.25)
    assert np.abs(2.0 * loss_h2 - loss_h).max() / swing < 0.005

    # the shell rolled, as far as the swing's exchange of momentum says
    travel = fine[:, 1] - fine[0, 1]
    half_swing = planar.rolling_travel(np.array([-th0]), th0)[0]  # 30 deg -> -30 deg, m
    assert travel.max() - travel.min() > 0.9 * half_swing
    assert np.abs(travel - planar.rolling_travel(fine[:, 2], th0)).max() < 0.02 * half_swing


def test_rolling_contact_carries_the_weight_without_chatter():
    """On flat ground the COM does not accelerate vertically, so the contact's normal force is
    the weight M g at every step, also at speed (no step-to-step chatter, no lost contact)."""
    sc = scenario(
        duration=4.0,
        physics={"tick": 0.002},
        drive={"mode": "open-loop", "currents": [[0.0, 2.0, 2.0]]},
        sensors={"noise": False},
    )
    twin = Twin(sc)
    m, d = twin.model, twin.data
    weight = sum(m.body_mass) * G0_M_S2
    forces, f = [], np.zeros(6)
    for _ in range(round(sc.duration / twin.tick_s)):
        twin.tick((2.0, 2.0))
        if d.time > 2.5:  # rolling at well over 1 m/s
            assert d.ncon == 1
            mujoco.mj_contactForce(m, d, 0, f)
            forces.append(f[0])
    assert twin.truth().speed > 1.5
    assert np.abs(np.array(forces) / weight - 1.0).max() < 0.1
