"""Keyboard input from a terminal (no display needed): the terminal is put in cbreak mode
(keys arrive one by one, no echo; Ctrl-C still interrupts) and read without blocking.

Keys::

    w / Up      speed +0.1 m/s            s / Down    speed -0.1 m/s
    a / Left    lateral +2 deg (left)     d / Right   lateral -2 deg (right)
    c           centre the steering (lateral 0; the speed stays)
    x           speed 0 (the steering stays)
    Enter       dead-man on / off (a toggle: terminals cannot report a key held down);
                switching it off also centres, so switching it on never lurches
    r           arm                       f           disarm
    Space       E-STOP: a controlled stop (the rover brakes to still, holds, then disarms;
                dead-man off, centred)
    K (shift)   KILL: motors off at once, the rover coasts (a forced disarm)
    q           quit, once confirmed by a second q within 2 s: the ground station stops and
                disarms the rover first (as on Ctrl-C; --leave-armed skips that)

Key parsing (``KeyDecoder``) and the driving state (``KeyboardState``) are pure; only
``KeyboardInput`` touches the terminal.
"""

from __future__ import annotations

import os
import select
import sys
import termios
import tty
from dataclasses import dataclass
from typing import TextIO

from groundstation.input.base import InputError, OperatorInput
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

SOURCE = "keyboard"
SPEED_STEP_MPS = 0.1
LATERAL_STEP_DEG = 2.0
LATERAL_MAX_DEG = 25.0
"""Keyboard lateral travel, degrees (the firmware default LAT_MAX is 25.8 deg)."""

KEYS_HELP = (
    "keys: w/s or Up/Down speed +-0.1 m/s, a/d or Left/Right lateral +-2 deg, c centre the "
    "steering, x speed 0, "
    "Enter dead-man on/off, r arm, f disarm, Space E-STOP (brake, then off), K kill (off now), "
    "q q quit (stops and disarms the rover first)"
)

_ARROWS = {b"A": "up", b"B": "down", b"C": "right", b"D": "left"}
_PLAIN = {
    ord("w"): "up", ord("s"): "down", ord("a"): "left", ord("d"): "right",
    ord("W"): "up", ord("S"): "down", ord("A"): "left", ord("D"): "right",
    ord("c"): "centre", ord("C"): "centre", ord("x"): "zero", ord("X"): "zero",
    ord("r"): "arm", ord("R"): "arm",
    ord("f"): "disarm", ord("F"): "disarm", ord(" "): "estop", ord("K"): "kill",
    ord("\r"): "enable", ord("\n"): "enable", ord("q"): "quit", ord("Q"): "quit",
}  # fmt: skip
QUIT_CONFIRM_S = 2.0
"""A second q within this long of the first quits (one stray q does not)."""


ESC_TIMEOUT_S = 0.05
"""An escape sequence not complete this long after its ESC is dropped (a terminal sends a
whole sequence in one write; 50 ms is what curses' ESCDELAY and Vim's ttimeoutlen use)."""


class KeyDecoder:
    """Bytes from a terminal to key names (see _PLAIN and the arrows' ESC [ A..D / ESC O A..D).

    Safe by construction: Space (E-STOP) is never part of an escape sequence, so whatever came
    before it, a Space is an E-STOP in the same call. A lone ESC (the Escape key) followed by
    any other byte is dropped and that byte decoded as itself; an unfinished ``ESC [`` or
    ``ESC O`` sequence is kept for the next call only until ESC_TIMEOUT_S after its ESC (when
    ``feed`` is told the time), and any byte that cannot continue it ends it. Complete
    sequences other than the arrows (function keys, page up, ...) are consumed and ignored, as
    are bytes that name no key."""

    def __init__(self) -> None:
        self._pending = b""
        self._pending_since: float | None = None

    def feed(self, data: bytes, now_s: float | None = None) -> list[str]:
        """The keys completed by ``data`` (arrived at ``now_s``, s, any monotonic clock), in
        order."""
        if (
            self._pending
            and now_s is not None
            and self._pending_since is not None
            and now_s - self._pending_since > ESC_TIMEOUT_S
        ):
            self._pending = b""  # an Escape key, or a sequence cut short: dropped, never held
        buf = self._pending + data
        keys: list[str] = []
        i = 0
        while i < len(buf):
            b = buf[i]
            if b == 0x1B:
                end = _sequence_end(buf, i)
                if end is None:
                    break  # incomplete: wait (up to ESC_TIMEOUT_S) for the rest
                seq = buf[i:end]
                if len(seq) == 3 and seq[1:2] in (b"[", b"O") and seq[2:3] in _ARROWS:
                    keys.append(_ARROWS[seq[2:3]])
                i = end  # a lone ESC is seq == ESC alone: the next byte is decoded as itself
                continue
            key = _PLAIN.get(b)
            if key is not None:
                keys.append(key)
            i += 1
        if i >= len(self._pending):  # what is left began in this call's data
            self._pending_since = now_s
        self._pending = buf[i:]
        if not self._pending:
            self._pending_since = None
        return keys


def _sequence_end(buf: bytes, i: int) -> int | None:
    """End (exclusive) of the escape sequence starting with the ESC at ``buf[i]``, or None
    while it may still go on. ``ESC [``: parameter bytes 0x30-0x3F and intermediates
    0x21-0x2F, then a final byte 0x40-0x7E (ECMA-48; Space, 0x20, is left out so it always
    stays an E-STOP); ``ESC O``: one final byte. Any other byte ends the sequence before it
    (so a lone ESC is just the ESC)."""
    if i + 1 >= len(buf):
        return None
    intro = buf[i + 1]
    if intro not in (0x5B, 0x4F):  # "[", "O"
        return i + 1
    j = i + 2
    if intro == 0x4F:
        if j >= len(buf):
            return None
        return j + 1 if 0x40 <= buf[j] <= 0x7E else j
    while j < len(buf):
        c = buf[j]
        if 0x40 <= c <= 0x7E:
            return j + 1
        if not (0x21 <= c <= 0x3F):
            return j  # cannot continue a sequence: it ends here, c is decoded as itself
        j += 1
    return None


