"""The joystick path end to end through a real SDL device: SDL's virtual joystick, attached
via ctypes in pygame's own libSDL2, opened by JoystickInput through pygame, read through SDL's
joystick update and event queue. Expected values are computed here from the mapping's
numbers, not by the code under test."""

from __future__ import annotations

import math
import os

import pytest

from groundstation.input import InputError, open_input
from groundstation.input.joystick import JoystickInput, NoJoystickError, init_sdl_headless
from groundstation.input.mapping import DEFAULT_MAPPING, load_mapping
from groundstation.input.sdl_virtual import VirtualJoystick, bundled_sdl


def _expected(raw: float, deadband: float, expo: float, invert: bool, full: float) -> float:
    x = -raw if invert else raw
    if abs(x) <= deadband:
        return 0.0
    u = (abs(x) - deadband) / (1.0 - deadband)
    return math.copysign((1.0 - expo) * u + expo * u**3, x) * full


@pytest.fixture
def pad():
    dev = VirtualJoystick(n_axes=6, n_buttons=11)
    yield dev
    dev.close()


def test_sdl_is_up_without_a_display_and_the_environment_is_left_as_it_was():
    before = dict(os.environ)
    pg = init_sdl_headless()
    assert pg.joystick.get_init() and pg.display.get_init()
    assert dict(os.environ) == before


def test_virtual_joystick_is_a_real_sdl_device_for_pygame(pad):
    pg = init_sdl_headless()
    assert pad.index < pg.joystick.get_count()
    js = pg.joystick.Joystick(pad.index)
    assert js.get_instance_id() == pad.instance_id
    assert (js.get_numaxes(), js.get_numbuttons()) == (6, 11)


@pytest.mark.parametrize(
    "speed_raw, lateral_raw",
    [(0.0, 0.0), (-1.0, 1.0), (-0.5, 0.3), (0.05, -0.07), (0.6, -0.9), (-0.2, 0.5)],
)
def test_stick_positions_come_out_shaped_by_the_mapping(pad, speed_raw, lateral_raw):
    m = load_mapping(DEFAULT_MAPPING)
    src = JoystickInput(m, pad.index)
    try:
        counts_s = pad.set_axis(m.speed.axis, speed_raw)
        counts_l = pad.set_axis(m.lateral.axis, lateral_raw)
        pad.set_button(m.buttons["enable"], True)
        inp = src.poll(0.0)
    finally:
        src.close()
    # pygame reads an axis as counts / 32768
    s, lat = m.speed, m.lateral
    want_speed = _expected(counts_s / 32768, s.deadband, s.expo, s.invert, s.full_scale)
    want_lat = _expected(counts_l / 32768, lat.deadband, lat.expo, lat.invert, lat.full_scale)
    assert inp.speed_mps == pytest.approx(want_speed, abs=1e-9)
    assert inp.lateral_deg == pytest.approx(want_lat, abs=1e-9)
    assert inp.enable is True
    assert inp.source == "joystick"
    assert not (inp.arm or inp.disarm or inp.estop)


def test_the_default_mapping_drives_forward_on_stick_up_and_left_on_stick_left(pad):
    m = load_mapping(DEFAULT_MAPPING)
    src = JoystickInput(m, pad.index)
    pad.set_axis(m.speed.axis, -1.0)  # SDL: up is negative
    pad.set_axis(m.lateral.axis, -1.0)  # SDL: left is negative
    inp = src.poll(0.0)
    src.close()
    assert inp.speed_mps == pytest.approx(m.speed.full_scale, rel=1e-3)
    assert inp.lateral_deg == pytest.approx(m.lateral.full_scale, rel=1e-3)
    assert inp.enable is False  # dead-man not held


def test_a_press_is_one_edge_however_long_held_and_the_dead_man_is_state(pad):
    m = load_mapping(DEFAULT_MAPPING)
    src = JoystickInput(m, pad.index)
    b = m.buttons
    try:
        pad.set_button(b["arm"], True)
        pressed = src.poll(0.0)
        first = src.poll(0.04)  # still held: no second edge
        pad.set_button(b["arm"], False)
        pad.set_button(b["estop"], True)
        pad.set_button(b["enable"], True)
        second = src.poll(0.08)
        third = src.poll(0.12)
        pad.set_button(b["estop"], False)
        pad.set_button(b["disarm"], True)
        pad.set_button(b["enable"], False)
        fourth = src.poll(0.16)
    finally:
        src.close()
    assert pressed.arm and not (pressed.disarm or pressed.estop)
    assert not first.arm
    assert second.estop and second.enable and not second.arm
    assert third.enable and not third.estop  # held: still enabled, but no new edge
    assert fourth.disarm and not fourth.enable


