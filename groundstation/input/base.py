"""What the operator asks for, whatever the device: the OperatorInput value, the InputSource
protocol every device implements, and ``open_input``, which opens one by name and falls back
from a missing joystick to the keyboard, saying so.

Sources: ``groundstation.joystick.JoystickInput`` (pygame/SDL2 and a mapping file),
``groundstation.keyboard.KeyboardInput`` (a raw terminal), ``groundstation.script_input.
ScriptInput`` (a TOML file of timed references and presses, for headless runs).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

INPUT_KINDS = ("joystick", "keyboard", "script")


class InputError(ValueError):
    """An input device or file cannot be used; the message is one line naming the problem and
    the fix (the CLI prints it and exits 2). ``reason`` is the problem alone, without the fix
    (for messages that combine two failures)."""

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason if reason is not None else message


def read_toml(path: str | Path, what: str, hint: str, error: type[InputError]) -> dict:
    """The TOML table of the ``what`` file ``path`` ("mapping", "script"); ``error`` (one
    line, ending in ``hint`` when the file cannot be read) when it is missing or not TOML."""
    import tomllib

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{what} {p}: cannot read it ({exc.strerror}): {hint}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {p}: not valid TOML ({exc})") from None


@dataclass(frozen=True)
class OperatorInput:
    """One sample of the operator's intent.

    ``arm``, ``disarm``, ``estop`` and ``kill`` are edges: True in exactly one sample per
    press. E-STOP is a controlled stop (IEC 60204-1 category 1: the rover brakes to still,
    holds, then its motors go off); kill cuts the motors at once (category 0: it coasts).
    ``enable`` is the dead-man: while it is False the rover is told speed 0 and lateral 0
    whatever the references say.
    """

    speed_mps: float = 0.0
    """Speed reference, m/s (+ = forward)."""
    lateral_deg: float = 0.0
    """Lateral joint angle reference, degrees (+ = towards +y, left)."""
    enable: bool = False
    """Dead-man held."""
    arm: bool = False
    """Arm pressed since the last sample."""
    disarm: bool = False
    """Disarm pressed since the last sample."""
    estop: bool = False
    """Emergency stop (controlled: brake, hold, then motors off) pressed since the last sample."""
    kill: bool = False
    """Kill (motors off at once; the rover coasts) pressed since the last sample."""
    quit: bool = False
    """Quit asked for (and confirmed) since the last sample: the ground station stops and
    disarms the rover, then exits."""
    source: str = ""
    """Which device made it ("joystick", "keyboard", "script")."""


class InputSource(Protocol):
    """A device the operator drives with. ``poll`` never blocks and never raises for a device
    that was opened; a device that goes away reads as neutral (dead-man released)."""

    def poll(self, now_s: float) -> OperatorInput:
        """The operator's intent at ``now_s`` (s, the caller's monotonic clock)."""
        ...

    def close(self) -> None:
        """Release the device (restore the terminal, close the joystick)."""
        ...

    def describe(self) -> str:
        """One line saying what the device is and how to drive it."""
        ...


@dataclass(frozen=True)
class OpenedInput:
    """What ``open_input`` opened, and why it is not what was asked for (if it is not)."""

    source: InputSource
    notice: str | None
    """None when the asked-for kind opened; else the one line to show the operator (e.g.
    "no joystick found (...): using the keyboard instead")."""


def open_input(
    kind: str,
    *,
    mapping: str | Path | None = None,
    joystick_index: int = 0,
    script: str | Path | None = None,
    keyboard_fd: int | None = None,
    fallback: bool = True,
    stream: TextIO | None = None,
) -> OpenedInput:
    """Open the input ``kind`` ("joystick" | "keyboard" | "script").

    joystick: ``mapping`` is a mapping TOML (None: groundstation/mappings/gamepad.toml) and
    ``joystick_index`` the SDL device index; when no joystick is there and ``fallback`` is set,
    the keyboard (``keyboard_fd``, default stdin) is opened instead and the notice names it.
    keyboard: ``keyboard_fd`` (default stdin) must be a terminal. script: ``script`` is the TOML
    file. ``stream`` is where the keyboard source writes its key help (None: nowhere).
    Raises InputError (one line) when nothing usable opens.
    """
    if kind == "script":
        if script is None:
            raise InputError("--script needs a FILE.toml (see groundstation/scripts/)")
        from groundstation.script_input import ScriptInput

        return OpenedInput(ScriptInput(script), None)
    if kind == "keyboard":
        from groundstation.keyboard import KeyboardInput

        return OpenedInput(KeyboardInput(keyboard_fd, help_stream=stream), None)
    if kind != "joystick":
        raise InputError(f"unknown input kind {kind!r}: use one of {', '.join(INPUT_KINDS)}")
    from groundstation.input_mapping import DEFAULT_MAPPING, load_mapping
    from groundstation.joystick import JoystickInput, NoJoystickError

    spec = load_mapping(DEFAULT_MAPPING if mapping is None else mapping)
    try:
        return OpenedInput(JoystickInput(spec, joystick_index), None)
    except NoJoystickError as exc:
        if not fallback:
            raise
        from groundstation.keyboard import KeyboardInput

        try:
            source = KeyboardInput(keyboard_fd, help_stream=stream)
        except InputError as kb_exc:
            raise InputError(
                f"{exc.reason}, and the keyboard fallback is out too ({kb_exc.reason}): "
                "plug a joystick in, run in a terminal, or use --script FILE"
            ) from None
        return OpenedInput(source, f"{exc.reason}: using the keyboard instead")