@dataclass
class KeyboardState:
    """References and dead-man driven by key names; ``apply`` returns the sample."""

    speed_mps: float = 0.0
    lateral_deg: float = 0.0
    enable: bool = False
    quit_asked_s: float | None = None
    """When the first q of a quit was pressed (s), until confirmed or expired."""

    def apply(self, keys: list[str], now_s: float = 0.0) -> OperatorInput:
        """Apply ``keys`` in order at ``now_s`` (s); edges (arm, disarm, estop, kill, quit)
        are True if pressed at all; quit needs a second q within QUIT_CONFIRM_S."""
        arm = disarm = estop = kill = quit_ = False
        if self.quit_asked_s is not None and now_s - self.quit_asked_s > QUIT_CONFIRM_S:
            self.quit_asked_s = None
        top = MANUAL_SPEED_FULL_SCALE_MPS
        for key in keys:
            if key == "up":
                self.speed_mps = min(top, round(self.speed_mps + SPEED_STEP_MPS, 6))
            elif key == "down":
                self.speed_mps = max(-top, round(self.speed_mps - SPEED_STEP_MPS, 6))
            elif key == "left":
                self.lateral_deg = min(LATERAL_MAX_DEG, self.lateral_deg + LATERAL_STEP_DEG)
            elif key == "right":
                self.lateral_deg = max(-LATERAL_MAX_DEG, self.lateral_deg - LATERAL_STEP_DEG)
            elif key == "centre":
                self.lateral_deg = 0.0
            elif key == "zero":
                self.speed_mps = 0.0
            elif key == "enable":
                self.enable = not self.enable
                if not self.enable:
                    self.speed_mps = self.lateral_deg = 0.0
            elif key == "arm":
                arm = True
            elif key == "disarm":
                disarm = True
            elif key == "quit":
                if self.quit_asked_s is None:
                    self.quit_asked_s = now_s
                else:
                    quit_ = True
                    self.quit_asked_s = None
            elif key in ("estop", "kill"):
                estop, kill = estop or key == "estop", kill or key == "kill"
                self.enable = False
                self.speed_mps = self.lateral_deg = 0.0
        return OperatorInput(
            speed_mps=self.speed_mps,
            lateral_deg=self.lateral_deg,
            enable=self.enable,
            arm=arm,
            disarm=disarm,
            estop=estop,
            kill=kill,
            quit=quit_,
            source=SOURCE,
        )


class KeyboardInput:
    """Keys from the terminal ``fd`` (None: stdin). Raises InputError when ``fd`` is not a
    terminal. The terminal's settings are restored by close()."""

    def __init__(self, fd: int | None = None, help_stream: TextIO | None = None) -> None:
        if fd is None:
            try:
                fd = sys.stdin.fileno() if sys.stdin is not None else -1
            except (OSError, ValueError):  # replaced by a file-like without a descriptor
                fd = -1
        if fd < 0 or not os.isatty(fd):
            reason = "keyboard input needs a terminal and stdin is not a tty"
            raise InputError(f"{reason}: run in a terminal or use --script FILE", reason)
        self._fd = fd
        self._saved: list | None = termios.tcgetattr(fd)
        tty.setcbreak(fd, termios.TCSANOW)
        self._decoder = KeyDecoder()
        self._state = KeyboardState()
        self._help = help_stream
        self.hung_up = False
        """True once the terminal hung up: poll() then reads neutral (dead-man released)."""
        if help_stream is not None:
            print(KEYS_HELP, file=help_stream, flush=True)

    def poll(self, now_s: float) -> OperatorInput:
        """Apply the keys typed since the last poll; ``now_s`` (s, monotonic) times out an
        unfinished escape sequence."""
        data = b""
        while (
            not self.hung_up
            and self._saved is not None
            and select.select([self._fd], [], [], 0.0)[0]
        ):
            try:
                chunk = os.read(self._fd, 256)
            except OSError:
                chunk = b""
            if not chunk:  # readable but empty: the terminal hung up; let go of the dead-man
                self.hung_up = True
                self._state = KeyboardState()
                break
            data += chunk
        if self.hung_up:
            return OperatorInput(source=SOURCE)
        asked, enabled = self._state.quit_asked_s, self._state.enable
        inp = self._state.apply(self._decoder.feed(data, now_s), now_s)
        if self._help is not None and inp.enable != enabled:
            state = "ON (driving)" if inp.enable else "off (stopped, centred)"
            print(f"keyboard: dead-man {state}", file=self._help, flush=True)
        if self._help is not None and asked is None and self._state.quit_asked_s is not None:
            print(
                f"press q again within {QUIT_CONFIRM_S:g} s to quit (the rover is stopped and "
                "disarmed first)",
                file=self._help,
                flush=True,
            )
        return inp

    def describe(self) -> str:
        """Which keys do what."""
        return f"keyboard ({KEYS_HELP})"

    def close(self) -> None:
        """Restore the terminal."""
        if self._saved is not None:
            try:
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            except termios.error:
                pass  # the terminal is gone: nothing to restore
            self._saved = None
