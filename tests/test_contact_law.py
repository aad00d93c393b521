"""The shell-ground contact law (docs/twin.md "The contact law"): MuJoCo's elliptic cone, in which
sliding, torsion and rolling share one friction budget, with the torsional coefficient a
scenario key. Every expectation is closed-form, from the model's masses and the coefficients:

- a shell spinning about the vertical without rolling feels the full torsional torque
  mu_t N, so its spin decays linearly at mu_t M g / I_zz (the spin-down a user runs on the
  prototype to identify mu_t);
- a rolling shell shares the budget: its torsional torque is mu_t N times
  mu_t |w_n| / sqrt((mu_t w_n)^2 + (mu_r |w_t|)^2 + (mu |v_s|)^2) (w_n spin about the contact
  normal, w_t rolling rate, v_s slip), the maximum-dissipation force of the elliptic cone.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hardware.rover import SHELL_RADIUS_M
from sim.scenario import Physics, ScenarioError, Terrain
from sim.scene import MODELS_DIR, build_scene
from sim.sensors import G0_M_S2
from sim.twin import Twin

from .helpers import scenario

ROVER_XML: Path = MODELS_DIR / "rover.xml"


def _spinning_twin(mu_t: float, spin_rad_s: float, speed_m_s: float = 0.0) -> Twin:
    """A twin on flat ground, pendulum hanging, motors at 0 A, its shell given a spin about the
    vertical (rad/s) and optionally rolling forward at ``speed_m_s`` (m/s) without slip, the
    inner assembly not swinging."""
    sc = scenario(duration=5.0, physics={"torsional_friction": mu_t}, sensors={"noise": False})
    twin = Twin(sc)
    m, d = twin.model, twin.data
    d.qvel[0] = speed_m_s
    d.qvel[3:6] = (0.0, speed_m_s / SHELL_RADIUS_M, spin_rad_s)  # shell frame = world at t = 0
    d.qvel[m.joint("pendulum_forward").dofadr[0]] = speed_m_s / SHELL_RADIUS_M  # axis -y
    mujoco.mj_forward(m, d)
    return twin


def _shell_angvel(twin: Twin) -> np.ndarray:
    """The shell's angular velocity in the world frame, rad/s."""
    d = twin.data
    return d.xmat[twin.model.body("shell").id].reshape(3, 3) @ d.qvel[3:6]


def _yaw_inertia(model: mujoco.MjModel) -> float:
    """The whole rover's inertia about the vertical through the centre with the pendulum
    hanging, kg m^2: every body's COM lies on that axis, so it is the sum of their I_zz."""
    for b in range(1, model.nbody):
        assert np.allclose(model.body_ipos[b][:2], 0.0) and np.allclose(model.body_pos[b][:2], 0.0)
    return float(model.body_inertia[1:, 2].sum())


@pytest.mark.parametrize("mu_t", [0.002, 0.005, 0.01])
def test_spin_down_without_rolling_decays_at_mu_t_n_over_izz(mu_t: float) -> None:
    """Pure torsion: the full coefficient acts. I_zz dw/dt = -mu_t M g, a linear (Coulomb)
    decay that stops at t = w0 I_zz / (mu_t M g)."""
    w0 = 6.0  # rad/s, about one turn a second
    twin = _spinning_twin(mu_t, w0)
    m = twin.model
    decel = mu_t * float(sum(m.body_mass)) * G0_M_S2 / _yaw_inertia(m)  # rad/s^2
    t_stop = w0 / decel
    rows = []
    while twin.now < min(t_stop + 0.5, 5.0):
        twin.tick((0.0, 0.0))
        rows.append((twin.now, _shell_angvel(twin)[2], np.hypot(*twin.data.qvel[:2])))
    t, w, v = np.array(rows).T
    assert v.max() < 1e-3  # it spins in place: no rolling, so no budget is shared
    decay = (t > 0.05) & (w > 0.2 * w0)
    slope, icpt = np.polyfit(t[decay], w[decay], 1)
    assert -slope == pytest.approx(decel, rel=0.02)
    assert np.abs(w[decay] - (slope * t[decay] + icpt)).max() < 0.01 * w0  # linear, not viscous
    assert np.abs(w[t > t_stop + 0.1]).max() < 0.01 * w0  # and it stops (static torsion)
    assert twin.warnings() == {}


