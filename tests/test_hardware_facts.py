"""One source for every hardware fact: the places that cannot import ``hardware`` (the MJCF,
the firmware's C defaults, its mode enum) agree with it, and with the dialect."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from groundstation.session import DEFAULT_LATERAL_LIMIT_RAD
from groundstation.vehicle import MODE_NAMES
from hardware import rover as hw
from protocol.codec import FIRMWARE_MODES
from sim.firmware import MODES, default_params

REPO = Path(__file__).resolve().parent.parent
ROVER_XML = REPO / "sim" / "models" / "rover.xml"
CORE_H = REPO / "firmware" / "include" / "rover_core.h"


def _geom(name: str) -> ET.Element:
    geom = ET.parse(ROVER_XML).getroot().find(f".//geom[@name='{name}']")
    assert geom is not None, f"rover.xml has no geom {name!r}"
    return geom


def test_the_mjcf_shell_is_the_hardware_shell_radius():
    assert float(_geom("shell").get("size")) == hw.SHELL_RADIUS_M


def test_the_mjcf_pendulum_mass_sits_at_the_hardware_centre_of_mass():
    x, y, z = (float(v) for v in _geom("pendulum_mass").get("pos").split())
    assert (x, y, -z) == (0.0, 0.0, hw.PENDULUM_COM_M)


def test_the_firmware_defaults_are_the_drive_chain_of_the_hardware():
    p = default_params()
    eta = hw.MOTOR_EFFICIENCY * hw.ETA_GEARHEAD * hw.ETA_BELT * hw.ETA_DIFFERENTIAL
    assert p["gear_ratio"] == pytest.approx(hw.GEAR_RATIO)
    # the C default writes N kT eta with eta rounded to 0.61
    assert p["torque_per_amp"] == pytest.approx(hw.GEAR_RATIO * hw.MOTOR_KT_NM_PER_A * eta, 1e-3)


def test_the_ground_station_assumes_the_firmware_default_lateral_limit():
    assert default_params()["lateral_max_rad"] == pytest.approx(DEFAULT_LATERAL_LIMIT_RAD)


def test_the_firmware_mode_enum_is_the_dialect_mode_enum_everywhere():
    text = CORE_H.read_text()
    body = re.search(r"enum rc_mode \{(.*?)\};", text, re.S)
    assert body is not None
    c_modes = dict(
        (int(v), n.lower()) for n, v in re.findall(r"RC_MODE_(\w+)\s*=\s*(\d+)", body.group(1))
    )
    assert tuple(c_modes[v] for v in range(len(c_modes))) == FIRMWARE_MODES
    assert MODES == FIRMWARE_MODES
    assert MODE_NAMES == dict(enumerate(FIRMWARE_MODES))