def test_a_quick_tap_inside_one_poll_period_is_not_missed(pad):
    m = load_mapping(DEFAULT_MAPPING)
    src = JoystickInput(m, pad.index)
    sdl = bundled_sdl()
    try:
        src.poll(0.0)
        # pressed and released between two polls; SDL's joystick update sees both (as its
        # evdev reader would read both events in one update)
        pad.set_button(m.buttons["estop"], True)
        sdl.SDL_JoystickUpdate()
        pad.set_button(m.buttons["estop"], False)
        sdl.SDL_JoystickUpdate()
        inp = src.poll(0.04)
    finally:
        src.close()
    assert inp.estop  # the state is released by now; the event queue kept the press


def test_unplugging_reads_neutral_and_plugging_back_in_resumes():
    m = load_mapping(DEFAULT_MAPPING)
    pad = VirtualJoystick(6, 11)
    src = JoystickInput(m, pad.index)
    pad.set_button(m.buttons["enable"], True)
    pad.set_axis(m.speed.axis, -1.0)
    assert src.poll(0.0).enable
    pad.close()
    gone = src.poll(0.04)
    assert src.unplugged and not gone.enable and gone.speed_mps == 0.0
    assert "UNPLUGGED" in src.describe()
    again = VirtualJoystick(6, 11)  # same kind of device, same GUID
    try:
        again.set_button(m.buttons["enable"], True)
        src.poll(0.08)
        back = src.poll(0.12)
        assert not src.unplugged and back.enable
    finally:
        src.close()
        again.close()


def test_a_device_with_too_few_buttons_for_the_mapping_is_refused():
    m = load_mapping(DEFAULT_MAPPING)
    small = VirtualJoystick(n_axes=2, n_buttons=2)
    try:
        with pytest.raises(InputError) as err:
            JoystickInput(m, small.index)
    finally:
        small.close()
    msg = str(err.value)
    assert "2 axes and 2 buttons" in msg and "--mapping" in msg and "\n" not in msg


def test_a_missing_joystick_is_reported_with_the_fallback_named():
    m = load_mapping(DEFAULT_MAPPING)
    n = init_sdl_headless().joystick.get_count()
    with pytest.raises(NoJoystickError) as err:
        JoystickInput(m, index=n)  # one past the last device SDL sees
    msg = str(err.value)
    if n == 0:
        assert msg == (
            "no joystick found (SDL sees 0 devices): plug one in or use --keyboard / --script FILE"
        )
    else:
        assert msg.startswith(f"no joystick {n} (SDL sees {n} device(s)")
    assert "--keyboard" in msg and "--script FILE" in msg


def test_open_input_falls_back_to_the_keyboard_and_says_so():
    n = init_sdl_headless().joystick.get_count()
    master, slave = os.openpty()
    try:
        opened = open_input("joystick", joystick_index=n, keyboard_fd=slave)
        try:
            assert opened.notice is not None and opened.notice.endswith(
                ": using the keyboard instead"
            )
            assert opened.notice.startswith("no joystick")
            assert opened.source.describe().startswith("keyboard")
        finally:
            opened.source.close()
        r, w = os.pipe()  # not a tty: no fallback left
        try:
            with pytest.raises(InputError) as err:
                open_input("joystick", joystick_index=n, keyboard_fd=r)
            assert "keyboard fallback is out too" in str(err.value)
            assert "--script FILE" in str(err.value)
        finally:
            os.close(r)
            os.close(w)
    finally:
        os.close(master)
        os.close(slave)


def test_open_input_without_fallback_raises_the_joystick_error():
    n = init_sdl_headless().joystick.get_count()
    with pytest.raises(NoJoystickError):
        open_input("joystick", joystick_index=n, fallback=False)


def test_open_input_opens_the_virtual_pad_as_a_joystick(pad):
    opened = open_input("joystick", joystick_index=pad.index)
    try:
        assert opened.notice is None
        assert "Virtual" in opened.source.describe()
    finally:
        opened.source.close()