def _budget_shares(
    mu: np.ndarray, w: np.ndarray, normal: np.ndarray, v_slip: np.ndarray
) -> tuple[float, float]:
    """Closed-form fractions of mu_t N and mu_r N the elliptic cone gives the torsional and the
    rolling torque for spin w_n = w . n, rolling w_t = w - w_n n and slip v_slip (m/s)."""
    wn = float(w @ normal)
    wt = float(np.linalg.norm(w - wn * normal))
    norm = math.sqrt((mu[2] * wn) ** 2 + (mu[3] * wt) ** 2 + (mu[0] * np.linalg.norm(v_slip)) ** 2)
    return mu[2] * abs(wn) / norm, mu[3] * wt / norm


def test_rolling_shell_shares_one_elliptic_budget_for_torsion_and_rolling() -> None:
    """At 1 m/s and 20 deg/s of yaw the torsional torque is only about a fifth of mu_t N (the
    twin's effective torsional friction while it rolls), as the elliptic cone says."""
    twin = _spinning_twin(0.005, math.radians(20.0), speed_m_s=1.0)
    m, d = twin.model, twin.data
    mu = m.pair_friction[0]
    shell = m.body("shell").id
    f = np.zeros(6)
    torsion, rolling = [], []
    while twin.now < 2.0:
        twin.tick((0.0, 0.0))
        if twin.ticks % 25 or twin.now < 0.1:  # every 50 ms, after the release transient
            continue
        assert d.ncon == 1
        mujoco.mj_contactForce(m, d, 0, f)  # contact frame: normal, 2 sliding, torsion, 2 rolling
        normal = d.contact.frame[0][:3]
        w = _shell_angvel(twin)
        v = d.qvel[:3] + np.cross(w, d.contact.pos[0] - d.xpos[shell])
        law_t, law_r = _budget_shares(mu, w, normal, v - (v @ normal) * normal)
        torsion.append((abs(f[3]) / (mu[2] * f[0]), law_t))
        rolling.append((math.hypot(f[4], f[5]) / (mu[3] * f[0]), law_r))
    torsion_a, rolling_a = np.array(torsion), np.array(rolling)
    assert torsion_a[0, 0] < 0.25  # far below the full coefficient
    # the soft (50 ms) friction rows let the torque run a few tens of ms off the law where the
    # yaw rate changes fast (it crosses zero near 1.2 s); on average they follow it
    assert np.abs(torsion_a[:, 0] - torsion_a[:, 1]).max() < 0.015
    assert torsion_a[:, 0].mean() == pytest.approx(torsion_a[:, 1].mean(), rel=0.03)
    np.testing.assert_allclose(rolling_a[:, 0], rolling_a[:, 1], rtol=0.02)
    assert twin.warnings() == {}


def test_torsional_friction_is_a_scenario_key_defaulting_to_rover_xml() -> None:
    spec = mujoco.MjSpec.from_file(str(ROVER_XML))
    assert Physics().torsional_friction == pytest.approx(spec.geom("shell").friction[1])
    sc = scenario(duration=1.0, physics={"torsional_friction": 0.01})
    assert sc.physics.torsional_friction == 0.01
    m = build_scene(Terrain(kind="ramp"), sc.physics).model
    assert m.geom("shell").friction[1] == pytest.approx(0.01)
    assert np.all(m.pair_friction[:, 2] == pytest.approx(0.01))  # every terrain pair
    for bad in (0.0, -0.001, 0.3):
        with pytest.raises(ScenarioError, match="torsional_friction"):
            scenario(duration=1.0, physics={"torsional_friction": bad})
