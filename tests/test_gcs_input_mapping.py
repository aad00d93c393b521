"""Joystick mapping files and the axis shaping (deadband, expo, inversion)."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundstation.input.mapping import (
    DEFAULT_MAPPING,
    MappingError,
    load_mapping,
    parse_mapping,
    shape_axis,
)

deadbands = st.floats(0.0, 0.5)
expos = st.floats(0.0, 1.0)
# what SDL delivers: an int16 axis over 32767 (the smallest deflection is 3e-5; a subnormal
# float such as 2e-311 cannot come from a joystick, and its cube underflows to 0)
raws = st.integers(-32768, 32767).map(lambda k: max(-1.0, k / 32767.0))


def _table() -> dict:
    return tomllib.loads(DEFAULT_MAPPING.read_text())


def test_the_default_mapping_parses():
    m = load_mapping(DEFAULT_MAPPING)
    assert m.speed.axis != m.lateral.axis
    assert len(set(m.buttons.values())) == 4
    assert 0 < m.speed.full_scale <= 2.5


@given(raws, deadbands, expos)
def test_inside_the_deadband_reads_zero_and_outside_it_keeps_the_sign(raw, d, e):
    y = shape_axis(raw, d, e, invert=False)
    if abs(raw) <= d:
        assert y == 0.0
    else:
        assert math.copysign(1.0, y) == math.copysign(1.0, raw)
        assert 0.0 < abs(y) <= 1.0 + 1e-12


@given(deadbands, expos)
def test_full_deflection_reaches_full_scale_both_ways(d, e):
    assert shape_axis(1.0, d, e, False) == pytest.approx(1.0)
    assert shape_axis(-1.0, d, e, False) == pytest.approx(-1.0)
    assert shape_axis(1.0, d, e, True) == pytest.approx(-1.0)


@given(raws, deadbands, expos)
def test_shaping_is_odd_and_inversion_negates(raw, d, e):
    assert shape_axis(-raw, d, e, False) == pytest.approx(-shape_axis(raw, d, e, False))
    assert shape_axis(raw, d, e, True) == pytest.approx(-shape_axis(raw, d, e, False))


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), deadbands, expos)
def test_shaping_is_monotonic(a, b, d, e):
    lo, hi = min(a, b), max(a, b)
    assert shape_axis(lo, d, e, False) <= shape_axis(hi, d, e, False) + 1e-12


def test_deadband_edge_is_continuous_and_expo_is_the_cubic_blend():
    d, e = 0.1, 0.5
    assert shape_axis(d + 1e-9, d, e, False) == pytest.approx(0.0, abs=1e-8)
    # halfway between the deadband edge and full: u = 0.5, y = 0.5 u + 0.5 u^3
    assert shape_axis(0.55, d, e, False) == pytest.approx(0.5 * 0.5 + 0.5 * 0.125)
    # expo 0 is linear, expo 1 is cubic
    assert shape_axis(0.55, d, 0.0, False) == pytest.approx(0.5)
    assert shape_axis(0.55, d, 1.0, False) == pytest.approx(0.125)


def test_out_of_range_and_nan_raw_values_are_clamped_or_zero():
    assert shape_axis(3.0, 0.1, 0.3, False) == pytest.approx(1.0)
    assert shape_axis(float("nan"), 0.1, 0.3, False) == 0.0


def test_axis_map_scales_by_full_scale():
    m = load_mapping(DEFAULT_MAPPING)
    assert m.speed.value(-1.0 if m.speed.invert else 1.0) == pytest.approx(m.speed.full_scale)


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (lambda t: t["speed"].update(deadband=1.0), "[speed] deadband must be >= 0 and < 1"),
        (lambda t: t["speed"].update(max_mps=3.0), "[speed] max_mps must be >= 0 and <= 2.5"),
        (lambda t: t["speed"].update(max_mps=0.0), "[speed] max_mps must be > 0"),
        (lambda t: t["lateral"].update(expo=-0.1), "[lateral] expo must be >= 0"),
        (lambda t: t["lateral"].update(invert="yes"), "[lateral] invert must be true or false"),
        (lambda t: t["lateral"].update(axis=-1), "[lateral] axis must be an index >= 0"),
        (lambda t: t["lateral"].update(axis=t["speed"]["axis"]), "is the speed axis too"),
        (lambda t: t["buttons"].update(arm=t["buttons"]["estop"]), "[buttons] estop is button"),
        (lambda t: t["buttons"].pop("estop"), "[buttons] estop is missing"),
        (lambda t: t["buttons"].update(turbo=3), "[buttons] turbo is not a mapping key"),
        (lambda t: t.update(colour="red"), "colour is not a mapping key"),
        (lambda t: t["speed"].update(axis=1.5), "[speed] axis must be an index"),
    ],
)
def test_bad_entries_are_one_line_naming_file_and_key(edit, fragment):
    table = _table()
    edit(table)
    with pytest.raises(MappingError) as err:
        parse_mapping(table, "pad.toml")
    msg = str(err.value)
    assert msg.startswith("mapping pad.toml: ")
    assert fragment in msg
    assert "\n" not in msg


def test_a_missing_or_broken_file_is_one_line(tmp_path):
    with pytest.raises(MappingError) as err:
        load_mapping(tmp_path / "nope.toml")
    assert "cannot read it" in str(err.value) and str(DEFAULT_MAPPING) in str(err.value)
    bad = tmp_path / "bad.toml"
    bad.write_text("[speed\naxis = 1\n")
    with pytest.raises(MappingError) as err:
        load_mapping(bad)
    assert "not valid TOML" in str(err.value) and "\n" not in str(err.value)
