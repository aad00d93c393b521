"""SDL's virtual joystick (SDL_JoystickAttachVirtual, SDL >= 2.0.14) through ctypes, in the very
libSDL2 instance pygame loaded, so a device attached here is a real SDL device to pygame: it
shows in ``pygame.joystick.get_count()``, opens as ``pygame.joystick.Joystick`` and its axes
and buttons arrive through SDL's own joystick update and event path.

The library is found among the objects mapped into this process (``/proc/self/maps``, Linux)
after pygame is imported, and opened with RTLD_NOLOAD, which fails rather than load a second
copy.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

from groundstation.input.joystick import init_sdl_headless

SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1
AXIS_MAX = 32767
AXIS_MIN = -32768


class SdlError(RuntimeError):
    """The bundled SDL library cannot be found or refused a call."""


def _mapped_sdl_path() -> str:
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError as exc:
        raise SdlError(f"cannot read /proc/self/maps ({exc.strerror}): Linux only") from None
    for line in maps.splitlines():
        path = line.split(maxsplit=5)[-1] if line.count(" ") >= 5 else ""
        name = os.path.basename(path)
        if name.startswith("libSDL2-2") or name.startswith("libSDL2.so"):
            return path
    raise SdlError("pygame is imported but no libSDL2 is mapped into this process")


_lib: ctypes.CDLL | None = None


def bundled_sdl() -> ctypes.CDLL:
    """pygame's own libSDL2 (initialising pygame's joystick subsystem headless first), with
    the virtual-joystick functions' signatures declared."""
    global _lib
    if _lib is not None:
        return _lib
    pygame = init_sdl_headless()
    path = _mapped_sdl_path()
    lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    version = (ctypes.c_uint8 * 3)()
    lib.SDL_GetVersion.argtypes = [ctypes.c_void_p]
    lib.SDL_GetVersion(version)
    if tuple(version) != tuple(pygame.get_sdl_version()):
        raise SdlError(f"{path} is SDL {tuple(version)}, pygame runs {pygame.get_sdl_version()}")
    lib.SDL_GetError.restype = ctypes.c_char_p
    lib.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int] * 4
    lib.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    lib.SDL_JoystickDetachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.restype = ctypes.c_void_p
    lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickClose.restype = None
    lib.SDL_JoystickInstanceID.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickInstanceID.restype = ctypes.c_int32
    lib.SDL_JoystickGetDeviceInstanceID.argtypes = [ctypes.c_int]
    lib.SDL_JoystickGetDeviceInstanceID.restype = ctypes.c_int32
    lib.SDL_NumJoysticks.restype = ctypes.c_int
    lib.SDL_JoystickUpdate.argtypes = []
    lib.SDL_JoystickUpdate.restype = None
    lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    lib.SDL_JoystickSetVirtualAxis.restype = ctypes.c_int
    lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    lib.SDL_JoystickSetVirtualButton.restype = ctypes.c_int
    _lib = lib
    return lib


def axis_counts(value: float) -> int:
    """A -1..1 axis value as SDL's int16 counts: round(value x 32767), clamped to
    -32768..32767 (pygame reads counts back as counts / 32768 for negative values' full
    range, so a round trip is exact to 1/32767)."""
    return max(AXIS_MIN, min(AXIS_MAX, round(value * AXIS_MAX)))


class VirtualJoystick:
    """A virtual SDL joystick with ``n_axes`` axes and ``n_buttons`` buttons, attached on
    construction and detached by close(). Set values take effect at SDL's next joystick
    update (pygame's event pump, e.g. JoystickInput.poll)."""

    def __init__(self, n_axes: int = 6, n_buttons: int = 11) -> None:
        lib = bundled_sdl()
        self._lib = lib
        index = lib.SDL_JoystickAttachVirtual(
            SDL_JOYSTICK_TYPE_GAMECONTROLLER, n_axes, n_buttons, 0
        )
        if index < 0:
            raise SdlError(f"SDL_JoystickAttachVirtual failed: {lib.SDL_GetError().decode()}")
        self.index = index
        """SDL device index (what JoystickInput(index=...) takes) at attach time."""
        self._handle = lib.SDL_JoystickOpen(index)
        if not self._handle:
            lib.SDL_JoystickDetachVirtual(index)
            raise SdlError(f"SDL_JoystickOpen({index}) failed: {lib.SDL_GetError().decode()}")
        self.instance_id = int(lib.SDL_JoystickInstanceID(self._handle))

    def set_axis(self, axis: int, value: float) -> int:
        """Set an axis to a -1..1 value; returns the int16 counts set."""
        counts = axis_counts(value)
        self.set_axis_counts(axis, counts)
        return counts

    def set_axis_counts(self, axis: int, counts: int) -> None:
        """Set an axis in SDL's raw int16 counts."""
        if self._lib.SDL_JoystickSetVirtualAxis(self._handle, axis, counts) != 0:
            raise SdlError(f"SDL_JoystickSetVirtualAxis: {self._lib.SDL_GetError().decode()}")

    def set_button(self, button: int, pressed: bool) -> None:
        """Press or release a button."""
        if self._lib.SDL_JoystickSetVirtualButton(self._handle, button, int(pressed)) != 0:
            raise SdlError(f"SDL_JoystickSetVirtualButton: {self._lib.SDL_GetError().decode()}")

    def close(self) -> None:
        """Close our handle and detach the device (SDL then reports it removed)."""
        if self._handle:
            self._lib.SDL_JoystickClose(self._handle)
            self._handle = None
            for k in range(self._lib.SDL_NumJoysticks()):
                if self._lib.SDL_JoystickGetDeviceInstanceID(k) == self.instance_id:
                    self._lib.SDL_JoystickDetachVirtual(k)
                    break
