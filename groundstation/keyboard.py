"""Keyboard input from a terminal (no display needed): the terminal is put in cbreak mode
(keys arrive one by one, no echo; Ctrl-C still interrupts) and read without blocking.

Keys::

    w / Up      speed +0.1 m/s            s / Down    speed -0.1 m/s
    a / Left    lateral +2 deg (left)     d / Right   lateral -2 deg (right)
    c           centre: speed 0, lateral 0
    Enter       dead-man on / off (a toggle: terminals cannot report a key held down);
                switching it off also centres, so switching it on never lurches
    r           arm                       f           disarm
    Space       E-STOP: a controlled stop (the rover brakes to still, holds, then disarms;
                dead-man off, centred)
    K (shift)   KILL: motors off at once, the rover coasts (a forced disarm)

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

from groundstation.operator_input import InputError, OperatorInput
from protocol.codec import MANUAL_SPEED_FULL_SCALE_MPS

SOURCE = "keyboard"
SPEED_STEP_MPS = 0.1
LATERAL_STEP_DEG = 2.0
LATERAL_MAX_DEG = 25.0
"""Keyboard lateral travel, degrees (the firmware default LAT_MAX is 25.8 deg)."""

KEYS_HELP = (
    "keys: w/s or Up/Down speed +-0.1 m/s, a/d or Left/Right lateral +-2 deg, c centre, "
    "Enter dead-man on/off, r arm, f disarm, Space E-STOP (brake, then off), K kill (off now)"
)

_ARROWS = {b"A": "up", b"B": "down", b"C": "right", b"D": "left"}
_PLAIN = {
    ord("w"): "up", ord("s"): "down", ord("a"): "left", ord("d"): "right",
    ord("W"): "up", ord("S"): "down", ord("A"): "left", ord("D"): "right",
    ord("c"): "centre", ord("C"): "centre", ord("r"): "arm", ord("R"): "arm",
    ord("f"): "disarm", ord("F"): "disarm", ord(" "): "estop", ord("K"): "kill",
    ord("\r"): "enable", ord("\n"): "enable",
}  # fmt: skip


class KeyDecoder:
    """Bytes from a terminal to key names (see _PLAIN and the arrows' ESC [ A..D / ESC O A..D).
    Keeps an incomplete escape sequence for the next call; other bytes are ignored."""

    def __init__(self) -> None:
        self._pending = b""

    def feed(self, data: bytes) -> list[str]:
        """The keys completed by ``data``, in order."""
        buf = self._pending + data
        keys: list[str] = []
        i = 0
        while i < len(buf):
            b = buf[i]
            if b == 0x1B:
                if len(buf) - i < 3:
                    break  # wait for the rest of the sequence
                if buf[i + 1 : i + 2] in (b"[", b"O") and buf[i + 2 : i + 3] in _ARROWS:
                    keys.append(_ARROWS[buf[i + 2 : i + 3]])
                    i += 3
                else:
                    i += 1  # a lone ESC or a sequence we do not use
                continue
            key = _PLAIN.get(b)
            if key is not None:
                keys.append(key)
            i += 1
        self._pending = buf[i:]
        return keys


@dataclass
class KeyboardState:
    """References and dead-man driven by key names; ``apply`` returns the sample."""

    speed_mps: float = 0.0
    lateral_deg: float = 0.0
    enable: bool = False

    def apply(self, keys: list[str]) -> OperatorInput:
        """Apply ``keys`` in order; edges (arm, disarm, estop, kill) are True if pressed at
        all."""
        arm = disarm = estop = kill = False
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
                self.speed_mps = self.lateral_deg = 0.0
            elif key == "enable":
                self.enable = not self.enable
                if not self.enable:
                    self.speed_mps = self.lateral_deg = 0.0
            elif key == "arm":
                arm = True
            elif key == "disarm":
                disarm = True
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
        self.hung_up = False
        """True once the terminal hung up: poll() then reads neutral (dead-man released)."""
        if help_stream is not None:
            print(KEYS_HELP, file=help_stream, flush=True)

    def poll(self, now_s: float) -> OperatorInput:
        """Apply the keys typed since the last poll (``now_s`` unused)."""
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
        return self._state.apply(self._decoder.feed(data))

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
