"""The terminal keyboard source, through a real pseudo-terminal pair (os.openpty): key bytes
written on the master side arrive at KeyboardInput on the slave side."""

from __future__ import annotations

import os
import select
import termios

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.input import InputError
from groundstation.input.keyboard import (
    ESC_TIMEOUT_S,
    LATERAL_STEP_DEG,
    SPEED_STEP_MPS,
    KeyboardInput,
    KeyboardState,
    KeyDecoder,
)


def _type(master: int, slave: int, keys: bytes) -> None:
    """Write keys on the master side and wait until the slave side has them (the pty hands
    bytes over through a kernel work queue, not always before write() returns)."""
    os.write(master, keys)
    select.select([slave], [], [], 5.0)


@pytest.fixture
def pty():
    master, slave = os.openpty()
    yield master, slave
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_keys_typed_on_the_terminal_drive_the_references(pty):
    master, slave = pty
    kb = KeyboardInput(slave)
    try:
        _type(master, slave, b"www")
        a = kb.poll(0.0)
        _type(master, slave, b"\x1b[A\x1b[B\x1b[Ba")  # up, down, down arrows, then a
        b = kb.poll(0.04)
        _type(master, slave, b"\x1b[D\x1b[Cd")  # left, right arrows, then d
        c = kb.poll(0.08)
        _type(master, slave, b"cx")  # centre the steering, then speed 0
        d = kb.poll(0.12)
    finally:
        kb.close()
    assert a.speed_mps == pytest.approx(3 * SPEED_STEP_MPS) and a.lateral_deg == 0.0
    assert b.speed_mps == pytest.approx(2 * SPEED_STEP_MPS)
    assert b.lateral_deg == pytest.approx(LATERAL_STEP_DEG)  # a = left = +
    assert c.lateral_deg == pytest.approx(0.0)
    assert (d.speed_mps, d.lateral_deg) == (0.0, 0.0)
    assert a.source == "keyboard"


def test_enter_toggles_the_dead_man_and_releasing_it_centres(pty):
    master, slave = pty
    kb = KeyboardInput(slave)
    try:
        first = kb.poll(0.0)
        _type(master, slave, b"\rww")
        on = kb.poll(0.04)
        still = kb.poll(0.08)
        _type(master, slave, b"\r")
        off = kb.poll(0.12)
    finally:
        kb.close()
    assert not first.enable
    assert on.enable and still.enable and on.speed_mps == pytest.approx(0.2)
    assert not off.enable and off.speed_mps == 0.0


def test_arm_disarm_and_estop_are_one_edge_per_press(pty):
    master, slave = pty
    kb = KeyboardInput(slave)
    try:
        _type(master, slave, b"\rwr")
        armed = kb.poll(0.0)
        quiet = kb.poll(0.04)
        _type(master, slave, b" ")
        stop = kb.poll(0.08)
        _type(master, slave, b"f")
        disarm = kb.poll(0.12)
    finally:
        kb.close()
    assert armed.arm and not quiet.arm
    assert stop.estop and not stop.enable and stop.speed_mps == 0.0
    assert disarm.disarm and not disarm.estop


def test_an_arrow_split_across_reads_is_still_one_key():
    dec = KeyDecoder()
    assert dec.feed(b"\x1b") == []
    assert dec.feed(b"[") == []
    assert dec.feed(b"Aw") == ["up", "up"]
    assert dec.feed(b"\x1bOD") == ["left"]  # application cursor mode
    assert dec.feed(b"\x1b[5~z") == []  # page-up and an unused key: ignored


def test_a_stray_escape_never_holds_back_the_e_stop():
    # the measured bug: ESC then Space waited for a third byte
    assert "estop" in KeyDecoder().feed(b"\x1b ")
    dec = KeyDecoder()
    assert dec.feed(b"\x1b") == []
    assert dec.feed(b" ") == ["estop"]
    dec = KeyDecoder()
    assert dec.feed(b"\x1b[1;") == []  # an unfinished sequence...
    assert dec.feed(b" ") == ["estop"]  # ...ends at the Space
    assert dec.feed(b"\x1bf") == ["disarm"]  # Escape, then f: the f is a disarm


