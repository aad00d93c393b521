"""The twin's side of the radio over Zenoh: a ``GroundLink`` (sim.sil) whose far end is the
bridge.

What the bridge publishes on ``spherebench/<rover>/twin/up`` is queued (thread-safe, from the
Zenoh callback) and handed to the rover at its next ``to_rover``; what the rover sends is
published on ``.../twin/down``. While it is open, the link holds the liveliness token
``.../twin/alive`` that tells the bridge a twin is there. Wrap it in sim.air_link.AirLink to
put the twin behind the modelled NRF24 link (spherebench.commands.twin does).

A thin adapter: Zenoh only, no simulation. ``now`` (simulated seconds) is passed through to
nobody: bytes arrive when Zenoh delivers them, and the live runner paces simulated time to
the wall clock.
"""

from __future__ import annotations

import threading
from typing import Any

from bus.session import Keys, undeclare_all
from bus.truth import truth_json

MAX_QUEUED_BYTES = 64 * 1024
"""Bytes from the bridge held for the rover at most; beyond it the oldest are dropped (a
stalled twin must not grow without bound). The rover's radio reads far less per tick."""


class ZenohGroundLink:
    """A GroundLink over the twin/* keys of ``rover`` on an open Zenoh ``session``."""

    def __init__(self, session: Any, rover: str) -> None:
        import zenoh

        self.keys = Keys(rover)
        self._lock = threading.Lock()
        self._up = bytearray()
        self.bytes_up = 0
        self.bytes_down = 0
        self.samples_up = 0
        self.dropped_up = 0
        self._pub = session.declare_publisher(
            self.keys.twin_down, congestion_control=zenoh.CongestionControl.DROP
        )
        self._sub = session.declare_subscriber(self.keys.twin_up, self._on_up)
        self._truth_pub = session.declare_publisher(
            self.keys.twin_truth, congestion_control=zenoh.CongestionControl.DROP
        )
        self._token = session.liveliness().declare_token(self.keys.twin_alive)
        self._closed = False

    def publish_truth(self, twin: Any) -> None:
        """Publish the twin's ground truth now on twin/truth (``twin``: sim.twin.Twin)."""
        if not self._closed:
            self._truth_pub.put(truth_json(twin.truth()), encoding="application/json")

    def _on_up(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        with self._lock:
            self._up += data
            self.samples_up += 1
            excess = len(self._up) - MAX_QUEUED_BYTES
            if excess > 0:
                del self._up[:excess]
                self.dropped_up += excess

    def to_rover(self, now: float) -> bytes:
        """The bytes the bridge sent since the last call (``now``, s, unused)."""
        with self._lock:
            if not self._up:
                return b""
            data = bytes(self._up)
            self._up.clear()
        self.bytes_up += len(data)
        return data

    def from_rover(self, data: bytes, now: float) -> None:
        """Publish the rover's bytes (sent at ``now``, s) on twin/down."""
        if data and not self._closed:
            self._pub.put(data)
            self.bytes_down += len(data)

    def summary(self) -> dict:
        """Bytes each way, samples received, bytes dropped for a full queue."""
        return {
            "zenoh": {
                "rover": self.keys.rover,
                "bytes_up": self.bytes_up,
                "bytes_down": self.bytes_down,
                "samples_up": self.samples_up,
                "dropped_up_bytes": self.dropped_up,
            }
        }

    def close(self) -> None:
        """Drop the liveliness token first (the bridge sees the twin go), then the rest."""
        if self._closed:
            return
        self._closed = True
        undeclare_all((self._token, self._sub, self._pub, self._truth_pub))
