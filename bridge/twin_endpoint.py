"""The ``twin`` endpoint: the twin process (``spherebench twin``) over Zenoh.

The ground station's bytes go out on ``spherebench/<rover>/twin/up``; the rover's come back
on ``.../twin/down``; the twin is alive while its liveliness token ``.../twin/alive`` is (the
token goes when the twin's session closes, at once when the process exits, within the Zenoh
lease when its host stops answering). ``<rover>`` is the endpoint string's ROVER
(``twin:ROVER``), else the bridge's own rover name.

The NRF24 link model sits on the twin's side (the twin is "behind the radio"): what crosses
these keys is the ground radio's byte stream, so frames coming down may be cut anywhere.
"""

from __future__ import annotations

import threading
from typing import Any

from bridge.endpoint import Endpoint, EndpointContext, EndpointError, EndpointSpec
from bus.session import Keys, undeclare_all


class TwinEndpoint(Endpoint):
    """The twin over its twin/* keys (see the module docstring)."""

    calls_wakeup = True

    def __init__(self, spec: EndpointSpec, context: EndpointContext) -> None:
        super().__init__(spec, context)
        self.keys = Keys(spec.args.get("rover") or context.rover)
        self._lock = threading.Lock()
        self._down = bytearray()
        self._alive = False
        self._tokens: set[str] = set()
        self._entities: list[Any] = []
        self._pub: Any = None
        self.bytes_up = 0
        self.bytes_down = 0
        self.dropped_up = 0
        self.peer_changes = 0

    def open(self) -> None:
        """Declare the publisher, the subscriber and the liveliness watch on the bridge's
        session; the twin need not be up yet."""
        session = self.context.session
        if session is None:
            raise EndpointError("the twin endpoint needs the bridge's Zenoh session")
        import zenoh

        k = self.keys
        try:
            self._pub = session.declare_publisher(
                k.twin_up, congestion_control=zenoh.CongestionControl.BLOCK
            )
            self._entities.append(self._pub)
            self._entities.append(session.declare_subscriber(k.twin_down, self._on_down))
            watch = session.liveliness().declare_subscriber(
                k.twin_alive, self._on_liveliness, history=True
            )
            self._entities.append(watch)
        except zenoh.ZError as exc:
            self.close()
            raise EndpointError(f"twin endpoint {k.rover}: {exc}") from None

    def _on_down(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        with self._lock:
            self._down += data
        self.context.wakeup()

    def _on_liveliness(self, sample: Any) -> None:
        import zenoh

        key = str(sample.key_expr)
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._tokens.add(key)
            else:
                self._tokens.discard(key)
            alive = bool(self._tokens)
            if alive != self._alive:
                self._alive = alive
                self.peer_changes += 1
        self.context.wakeup()

    def send(self, data: bytes) -> None:
        """Publish ``data`` on twin/up; dropped (and counted) while no twin is alive."""
        if not data:
            return
        if not self._alive or self._pub is None:
            self.dropped_up += len(data)
            return
        self._pub.put(data)
        self.bytes_up += len(data)

    def poll(self) -> bytes:
        """The twin/down bytes received since the last poll."""
        with self._lock:
            if not self._down:
                return b""
            data = bytes(self._down)
            self._down.clear()
        self.bytes_down += len(data)
        return data

    def alive(self) -> bool:
        """Whether a twin holds ``spherebench/<rover>/twin/alive``."""
        return self._alive

    def status(self) -> dict[str, Any]:
        """Kind, twin rover name, peer alive, bytes each way, bytes dropped with no twin."""
        return {
            "kind": "twin",
            "rover": self.keys.rover,
            "alive": self._alive,
            "bytes_up": self.bytes_up,
            "bytes_down": self.bytes_down,
            "dropped_up_bytes": self.dropped_up,
        }

    def close(self) -> None:
        """Undeclare everything this endpoint declared (idempotent)."""
        entities, self._entities = self._entities, []
        undeclare_all(reversed(entities))
        self._pub = None
        with self._lock:
            self._alive = False
            self._tokens.clear()
