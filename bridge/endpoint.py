"""What the bridge routes to: the ``Endpoint`` interface and the registry of endpoint kinds.

An endpoint is the rover side of the bridge. The ground station's bytes go in with ``send``;
the rover's bytes come out of ``poll``. The bridge (bridge.core) never knows which kind is
behind it; the user picks one with an endpoint string:

    twin[:ROVER]                 the twin process over Zenoh (bridge.twin_endpoint); ROVER
                                 defaults to the bridge's own rover name
    serial:PORT[@BAUD]           a USB radio gateway (bridge.serial_endpoint), BAUD 115200
    serial-raw:PORT[@BAUD]       the rover's own MAVLink serial port: a USB-serial cable, a
                                 telemetry radio that passes bytes (SiK), or the AVR firmware in
                                 simavr on a pty (bridge.raw_serial_endpoint), BAUD 115200
    replay:FILE.tlog[@SPEED]     a recorded mission (bridge.replay_endpoint), SPEED 1.0 x

Kinds are registered by name and imported only when used (python-can's interface registry is
the model): a kind whose module needs pyserial costs nothing to a bridge that runs the twin.

Threading: the core calls every method of one endpoint from one thread at a time. An endpoint
may receive in its own threads (a Zenoh callback, a serial reader); it then calls
``context.wakeup()`` so the core polls at once instead of at its next poll period.
"""

from __future__ import annotations

import importlib
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

DEFAULT_BAUD = 115_200
"""Serial gateway line rate when the endpoint string gives none, bit/s."""
DEFAULT_REPLAY_SPEED = 1.0
"""Replay pace when the endpoint string gives none, x recorded time."""

ACCEPTED_FORMS = (
    "twin[:ROVER], serial:PORT[@BAUD], serial-raw:PORT[@BAUD], replay:FILE.tlog[@SPEED]"
)
"""The endpoint strings parse_endpoint accepts, for error messages and --help."""

BACKENDS: dict[str, str] = {
    "twin": "bridge.twin_endpoint:TwinEndpoint",
    "serial": "bridge.serial_endpoint:SerialEndpoint",
    "serial-raw": "bridge.raw_serial_endpoint:RawSerialEndpoint",
    "replay": "bridge.replay_endpoint:ReplayEndpoint",
}
"""Endpoint kind -> "module:Class", imported on first use."""

_ROVER_RE = re.compile(r"^[A-Za-z0-9_-]+$")


class EndpointError(RuntimeError):
    """An endpoint that cannot be opened or used; the message is one line for the user."""


@dataclass(frozen=True)
class EndpointSpec:
    """A parsed endpoint string.

    ``args`` by kind: twin {"rover": str | None}; serial and serial-raw {"port": str, "baud":
    int (bit/s)}; replay {"path": str, "speed": float (x recorded time, > 0)}.
    """

    kind: str
    args: Mapping[str, Any] = field(default_factory=dict)

    @property
    def text(self) -> str:
        """The canonical endpoint string (defaults spelled out), as status reports it."""
        a = self.args
        if self.kind == "twin":
            return f"twin:{a['rover']}" if a.get("rover") else "twin"
        if self.kind in ("serial", "serial-raw"):
            return f"{self.kind}:{a['port']}@{a['baud']}"
        if self.kind == "replay":
            return f"replay:{a['path']}@{a['speed']:g}"
        return self.kind


@dataclass
class EndpointContext:
    """What the bridge hands an endpoint it makes.

    ``rover``: the bridge's rover name (the ``<rover>`` of its Zenoh keys). ``session``: the
    bridge's open Zenoh session (a ``zenoh.Session``), for endpoints that speak Zenoh; None when
    the bridge runs without one. ``wakeup``: call it, from any thread, when poll() has bytes.
    """

    rover: str
    session: Any = None
    wakeup: Callable[[], None] = lambda: None


