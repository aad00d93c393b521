"""sim.live: the closed-loop twin paced to the wall clock (no Zenoh here: a null ground)."""

from __future__ import annotations

import threading
import time

import pytest

from sim.live import MAX_LAG_S, Pacer, run_live
from sim.scenario import ScenarioError, load_scenario


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class NullGround:
    """A ground station that says nothing and counts what the rover says."""

    def __init__(self) -> None:
        self.down = 0

    def to_rover(self, now: float) -> bytes:
        return b""

    def from_rover(self, data: bytes, now: float) -> None:
        self.down += len(data)

    def summary(self) -> dict:
        return {"down": self.down}


def test_pacer_maps_sim_time_to_wall_time_and_gives_up_lost_time():
    clock = FakeClock()
    p = Pacer(rate=4.0, clock=clock)
    assert p.delay(1.0) == pytest.approx(0.25)  # 1 s simulated is due 0.25 s from the start
    clock.t += 0.25
    assert p.delay(1.0) == pytest.approx(0.0)
    clock.t += 0.1  # fell 0.1 s behind: run flat out, keep the pace
    assert p.delay(1.0) == 0.0
    assert p.max_lag_s == pytest.approx(0.1)
    assert p.resyncs == 0
    assert p.delay(1.4) == pytest.approx(0.0)  # caught up exactly
    clock.t += MAX_LAG_S + 0.5  # far behind: the pace restarts from here
    assert p.delay(1.4) == 0.0
    assert p.resyncs == 1
    assert p.delay(1.8) == pytest.approx(0.1)  # 0.4 s simulated later is due 0.1 s later
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="rate"):
            Pacer(bad, clock)


@pytest.mark.live
def test_run_live_follows_the_wall_clock_at_the_rate():
    sc = load_scenario("demo")
    ground = NullGround()
    t0 = time.monotonic()
    res = run_live(sc, ground, threading.Event(), rate=4.0, duration_s=1.0)
    wall = time.monotonic() - t0
    s = res.summary
    assert s["sim_seconds"] == pytest.approx(1.0, abs=0.01)
    assert s["wall_seconds"] >= 0.25 - 0.005  # never ahead of the pace
    assert s["realtime_factor"] == pytest.approx(4.0, rel=0.15)
    assert wall < 2.0  # the model build included
    assert s["resyncs"] == 0 and not s["stopped"]
    assert ground.down > 0  # telemetry went out through the NRF24 model
    assert s["link"]["radio"]["down"]["delivered"] > 0


@pytest.mark.live
def test_run_live_returns_promptly_on_stop():
    sc = load_scenario("demo")
    stop = threading.Event()
    started = threading.Event()
    out = {}
    th = threading.Thread(
        target=lambda: out.update(run_live(sc, NullGround(), stop, on_start=started.set).summary)
    )
    th.start()
    assert started.wait(5.0)
    time.sleep(0.3)
    t = time.monotonic()
    stop.set()
    th.join(2.0)
    assert not th.is_alive()
    assert time.monotonic() - t < 0.1
    assert out["stopped"]
    assert out["sim_seconds"] == pytest.approx(0.3, abs=0.1)  # 1x real time


def test_run_live_refuses_what_it_cannot_fly():
    with pytest.raises(ScenarioError, match="closed-loop"):
        run_live(load_scenario("slope_hold_15deg"), NullGround(), threading.Event())
    with pytest.raises(ValueError, match="rate"):
        run_live(load_scenario("demo"), NullGround(), threading.Event(), rate=0.0)
    with pytest.raises(ScenarioError, match="duration"):
        run_live(load_scenario("demo"), NullGround(), threading.Event(), duration_s=-1.0)
