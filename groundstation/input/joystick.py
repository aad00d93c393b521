"""Joystick input through pygame (SDL2), shaped by a mapping file (groundstation.input.mapping).

Headless: SDL's joystick subsystem needs no display, but the joystick's state only moves when
SDL pumps its events, and pygame pumps only with its video subsystem up. ``init_sdl_headless``
therefore brings video up with SDL's ``dummy`` driver (no window, no display needed) unless
the caller chose a driver in SDL_VIDEODRIVER; the variable is set only for that one init call
and restored at once. Button presses are read from the event queue (JOYBUTTONDOWN), so a press
shorter than the poll period is still seen once; axes and the dead-man are read as state.
JoystickInput owns pygame's event queue: each poll drains it.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import TYPE_CHECKING

from groundstation.input.base import InputError, NoJoystickError, OperatorInput

if TYPE_CHECKING:
    from groundstation.input.mapping import JoystickMapping

SOURCE = "joystick"
_FALLBACK = "use --keyboard / --script FILE"


def import_pygame() -> ModuleType:
    """pygame, imported without its banner on stdout (which would corrupt ``--json``
    output): PYGAME_HIDE_SUPPORT_PROMPT is set, if unset, just for the first import."""
    if "PYGAME_HIDE_SUPPORT_PROMPT" in os.environ:
        import pygame
    else:
        os.environ["PYGAME_HIDE_SUPPORT_PROMPT"] = "1"
        try:
            import pygame
        finally:
            os.environ.pop("PYGAME_HIDE_SUPPORT_PROMPT", None)
    return pygame


def init_sdl_headless() -> ModuleType:
    """Bring up pygame's video (dummy driver unless SDL_VIDEODRIVER is set: see the module
    docstring) and joystick subsystems, once; returns pygame. Raises InputError if SDL
    refuses."""
    pygame = import_pygame()
    if not pygame.display.get_init():
        chosen = "SDL_VIDEODRIVER" in os.environ
        if not chosen:
            os.environ["SDL_VIDEODRIVER"] = "dummy"
        try:
            pygame.display.init()
        except pygame.error as exc:
            raise InputError(f"SDL video init failed ({exc}): unset SDL_VIDEODRIVER") from None
        finally:
            if not chosen:
                os.environ.pop("SDL_VIDEODRIVER", None)
    if not pygame.joystick.get_init():
        try:
            pygame.joystick.init()
        except pygame.error as exc:
            raise InputError(f"SDL joystick init failed ({exc}): {_FALLBACK}") from None
    return pygame


class JoystickInput:
    """A joystick (SDL device ``index``) read through ``mapping``.

    Raises NoJoystickError naming the fallback when there is no such device, and InputError
    when the device has fewer axes or buttons than the mapping uses. If the device is
    unplugged, poll() reads neutral (dead-man released) until a device with the same GUID is
    plugged in again.
    """

    def __init__(self, mapping: JoystickMapping, index: int = 0) -> None:
        pg = init_sdl_headless()
        self._pg = pg
        self.mapping = mapping
        self.index = index
        n = pg.joystick.get_count()
        if n == 0:
            reason = "no joystick found (SDL sees 0 devices)"
            raise NoJoystickError(f"{reason}: plug one in or {_FALLBACK}", reason)
        if not 0 <= index < n:
            reason = f"no joystick {index} (SDL sees {n} device(s), indices 0..{n - 1})"
            raise NoJoystickError(f"{reason}: pick one of those or {_FALLBACK}", reason)
        pg.event.get()  # what queued before we opened is not a press meant for us
        self._open(index)
        self._guid = self._js.get_guid()
        self.unplugged = False
        self._pressed: set[int] = set()

    def _open(self, index: int) -> None:
        js = self._pg.joystick.Joystick(index)
        js.init()
        m = self.mapping
        n_axes, n_buttons = js.get_numaxes(), js.get_numbuttons()
        if n_axes <= m.max_axis or n_buttons <= m.max_button:
            name = js.get_name()
            js.quit()
            raise InputError(
                f"joystick {index} ({name}) has {n_axes} axes and "
                f"{n_buttons} buttons, mapping {m.origin} uses axis {m.max_axis} and "
                f"button {m.max_button}: give a mapping for this device (--mapping FILE)"
            )
        self._js = js
        self._instance = js.get_instance_id()

    def _drain_events(self) -> None:
        pg = self._pg
        for ev in pg.event.get():
            if ev.type == pg.JOYBUTTONDOWN and ev.instance_id == self._instance:
                self._pressed.add(ev.button)
            elif ev.type == pg.JOYDEVICEREMOVED and ev.instance_id == self._instance:
                self.unplugged = True
                self._pressed.clear()
            elif ev.type == pg.JOYDEVICEADDED and self.unplugged:
                candidate = pg.joystick.Joystick(ev.device_index)
                if candidate.get_guid() == self._guid:
                    try:
                        self._open(ev.device_index)
                    except InputError:
                        continue
                    self.unplugged = False
                    self.index = ev.device_index

    def poll(self, now_s: float) -> OperatorInput:
        """The stick's references and buttons now (``now_s`` unused: SDL keeps the state)."""
        self._drain_events()
        if self.unplugged:
            return OperatorInput(source=SOURCE)
        js, m = self._js, self.mapping
        pressed, self._pressed = self._pressed, set()
        b = m.buttons
        return OperatorInput(
            speed_mps=m.speed.value(js.get_axis(m.speed.axis)),
            lateral_deg=m.lateral.value(js.get_axis(m.lateral.axis)),
            enable=bool(js.get_button(b["enable"])),
            arm=b["arm"] in pressed,
            disarm=b["disarm"] in pressed,
            estop=b["estop"] in pressed,
            source=SOURCE,
        )

    def describe(self) -> str:
        """The device, the mapping and which buttons do what."""
        b = self.mapping.buttons
        state = " - UNPLUGGED, reading neutral" if self.unplugged else ""
        return (
            f"joystick {self.index} '{self._js.get_name()}' with mapping '{self.mapping.name}': "
            f"hold button {b['enable']} to drive, {b['arm']} arms, {b['disarm']} disarms, "
            f"{b['estop']} is the e-stop{state}"
        )

    def close(self) -> None:
        """Close the device (SDL's subsystems stay up for others)."""
        self._js.quit()
