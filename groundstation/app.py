"""The ground station on Zenoh: the thin edge between the bridge's keys and
``groundstation.station.GroundStation``.

Keys of rover R (bus.session.Keys): frames out on ``gcs/tx`` (one sample per step's
frames), frames in on ``gcs/rx``; ``bridge/status`` tells it which endpoint the bridge routes
to (a switch becomes an event); ``twin/truth`` (only a twin sends it) lets it score its own
pendulum estimate. Zenoh delivers in its own threads; the callbacks only queue, and one loop
in the caller's thread does everything else every LOOP_PERIOD_S of wall time. On the way out
(Ctrl-C, a confirmed quit) ``stop_rover`` brings an armed rover to a controlled stop first.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from bus.session import Keys, undeclare_all
from bus.truth import parse_truth
from groundstation.station import GroundStation

LOOP_PERIOD_S = 0.01
"""Wall time between two passes of the loop (100 Hz: the 25 Hz MANUAL_CONTROL is scheduled
by the session on its own period; this only bounds its jitter)."""


STATUS_PERIOD_S = 1.0
"""Wall time between two status lines on the terminal."""
EXIT_STOP_S = 6.0
"""How long a quitting ground station waits for the rover to stop and disarm, s (braking from
2.5 m/s takes 1.5 s, then still_time_s at rest)."""


def status_line(station: GroundStation, now: float, endpoint: str | None = None) -> str:
    """The operator's one-line view, the same for keyboard, joystick and script: what is
    commanded ("cmd": speed, steering reference, dead-man), the session's link line (link,
    rover mode, loss, heartbeat age, a pending command, the e-stop latch), the bridge's
    endpoint, then what is measured ("meas": speed; the pendulum estimate) and the battery
    (SoC, remaining time). Commands and measurements are labelled apart: the steering
    reference is the joint's, the pendulum angles are the world's."""
    v, b, inp = station.vehicle, station.battery_estimate, station.last_input
    parts = []
    if inp is not None:
        parts.append(
            f"cmd {inp.speed_mps:+.2f} m/s steer {inp.lateral_deg:+.0f} deg "
            f"dead-man {'ON' if inp.enable else 'off'}"
        )
    if station.session is not None:
        parts.append(station.session.status_line(now))
    if endpoint is not None:
        parts.append(f"endpoint {endpoint}")
    meas = []
    if v.speed_mps is not None:
        meas.append(f"{v.speed_mps:+.2f} m/s")
    est = station.pendulum_now()
    if est is not None:
        meas.append(f"pendulum fwd {math.degrees(est[0]):+.1f} lat {math.degrees(est[1]):+.1f} deg")
    if meas:
        parts.append("meas " + " ".join(meas))
    if b is not None and math.isfinite(b.soc):
        left = f", {b.remaining_s / 60.0:.0f} min" if math.isfinite(b.remaining_s) else ""
        parts.append(f"SoC {100 * b.soc:.0f} %{left}")
    return " | ".join(parts)


class ZenohGroundStation:
    """``station`` on the keys of ``rover`` over an open Zenoh ``session``."""

    def __init__(
        self,
        session: Any,
        rover: str,
        station: GroundStation,
        clock: Callable[[], float] = time.monotonic,
        show: Callable[[str], None] | None = None,
    ) -> None:
        """Declares the subscribers and the publisher now; ``close()`` undeclares them.
        ``show(line)`` gets the status line (link, rover mode, speed, battery) every
        STATUS_PERIOD_S."""
        import zenoh

        self.keys = Keys(rover)
        self.station = station
        self.clock = clock
        self._rx: queue.SimpleQueue[tuple[float, bytes]] = queue.SimpleQueue()
        self._status: queue.SimpleQueue[dict] = queue.SimpleQueue()
        self._truth: queue.SimpleQueue[dict[str, float]] = queue.SimpleQueue()
        self._pub = session.declare_publisher(
            self.keys.gcs_tx, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._entities: list[Any] = [
            self._pub,
            session.declare_subscriber(self.keys.gcs_rx, self._on_rx),
            session.declare_subscriber(self.keys.status, self._on_status),
            session.declare_subscriber(self.keys.twin_truth, self._on_truth),
        ]
        self.endpoint: str | None = None
        self.peer_alive: bool | None = None
        self.bridge_seen = False
        self.bytes_up = 0
        self.show = show
        self._next_show = 0.0

    def _on_rx(self, sample: Any) -> None:
        self._rx.put((self.clock(), sample.payload.to_bytes()))

    def _on_status(self, sample: Any) -> None:
        try:
            self._status.put(json.loads(sample.payload.to_string()))
        except ValueError:
            pass  # not a bridge status: ignored

    def _on_truth(self, sample: Any) -> None:
        t = parse_truth(sample.payload.to_bytes())
        if t is not None:
            self._truth.put(t)

    def step(self) -> None:
        """One pass: everything received since the last pass, then the input and the session,
        and what they send."""
        st = self.station
        while True:
            try:
                t_rx, data = self._rx.get_nowait()
            except queue.Empty:
                break
            st.on_downlink(data, t_rx)
        while True:
            try:
                st.on_truth(self._truth.get_nowait())
            except queue.Empty:
                break
        while True:
            try:
                self._bridge_status(self._status.get_nowait())
            except queue.Empty:
                break
        now = self.clock()
        out = st.step(now)
        if out:
            self._pub.put(out)
            self.bytes_up += len(out)
        log = st.parts.log
        if log is not None:
            st.guard("log", log.maybe_flush, st.parts.wall_us(now))
        if self.show is not None and now >= self._next_show:
            self._next_show = now + STATUS_PERIOD_S
            self.show(status_line(st, now, self.endpoint))

    def _bridge_status(self, status: dict) -> None:
        now = self.clock()
        ep, alive = status.get("endpoint"), status.get("peer_alive")
        if not self.bridge_seen:
            self.bridge_seen = True
            self.station.event(now, "info", f"bridge up, routing to {ep}")
        elif ep != self.endpoint:
            self.station.event(now, "warn", f"endpoint switched: {self.endpoint} -> {ep}")
        if alive != self.peer_alive and self.peer_alive is not None:
            state = "answering" if alive else "silent"
            self.station.event(now, "info" if alive else "warn", f"{ep} is {state}")
        self.endpoint, self.peer_alive = ep, alive

    def run(
        self,
        stop: threading.Event,
        duration_s: float | None = None,
        until: Callable[[float], bool] | None = None,
    ) -> None:
        """Loop until ``stop`` is set, ``duration_s`` of wall time passed, or ``until(now)``
        says so (a finished script)."""
        start = self.clock()
        next_t = start
        while not stop.is_set():
            self.step()
            now = self.clock()
            if duration_s is not None and now - start >= duration_s:
                break
            if until is not None and until(now):
                break
            if self.station.quit_requested:
                break
            next_t += LOOP_PERIOD_S
            if next_t < now:
                next_t = now  # behind: no burst of catch-up passes
            stop.wait(max(0.0, next_t - now))

    def stop_rover(self, timeout_s: float = EXIT_STOP_S) -> str:
        """Before the ground station exits: bring an armed rover to a controlled stop and wait
        (up to ``timeout_s`` of wall time) for it to disarm; one line saying how it ended. The
        operator's input is let go first (neutral, dead-man released)."""
        st, s = self.station, self.station.session
        if s is None or not s.rover_armed:
            return "rover not armed: nothing to stop"
        if s.link_state == "lost":
            return "link down: the rover's own failsafe stops it (0.5 s after its last command)"
        st.parts.input = None
        s.request_stop(self.clock(), "quitting")
        end = self.clock() + timeout_s
        while self.clock() < end:
            self.step()
            if s.rover_armed is False:
                return "rover stopped and disarmed"
            time.sleep(LOOP_PERIOD_S)
        if s.rover_mode == "failsafe":
            return (
                "rover stopped but still armed, holding in failsafe (a slope: with its motors "
                "off it would roll); kill it (K) or re-arm"
            )
        return f"rover did not disarm within {timeout_s:g} s (mode {s.rover_mode})"

    def close(self) -> None:
        """Undeclare the keys (the Zenoh session stays open)."""
        entities, self._entities = self._entities, []
        undeclare_all(entities)
