"""The twin's ground-truth channel (twin/truth): what it carries, and that a live twin publishes
it over real Zenoh at its period of simulated time."""

from __future__ import annotations

import itertools
import json
import threading

import pytest

from bus.session import Keys
from bus.session import free_loopback_ports as free_ports
from bus.truth import TRUTH_FIELDS, parse_truth, truth_json
from sim.scenario import load_scenario
from sim.sil import closed_loop_twin
from spherebench.commands.twin import LiveTwin

from .zenoh_helpers import ep, peer, wait_for


def test_truth_sample_carries_the_twins_state_exactly():
    twin = closed_loop_twin(load_scenario("demo"))
    for _ in range(50):
        twin.tick((0.5, 0.5))
    truth = twin.truth()
    got = parse_truth(truth_json(truth).encode())
    assert got is not None and set(got) == set(TRUTH_FIELDS)
    assert got["t"] == pytest.approx(truth.t, abs=1e-7)
    assert (got["x"], got["y"], got["z"]) == pytest.approx(truth.pos, abs=1e-7)
    assert got["forward"] == pytest.approx(truth.forward, abs=1e-7)
    assert got["lateral"] == pytest.approx(truth.lateral, abs=1e-7)
    assert got["soc"] == pytest.approx(truth.soc, abs=1e-7)


@pytest.mark.parametrize("payload", [b"", b"not json", b"{}", json.dumps({"t": "x"}).encode()])
def test_a_sample_that_is_not_truth_is_ignored(payload):
    assert parse_truth(payload) is None


@pytest.mark.live
def test_live_twin_publishes_truth_every_40ms_of_sim_time():
    (port,) = free_ports(1)
    ts, gs = peer(listen=(ep(port),)), peer(connect=(ep(port),))
    got: list[dict] = []
    lock = threading.Lock()

    def on_truth(sample):
        with lock:
            got.append(parse_truth(sample.payload.to_bytes()))

    sub = gs.declare_subscriber(Keys("truth1").twin_truth, on_truth)
    twin = LiveTwin(ts, "truth1", load_scenario("demo"), rate=10.0)
    twin.start()
    try:
        assert wait_for(lambda: len(got) >= 30, 10.0), f"only {len(got)} truth samples"
    finally:
        twin.stop()
        sub.undeclare()
        ts.close()
        gs.close()
    with lock:
        times = [g["t"] for g in got]
    steps = [b - a for a, b in itertools.pairwise(times)]
    assert min(steps) == pytest.approx(0.04, abs=1e-6)  # consecutive samples, none merged
    assert all(s == pytest.approx(0.04, abs=1e-6) or s > 0.04 for s in steps)
