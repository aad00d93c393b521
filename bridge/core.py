"""The bridge: routes MAVLink frames between the ground station's Zenoh keys and an endpoint.

    spherebench/<rover>/gcs/tx  ─► whole-frame filter ─► endpoint.send   (ground -> rover)
    spherebench/<rover>/gcs/rx  ◄─ frame filter      ◄─ endpoint.poll   (rover -> ground)

Only frames the protocol.codec parser accepts are forwarded, either way; garbage is counted
and dropped (bridge.frames). The bridge publishes its status (JSON) on ``bridge/status`` once
a second and at once when the endpoint or the peer's liveliness changes, holds the
liveliness token ``bridge/alive`` while it runs (so a ground station sees a dead bridge), and
serves the queryable ``bridge/endpoint``: a get without payload replies with the status, a get
whose payload is an endpoint string (bridge.endpoint) switches to that endpoint live and
replies with the new status, or with a one-line error (a Zenoh reply error) and no switch.

Threads: Zenoh callbacks only queue (a gcs/tx sample, a query) and wake the router thread,
which alone touches the endpoint. The router thread reads the monotonic clock for the 1 Hz
status and the wall clock for the status's timestamps: the bridge is an I/O edge.

Status fields: ``rover``; ``endpoint`` (canonical string) and ``kind``; ``peer_alive``;
``up`` / ``down``: FrameCounts (bytes_in, frames, frame_bytes, garbage_bytes,
garbage_samples, bad_crc, unknown_msgid) since the bridge started, up = gcs/tx -> endpoint,
down = endpoint -> gcs/rx; ``endpoint_status``: the endpoint's own dict; ``switches``;
``errors`` (endpoint calls that raised) and ``last_error``; times in Unix seconds: ``since``
(bridge start), ``endpoint_since`` (endpoint selected), ``peer_since`` (liveliness last
changed), ``time`` (this status); ``seq`` counts statuses published.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from bridge.endpoint import (
    Endpoint,
    EndpointContext,
    EndpointError,
    make_endpoint,
    parse_endpoint,
)
from bridge.frames import FrameFilter
from bus.session import PREFIX, Keys, undeclare_all

STATUS_PERIOD_S = 1.0
"""Seconds between status publications when nothing changes."""
POLL_PERIOD_S = 0.002
"""Seconds between polls of an endpoint that does not call wakeup()."""
IDLE_PERIOD_S = 0.05
"""Seconds between polls of an endpoint that calls wakeup() (a safety net only)."""
QUERY_TIMEOUT_S = 5.0


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


class Bridge:
    """One rover's bridge on an open Zenoh ``session`` (owned by the caller)."""

    def __init__(
        self,
        session: Any,
        rover: str,
        endpoint: str,
        status_period_s: float = STATUS_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        """``endpoint``: an endpoint string (bridge.endpoint.ACCEPTED_FORMS), checked now
        (ValueError); it is opened by start()."""
        self.session = session
        self.keys = Keys(rover)
        self.status_period_s = status_period_s
        self._clock = clock
        self._wall = wall_clock
        self._first_spec = parse_endpoint(endpoint)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._tx: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._queries: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._context = EndpointContext(rover=rover, session=session, wakeup=self._wake.set)
        self._endpoint: Endpoint | None = None
        self._entities: list[Any] = []
        self._thread: threading.Thread | None = None
        self.up = FrameFilter(whole=True)
        self.down = FrameFilter(whole=False)
        self.switches = 0
        self.errors = 0
        self.last_error = ""
        self.seq = 0
        self.since = self.endpoint_since = self.peer_since = self._wall()
        self._peer_alive = False
        self._next_status = 0.0

    # --- life cycle ---------------------------------------------------------------------

    @property
    def endpoint(self) -> Endpoint:
        """The endpoint in use (after start())."""
        if self._endpoint is None:
            raise RuntimeError("the bridge is not started")
        return self._endpoint

    def start(self) -> None:
        """Open the endpoint (EndpointError, one line, when it cannot), declare the keys and
        start routing in a thread."""
        if self._thread is not None:
            raise RuntimeError("the bridge is started already")
        ep = make_endpoint(self._first_spec, self._context)
        try:
            ep.open()
        except Exception:
            ep.close()
            raise
        self._endpoint = ep
        import zenoh

        s, k = self.session, self.keys
        try:
            self._rx_pub = s.declare_publisher(
                k.gcs_rx, congestion_control=zenoh.CongestionControl.DROP
            )
            self._status_pub = s.declare_publisher(k.status)
            self._entities += [self._rx_pub, self._status_pub]
            self._entities.append(s.declare_subscriber(k.gcs_tx, self._on_tx))
            self._entities.append(s.declare_queryable(k.endpoint, self._on_query))
            self._entities.append(s.liveliness().declare_token(f"{PREFIX}/{k.rover}/bridge/alive"))
        except zenoh.ZError as exc:
            self._undeclare()
            ep.close()
            raise EndpointError(f"bridge {k.rover}: cannot declare its keys: {exc}") from None
        self._peer_alive = ep.alive()
        self._thread = threading.Thread(target=self._run, name=f"bridge-{k.rover}", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop routing, close the endpoint and undeclare the keys (idempotent). The session
        stays open."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._undeclare()
        if self._endpoint is not None:
            self._endpoint.close()
        while True:  # finalize queries that arrived too late, so no querier hangs
            try:
                q = self._queries.get_nowait()
            except queue.Empty:
                break
            self._reply_error(q, "the bridge is stopping")

    def _undeclare(self) -> None:
        entities, self._entities = self._entities, []
        undeclare_all(reversed(entities))

    # --- Zenoh callbacks (Zenoh's threads): queue and wake ------------------------------

    def _on_tx(self, sample: Any) -> None:
        self._tx.put(sample.payload.to_bytes())
        self._wake.set()

    def _on_query(self, query: Any) -> None:
        self._queries.put(query)
        self._wake.set()

    # --- the router thread --------------------------------------------------------------

    def _run(self) -> None:
        self._publish_status()
        while not self._stop.is_set():
            ep = self.endpoint
            period = IDLE_PERIOD_S if ep.calls_wakeup else POLL_PERIOD_S
            self._wake.wait(max(0.0, min(period, self._next_status - self._clock())))
            self._wake.clear()
            if self._stop.is_set():
                break
            self.step()

    def step(self) -> None:
        """One pass of the router: queries, ground -> rover, rover -> ground, liveliness,
        the periodic status. Runs in the router thread."""
        changed = False
        while True:
            try:
                q = self._queries.get_nowait()
            except queue.Empty:
                break
            changed |= self._answer(q)
        ep = self.endpoint
        while True:
            try:
                data = self._tx.get_nowait()
            except queue.Empty:
                break
            frames, _ = self.up.feed(data)
            if frames:
                self._guard(ep.send, frames)
        data = self._guard(ep.poll)
        if data:
            frames, _ = self.down.feed(data)
            if frames:
                self._rx_pub.put(frames)
        alive = bool(self._guard(ep.alive))
        if alive != self._peer_alive:
            self._peer_alive = alive
            self.peer_since = self._wall()
            changed = True
        if changed or self._clock() >= self._next_status:
            self._publish_status()

    def _guard(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Call an endpoint method; an exception is counted and reported, never fatal."""
        try:
            return fn(*args)
        except Exception as exc:  # a device may fail in any way
            self.errors += 1
            self.last_error = f"{self.endpoint.text}: {type(exc).__name__}: {_one_line(exc)}"
            return None

    def status(self) -> dict[str, Any]:
        """The status (see the module docstring). Router thread only."""
        ep = self.endpoint
        ep_status = self._guard(ep.status) or {}
        return {
            "rover": self.keys.rover,
            "endpoint": ep.text,
            "kind": ep.spec.kind,
            "peer_alive": self._peer_alive,
            "up": self.up.counts.as_dict(),
            "down": self.down.counts.as_dict(),
            "endpoint_status": ep_status,
            "switches": self.switches,
            "errors": self.errors,
            "last_error": self.last_error,
            "since": self.since,
            "endpoint_since": self.endpoint_since,
            "peer_since": self.peer_since,
            "time": self._wall(),
            "seq": self.seq,
        }

    def _publish_status(self) -> None:
        self._next_status = self._clock() + self.status_period_s
        self._status_pub.put(json.dumps(self.status()), encoding="application/json")
        self.seq += 1

    # --- the endpoint queryable ---------------------------------------------------------

    def _answer(self, query: Any) -> bool:
        """Reply to one get on bridge/endpoint; True when the endpoint changed."""
        payload = query.payload
        text = payload.to_string().strip() if payload is not None else ""
        if not text:
            self._reply(query, self.status())
            return False
        try:
            self.switch(text)
        except (ValueError, EndpointError) as exc:
            self._reply_error(query, _one_line(exc))
            return False
        except Exception as exc:  # an endpoint may fail to open in any way
            self._reply_error(query, f"{text}: {type(exc).__name__}: {_one_line(exc)}")
            return False
        self._reply(query, self.status())
        return True

    def _reply(self, query: Any, status: dict[str, Any]) -> None:
        try:
            query.reply(self.keys.endpoint, json.dumps(status), encoding="application/json")
        except Exception:  # the querier may have gone
            pass
        finally:
            query.drop()

    @staticmethod
    def _reply_error(query: Any, message: str) -> None:
        try:
            query.reply_err(message, encoding="text/plain")
        except Exception:  # the querier may have gone
            pass
        finally:
            query.drop()

    def switch(self, text: str) -> None:
        """Route to the endpoint ``text`` from now on. Router thread only (remote callers use
        the queryable). The new endpoint is opened before the old one is closed, so a failed
        switch changes nothing, unless it is the same endpoint again (a reopen: a device
        cannot be held twice). Raises ValueError or EndpointError (one line)."""
        spec = parse_endpoint(text)
        new = make_endpoint(spec, self._context)
        old = self.endpoint
        if spec.text == old.text:
            old.close()
        try:
            new.open()
        except Exception:
            new.close()
            if spec.text == old.text:
                old.open()  # put back what was there; its own failure is the caller's news
            raise
        if spec.text != old.text:
            self._guard(old.close)
        self._endpoint = new
        self.down.reset()
        self.switches += 1
        self.endpoint_since = self._wall()
        self._peer_alive = bool(self._guard(new.alive))
        self.peer_since = self.endpoint_since
