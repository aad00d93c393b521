"""The live runner: the closed-loop twin paced to the wall clock.

Runs the twin tick by tick exactly as the lockstep runner does (sim.runner), with the C
firmware in the loop (sim.sil) and whatever ``GroundLink`` the caller gives as the far side of
the rover's radio, put behind the modelled NRF24 link when the scenario's ``[radio] model`` is
"nrf24". Between ticks it sleeps so that simulated time follows wall time x ``rate``; when the
twin cannot keep up it runs flat out and, more than MAX_LAG_S behind, gives up the lost time
rather than racing to catch it up. It returns cleanly when the stop event is set.

This module is pacing only: no I/O of its own, and the only place besides the benchmarks that
reads the wall clock (the ``clock`` argument, monotonic seconds).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.air_link import AirLink, link_from
from sim.scenario import Scenario, ScenarioError
from sim.sil import ClosedLoopPilot, GroundLink, closed_loop_twin
from sim.twin import SimulationError, Twin

MIN_SLEEP_S = 0.001
"""Wall seconds ahead of the pace before the runner sleeps (shorter sleeps cost more than they
are worth); ticks run back to back until then."""
MAX_LAG_S = 0.25
"""Wall seconds behind the pace beyond which the runner stops trying to catch up and restarts
the pace from now (counted as a resync)."""


class Pacer:
    """Maps simulated time to the wall-clock time it is due at: sim time ``t`` (s) is due at
    ``wall0 + (t - sim0) / rate``. ``clock`` is monotonic wall seconds."""

    def __init__(self, rate: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a finite number > 0 (x real time), got {rate}")
        self.rate = rate
        self.clock = clock
        self.sim0 = 0.0
        self.wall0 = clock()
        self.max_lag_s = 0.0
        self.resyncs = 0

    def delay(self, sim_now: float) -> float:
        """Wall seconds to wait before simulating past ``sim_now`` (s); 0 when behind."""
        wall = self.clock()
        ahead = self.wall0 + (sim_now - self.sim0) / self.rate - wall
        if ahead >= 0.0:
            return ahead
        lag = -ahead
        self.max_lag_s = max(self.max_lag_s, lag)
        if lag > MAX_LAG_S:
            self.sim0, self.wall0 = sim_now, wall
            self.resyncs += 1
        return 0.0


@dataclass(frozen=True)
class LiveResult:
    """What a live run did: simulated and wall seconds, the pacing, and the link's summary."""

    summary: dict


def radio_wrapped(scenario: Scenario, pilot: ClosedLoopPilot, ground: GroundLink) -> GroundLink:
    """``ground`` behind the scenario's modelled NRF24 link (seeded as the lockstep runner
    seeds it), or as is for ``[radio] model = "ideal"``."""
    if scenario.radio.model != "nrf24":
        return ground
    seed = int(np.random.SeedSequence(scenario.seed).generate_state(1)[0])
    return AirLink(ground, link_from(scenario.radio, seed), pilot.core.system_id)


def run_live(
    scenario: Scenario,
    ground: GroundLink,
    stop: threading.Event,
    rate: float = 1.0,
    duration_s: float | None = None,
    clock: Callable[[], float] = time.monotonic,
    on_start: Callable[[], None] | None = None,
    observe: Callable[[Twin], None] | None = None,
    observe_period_s: float = 0.04,
) -> LiveResult:
    """Fly the closed-loop twin of ``scenario`` with ``ground`` on the far side of its radio,
    paced at ``rate`` x real time, until ``stop`` is set or ``duration_s`` simulated seconds
    have run (None: no end). The ground link drives the rover; the scenario gives the ground,
    the physics, the firmware and the radio (its reference table is only checked). ``on_start``
    is called once the twin is built, just before the first tick; ``observe(twin)`` every
    ``observe_period_s`` simulated seconds (the twin's ground-truth channel)."""
    if scenario.drive.mode != "closed-loop":
        raise ScenarioError(
            f'{scenario.name or "scenario"}: the live twin needs [drive] mode = "closed-loop" '
            f"(the firmware flies it), got {scenario.drive.mode!r}"
        )
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise ScenarioError(f"duration must be > 0 s, got {duration_s}")
    Pacer(rate, clock)  # refuses a bad rate before the model is built
    twin = closed_loop_twin(scenario)
    pilot = ClosedLoopPilot(scenario, twin, ground)
    pilot.ground = radio_wrapped(scenario, pilot, ground)
    per_second = max(1, round(1.0 / twin.tick_s))
    per_observe = max(1, round(observe_period_s / twin.tick_s))
    end = math.inf if duration_s is None else duration_s - 0.5 * twin.tick_s
    if on_start is not None:
        on_start()
    pacer = Pacer(rate, clock)
    wall0 = pacer.wall0
    i = 0
    while not stop.is_set() and twin.now < end:
        twin.tick(pilot.setpoint_for_tick(twin))
        i += 1
        if observe is not None and i % per_observe == 0:
            observe(twin)
        if i % per_second == 0 and not np.isfinite(twin.data.qpos).all():
            raise SimulationError(f"physics diverged at t = {twin.now:.3f} s (non-finite state)")
        wait = pacer.delay(twin.now)
        if wait >= MIN_SLEEP_S:
            stop.wait(wait)
    wall = clock() - wall0
    return LiveResult(
        {
            "scenario": scenario.name,
            "rate": rate,
            "sim_seconds": twin.now,
            "wall_seconds": wall,
            "realtime_factor": twin.now / wall if wall > 0 else math.inf,
            "max_lag_s": pacer.max_lag_s,
            "resyncs": pacer.resyncs,
            "stopped": stop.is_set(),
            "modes": [{"t": t, "mode": m} for t, m in pilot.mode_changes],
            "link": pilot.link_summary(),
        }
    )
