"""The operator's input devices and ``open_input``, which opens one by name and falls back from
a missing joystick to the keyboard, saying so.

Devices, registered by name and imported only when chosen (so ``spherebench gcs --help`` loads
none of them, nor pygame):

    joystick   groundstation.input.joystick.JoystickInput: pygame/SDL2 and a mapping file
               (groundstation.input.mapping)
    keyboard   groundstation.input.keyboard.KeyboardInput: a raw terminal
    script     groundstation.input.script.ScriptInput: a TOML file of timed references and
               presses, for headless runs

What they share (the OperatorInput sample, the InputSource protocol, InputError) is in
groundstation.input.base, the one module of the package the devices import.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from groundstation.input.base import (
    InputError,
    InputSource,
    NoJoystickError,
    OperatorInput,
)

__all__ = [
    "DEVICES",
    "INPUT_KINDS",
    "InputError",
    "InputSource",
    "NoJoystickError",
    "OpenedInput",
    "OperatorInput",
    "device_class",
    "open_input",
]

DEVICES: dict[str, str] = {
    "joystick": "groundstation.input.joystick:JoystickInput",
    "keyboard": "groundstation.input.keyboard:KeyboardInput",
    "script": "groundstation.input.script:ScriptInput",
}
"""Input kind -> "module:Class", imported on first use."""
INPUT_KINDS = tuple(DEVICES)


@dataclass(frozen=True)
class OpenedInput:
    """What ``open_input`` opened, and why it is not what was asked for (if it is not)."""

    source: InputSource
    notice: str | None
    """None when the asked-for kind opened; else the one line to show the operator (e.g.
    "no joystick found (...): using the keyboard instead")."""


def device_class(kind: str) -> Callable[..., InputSource]:
    """The device class registered for ``kind`` (a key of DEVICES), imported now."""
    module_name, _, class_name = DEVICES[kind].partition(":")
    return getattr(importlib.import_module(module_name), class_name)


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
    if kind not in DEVICES:
        raise InputError(f"unknown input kind {kind!r}: use one of {', '.join(INPUT_KINDS)}")
    if kind == "script":
        if script is None:
            raise InputError("--script needs a FILE.toml (see groundstation/scripts/)")
        return OpenedInput(device_class("script")(script), None)
    if kind == "keyboard":
        return OpenedInput(device_class("keyboard")(keyboard_fd, help_stream=stream), None)
    from groundstation.input.mapping import DEFAULT_MAPPING, load_mapping

    spec = load_mapping(DEFAULT_MAPPING if mapping is None else mapping)
    try:
        return OpenedInput(device_class("joystick")(spec, joystick_index), None)
    except NoJoystickError as exc:
        if not fallback:
            raise
        try:
            source = device_class("keyboard")(keyboard_fd, help_stream=stream)
        except InputError as kb_exc:
            raise InputError(
                f"{exc.reason}, and the keyboard fallback is out too ({kb_exc.reason}): "
                "plug a joystick in, run in a terminal, or use --script FILE"
            ) from None
        return OpenedInput(source, f"{exc.reason}: using the keyboard instead")
