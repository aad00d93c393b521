"""A ground-station-side test client over real Zenoh: publishes MAVLink frames (protocol.codec)
on gcs/tx, parses gcs/rx, watches bridge/status and queries bridge/endpoint."""

from __future__ import annotations

import json
import threading
import time
from collections import Counter

from bus.session import Keys, ZenohOptions, open_session
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, ROVER_SYSTEM_ID, MavCodec, dialect


def ep(port: int) -> str:
    """The loopback Zenoh endpoint of ``port``."""
    return f"tcp/127.0.0.1:{port}"


def peer(listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()):
    """An open Zenoh peer session on loopback, multicast scouting off."""
    return open_session(ZenohOptions(listen=listen, connect=connect))


def wait_for(pred, timeout_s: float, period_s: float = 0.01):
    """Poll ``pred`` until it returns something truthy (returned) or ``timeout_s`` passes
    (None)."""
    end = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v or None
        time.sleep(period_s)


class Gcs:
    """The ground station side of rover ``rover``'s keys on ``session``."""

    def __init__(self, session, rover: str) -> None:
        self.session = session
        self.keys = Keys(rover)
        self.codec = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.enc = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.lock = threading.Lock()
        self.rx: list[tuple[float, object]] = []
        self.statuses: list[tuple[float, dict]] = []
        self._subs = [
            session.declare_subscriber(self.keys.gcs_rx, self._on_rx),
            session.declare_subscriber(self.keys.status, self._on_status),
        ]
        self.pub = session.declare_publisher(self.keys.gcs_tx)

    def _on_rx(self, sample) -> None:
        t = time.monotonic()
        with self.lock:
            for m in self.codec.feed(sample.payload.to_bytes()):
                self.rx.append((t, m))

    def _on_status(self, sample) -> None:
        with self.lock:
            self.statuses.append((time.monotonic(), json.loads(sample.payload.to_string())))

    def close(self) -> None:
        for s in (*self._subs, self.pub):
            s.undeclare()

    # --- sending ---

    def send(self, *msgs) -> bytes:
        """Encode ``msgs`` into one sample on gcs/tx; returns the bytes sent."""
        data = b"".join(self.enc.encode(m) for m in msgs)
        self.pub.put(data)
        return data

    def heartbeat(self):
        return dialect.MAVLink_heartbeat_message(
            dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )

    @staticmethod
    def arm_msg(arm: bool = True):
        return dialect.MAVLink_command_long_message(
            ROVER_SYSTEM_ID, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1 if arm else 0,
            0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def arm(self, timeout_s: float = 8.0) -> float | None:
        """Send HEARTBEAT + arm every 50 ms until a COMMAND_ACK ACCEPTED for it comes back;
        the wall seconds it took, or None."""
        t0 = time.monotonic()
        n0 = len(self.rx)
        while time.monotonic() - t0 < timeout_s:
            self.send(self.heartbeat(), self.arm_msg())
            time.sleep(0.05)
            if self.acks(since_index=n0, accepted=True):
                return time.monotonic() - t0
        return None

    # --- reading ---

    def acks(self, since_index: int = 0, accepted: bool | None = None) -> list:
        with self.lock:
            msgs = [m for _, m in self.rx[since_index:] if m.get_type() == "COMMAND_ACK"]
        if accepted is not None:
            msgs = [m for m in msgs if (m.result == dialect.MAV_RESULT_ACCEPTED) == accepted]
        return msgs

    def counts(self, since_s: float = 0.0) -> Counter:
        """Frames received by type since monotonic time ``since_s``."""
        with self.lock:
            return Counter(m.get_type() for t, m in self.rx if t >= since_s)

    def wait_status(self, pred, timeout_s: float, after_s: float = 0.0):
        """The first (time, status) received after ``after_s`` (monotonic) for which
        ``pred(status)`` holds, waiting up to ``timeout_s``; None if none."""

        def find():
            with self.lock:
                for t, s in self.statuses:
                    if t >= after_s and pred(s):
                        return (t, s)
            return None

        return wait_for(find, timeout_s)

    def query(self, payload: str | None = None, timeout_s: float = 5.0) -> tuple[str, object]:
        """A get on bridge/endpoint: ("ok", status dict), ("err", message), or ("none", {})
        when no bridge answered (not connected yet)."""
        kw = {} if payload is None else {"payload": payload}
        replies = list(self.session.get(self.keys.endpoint, timeout=timeout_s, **kw))
        if not replies:
            return "none", {}
        assert len(replies) == 1, f"expected one reply, got {len(replies)}"
        r = replies[0]
        if r.ok is not None:
            return "ok", json.loads(r.ok.payload.to_string())
        return "err", r.err.payload.to_string()