class Endpoint(ABC):
    """The rover side of the bridge. The constructor only stores what it is given (no I/O, so
    making one never fails for want of a device); ``open`` acquires the device, ``close``
    releases it and may be called more than once, or after a failed ``open``."""

    calls_wakeup: ClassVar[bool] = False
    """True if the endpoint calls ``context.wakeup()`` whenever poll() has bytes or alive()
    changes: the core then polls on wake-ups (and every few tens of ms) instead of every few
    ms."""

    def __init__(self, spec: EndpointSpec, context: EndpointContext) -> None:
        self.spec = spec
        self.context = context

    @property
    def text(self) -> str:
        """The canonical endpoint string (EndpointSpec.text)."""
        return self.spec.text

    @abstractmethod
    def open(self) -> None:
        """Acquire the device; raises EndpointError (one line) when it cannot."""

    @abstractmethod
    def send(self, data: bytes) -> None:
        """Bytes from the ground station to the rover: whole MAVLink frames, in order. Never
        blocks for long; bytes a dead peer cannot take are dropped (and counted in status)."""

    @abstractmethod
    def poll(self) -> bytes:
        """Bytes from the rover received since the last poll (b"" if none); never blocks."""

    @abstractmethod
    def alive(self) -> bool:
        """Whether the peer behind the endpoint is there now (twin process up, gateway
        answering, replay not finished)."""

    def status(self) -> dict[str, Any]:
        """What the endpoint reports in the bridge's status beyond the bridge's own counters
        (JSON-serialisable). The default: its kind and whether the peer is alive."""
        return {"kind": self.spec.kind, "alive": self.alive()}

    @abstractmethod
    def close(self) -> None:
        """Release the device; idempotent."""


def parse_endpoint(text: str) -> EndpointSpec:
    """Parse an endpoint string (see ACCEPTED_FORMS); raises ValueError with one line that
    names the accepted forms."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"empty endpoint string; accepted: {ACCEPTED_FORMS}")
    text = text.strip()
    kind, sep, rest = text.partition(":")
    if kind not in BACKENDS:
        raise ValueError(f"unknown endpoint {text!r}; accepted: {ACCEPTED_FORMS}")
    if kind == "twin":
        if sep and not _ROVER_RE.match(rest):
            raise ValueError(
                f"bad twin endpoint {text!r}: ROVER must be letters, digits, '_' or '-'; "
                f"accepted: {ACCEPTED_FORMS}"
            )
        return EndpointSpec("twin", {"rover": rest or None})
    if not rest:
        raise ValueError(f"endpoint {text!r} needs an argument; accepted: {ACCEPTED_FORMS}")
    target, at, option = rest.rpartition("@") if "@" in rest else (rest, "", "")
    if not target:
        raise ValueError(f"endpoint {text!r} has no port or file; accepted: {ACCEPTED_FORMS}")
    if kind in ("serial", "serial-raw"):
        baud = DEFAULT_BAUD
        if at:
            if not option.isdigit() or int(option) <= 0:
                raise ValueError(
                    f"bad baud rate {option!r} in {text!r} (a positive integer, bit/s); "
                    f"accepted: {ACCEPTED_FORMS}"
                )
            baud = int(option)
        return EndpointSpec(kind, {"port": target, "baud": baud})
    speed = DEFAULT_REPLAY_SPEED
    if at:
        try:
            speed = float(option)
        except ValueError:
            speed = float("nan")
        if not speed > 0 or speed == float("inf"):
            raise ValueError(
                f"bad replay speed {option!r} in {text!r} (a number > 0, x recorded time); "
                f"accepted: {ACCEPTED_FORMS}"
            )
    return EndpointSpec("replay", {"path": target, "speed": speed})


def backend_class(kind: str) -> type[Endpoint]:
    """The Endpoint subclass registered for ``kind``, imported now; raises EndpointError when
    its module is not there (yet) or does not define it."""
    try:
        ref = BACKENDS[kind]
    except KeyError:
        raise EndpointError(f"unknown endpoint kind {kind!r}; accepted: {ACCEPTED_FORMS}") from None
    module_name, _, class_name = ref.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise EndpointError(
            f"endpoint kind {kind!r} is not available: cannot import {module_name} ({exc})"
        ) from None
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Endpoint)):
        raise EndpointError(f"{ref} is not an Endpoint subclass")
    return cls


def make_endpoint(text: str | EndpointSpec, context: EndpointContext) -> Endpoint:
    """The endpoint an endpoint string names, made but not opened. Raises ValueError for a bad
    string and EndpointError when its kind cannot be loaded."""
    spec = text if isinstance(text, EndpointSpec) else parse_endpoint(text)
    return backend_class(spec.kind)(spec, context)
