"""Shared helpers: build scenarios in code, compute the closed forms of docs/twin.md from the
model's own masses."""

from __future__ import annotations

import math

import mujoco

from sim.scenario import Physics, Scenario, Terrain, parse_scenario
from sim.scene import SHELL_RADIUS_M, build_scene


def scenario(**raw: object) -> Scenario:
    """A Scenario from keyword sections, e.g. scenario(duration=5, terrain={"kind": "flat"})."""
    return parse_scenario(raw, src="test")


def com_offset_m() -> float:
    """System COM offset a (m) below the centre with the pendulum hanging straight down,
    computed by MuJoCo from the model's masses (docs/twin.md: a = (m_p l_p - m_e l_e) / M)."""
    model = build_scene(Terrain(kind="flat"), Physics()).model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    shell = model.body("shell").id
    return float(data.xpos[shell][2] - data.subtree_com[shell][2])


R = SHELL_RADIUS_M


def slope_hold_angle_deg(slope_deg: float, a: float) -> float:
    """Static pendulum angle on a slope: theta = asin(R sin(alpha) / a), degrees."""
    return math.degrees(math.asin(R * math.sin(math.radians(slope_deg)) / a))