def test_an_unfinished_escape_sequence_is_dropped_after_the_timeout():
    dec = KeyDecoder()
    assert dec.feed(b"\x1b[", now_s=10.0) == []
    # the rest of an arrow 60 ms later is no longer an arrow: its final byte stands alone
    assert dec.feed(b"A", now_s=10.0 + ESC_TIMEOUT_S + 0.01) == ["left"]  # "A": a left key
    assert dec.feed(b"\x1b[", now_s=20.0) == []
    assert dec.feed(b"A", now_s=20.0 + 0.5 * ESC_TIMEOUT_S) == ["up"]  # in time: the arrow


@settings(max_examples=400, deadline=None)
@given(
    prefix=st.lists(st.binary(max_size=12), max_size=6),
    gaps=st.lists(st.floats(0.0, 0.2), min_size=7, max_size=7),
)
def test_any_input_then_space_is_an_e_stop_in_the_same_poll(prefix, gaps):
    dec, state = KeyDecoder(), KeyboardState()
    t = 0.0
    for chunk, gap in zip(prefix, gaps, strict=False):
        t += gap
        state.apply(dec.feed(chunk, now_s=t))
    out = state.apply(dec.feed(b" ", now_s=t + gaps[-1]))
    assert out.estop and not out.enable and out.speed_mps == 0.0


def test_the_terminal_is_cbreak_while_open_and_restored_on_close(pty):
    _, slave = pty
    before = termios.tcgetattr(slave)
    kb = KeyboardInput(slave)
    during = termios.tcgetattr(slave)
    kb.close()
    after = termios.tcgetattr(slave)
    lflag = 3
    assert before[lflag] & termios.ICANON and before[lflag] & termios.ECHO
    assert not during[lflag] & termios.ICANON and not during[lflag] & termios.ECHO
    assert during[lflag] & termios.ISIG  # Ctrl-C still interrupts
    assert after == before


def test_a_terminal_that_hangs_up_reads_neutral(pty):
    master, slave = pty
    kb = KeyboardInput(slave)
    try:
        _type(master, slave, b"\rww")
        assert kb.poll(0.0).enable
        os.close(master)
        select.select([slave], [], [], 5.0)  # readable once hung up
        gone = kb.poll(0.04)
    finally:
        kb.close()
    assert kb.hung_up and not gone.enable and gone.speed_mps == 0.0


def test_not_a_terminal_is_one_line_naming_the_fix():
    r, w = os.pipe()
    try:
        with pytest.raises(InputError) as err:
            KeyboardInput(r)
    finally:
        os.close(r)
        os.close(w)
    msg = str(err.value)
    assert msg == (
        "keyboard input needs a terminal and stdin is not a tty: "
        "run in a terminal or use --script FILE"
    )


def test_shift_k_is_the_kill_and_space_the_controlled_e_stop():
    dec, state = KeyDecoder(), KeyboardState()
    state.apply(dec.feed(b"\rww"))
    stop = state.apply(dec.feed(b" "))
    assert stop.estop and not stop.kill and not stop.enable and stop.speed_mps == 0.0
    state.apply(dec.feed(b"\rw"))
    kill = state.apply(dec.feed(b"K"))
    assert kill.kill and not kill.estop and not kill.enable and kill.speed_mps == 0.0
    assert not state.apply(dec.feed(b"k")).kill  # lower case is not a kill: it takes a shift


def test_c_centres_the_steering_only_and_x_zeroes_the_speed_only():
    k = KeyboardState()
    k.apply(["enable", "up", "up", "up", "left", "left"])
    centred = k.apply(["centre"])
    assert centred.lateral_deg == 0.0 and centred.speed_mps == pytest.approx(0.3)
    k.apply(["right"])
    stopped = k.apply(["zero"])
    assert stopped.speed_mps == 0.0 and stopped.lateral_deg == -2.0 and stopped.enable
    # the measured surprise: centring and then slowing down never drives backwards
    k2 = KeyboardState()
    k2.apply(["enable", "up", "up", "up", "up", "up", "centre"])
    assert k2.apply(["down", "down"]).speed_mps == pytest.approx(0.3)
