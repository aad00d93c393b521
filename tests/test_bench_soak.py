"""``spherebench bench soak`` (spherebench/bench/soak.py): a 1.5-minute soak's report is
consistent, and its frame accounting catches a frame lost after the radio."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from protocol._generated import spherebench as mavlink
from protocol.codec import MavCodec, split_frames
from protocol.nrf24 import GilbertElliott, LinkConfig, Nrf24Link
from sim.firmware import default_params
from sim.scenario import load_scenario
from spherebench.bench.soak import BOOT_S, run_soak
from spherebench.bench.soak_figures import FrameLedger, memory_growth_pct, stop_after_cut
from spherebench.cli import main

MINUTES = 1.5


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    return run_soak(MINUTES)


def test_report_has_the_issue_keys_for_the_simulated_minutes(report: dict[str, Any]) -> None:
    for key in ("sim_minutes", "memory_growth_pct", "frames_lost_unmodelled",
                "failsafe_stop_s", "failsafe_stop_m"):  # fmt: skip
        assert report[key] is not None, key
    assert report["sim_minutes"] == pytest.approx(MINUTES)
    # the twin ran the mission, the cut and the stop window
    assert report["sim_seconds_total"] > BOOT_S + 60 * MINUTES


def test_every_rover_frame_is_accounted_for(report: dict[str, Any]) -> None:
    fr = report["frames"]
    assert report["frames_lost_unmodelled"] == 0 and report["frames_phantom"] == 0
    assert (
        fr["sent"] == fr["lost_to_modelled_radio"] + fr["delivered_whole"] + fr["in_flight_at_end"]
    )
    assert fr["received"] == fr["delivered_whole"]
    # the ground station decoded exactly those, and logged every one of them
    assert report["gcs"]["frames_down"] + report["gcs"]["foreign_frames"] == fr["received"]
    assert report["mission_log"]["frames"]["downlink"] == report["gcs"]["frames_down"]
    # ~3.2 kB/s of telemetry at 25..1 Hz streams: well over 100 frames per simulated second
    assert fr["sent"] > 100 * 60 * MINUTES


def test_lossy_link_was_in_the_loop(report: dict[str, Any]) -> None:
    radio = report["radio_down"]
    assert report["radio_loss"] == pytest.approx(0.1)
    # 10 % of packets lost on air: retransmissions of the order of a tenth of the packets
    assert 0.05 * radio["packets"] < radio["retried"] < 0.3 * radio["packets"]


def test_failsafe_stop_after_the_cut_is_within_closed_form_bounds(report: dict[str, Any]) -> None:
    fs = report["failsafe"]
    b = fs["bounds"]
    assert fs["speed_at_cut"] == pytest.approx(2.5, abs=0.1)
    assert b["failsafe_min_s"] <= fs["failsafe_s"] <= b["failsafe_max_s"]
    # still (the first instant below 0.02 m/s) within 3.0 s and 3.5 m of the loss, and no
    # sooner than braking at the pendulum's weight torque from the earliest failsafe allows
    assert b["physics_stop_min_s"] <= report["failsafe_stop_s"] <= 3.0
    assert b["physics_stop_min_m"] <= report["failsafe_stop_m"] <= 3.5
    assert report["failsafe_stop_s"] <= fs["still_s"] <= fs["disarmed_s"] <= b["disarmed_max_s"]
    # the ground station saw the link go within 3.5 s of the last heartbeat (<= 1 s before)
    assert 0.0 < report["gcs_link_lost_after_cut_s"] <= 3.5 + 0.01


def test_memory_is_sampled_through_the_run(report: dict[str, Any]) -> None:
    m = report["rss_mb"]
    assert m["samples"] >= 60 * MINUTES / 10
    assert report["memory_growth_pct"] == pytest.approx(
        100 * (m["end"] - m["after_warmup"]) / m["after_warmup"], abs=5.0
    )


def test_ledger_counts_max_rt_losses_as_modelled_and_a_missing_frame_as_unmodelled() -> None:
    """A real NRF24 link with no retransmission and 30 % bursty loss: packets are lost; every
    frame is then either lost to the model or decoded; hiding one decoded frame from the
    ledger is counted as unmodelled."""
    link = Nrf24Link(LinkConfig(arc=0), GilbertElliott.bursts(0.3, 3.0), seed=3)
    codec, ledger, hidden = MavCodec(), FrameLedger(), FrameLedger()
    mav = MavCodec(1, 1)
    t = 0.0
    for k in range(400):
        t += 0.01
        data = b"".join(
            mav.encode(mavlink.MAVLink_heartbeat_message(10, 8, 0, (3 * k + j) % 256, 4, 3))
            for j in range(3)
        )
        off = link.rover.stats.bytes_written
        ok = link.rover.write(data, t)
        for lg in (ledger, hidden):
            lg.sent(data, off if ok else None)
        arrivals = link.ground.receive(t)
        got = [bytes(m.get_msgbuf()) for m in codec.feed(b"".join(a.data for a in arrivals))]
        for lg in (ledger, hidden):
            lg.arrived(arrivals)
        ledger.received(got)
        hide = (
            k >= 200 and bool(got) and hidden.frames_received == ledger.frames_received - len(got)
        )
        hidden.received(got[1:] if hide else got)
    s = ledger.summary()
    assert s["lost_max_rt"] > 0
    assert s["unmodelled"] == 0 and s["phantom"] == 0
    assert s["sent"] == s["lost_to_modelled_radio"] + s["received"] + s["in_flight_at_end"]
    assert hidden.summary()["unmodelled"] == 1


def test_split_frames_takes_the_senders_own_stream_apart() -> None:
    mav = MavCodec(1, 1)
    frames = [mav.encode(mavlink.MAVLink_heartbeat_message(10, 8, 0, k, 4, 3)) for k in range(5)]
    assert split_frames(b"".join(frames)) == frames


def test_stop_figures_of_a_constant_deceleration_match_closed_form() -> None:
    """v0 = 2.5 m/s, coasting 0.5 s, then a = 1.2 m/s^2: still at 0.5 + v0/a, path v0 * 0.5 +
    v0^2 / (2 a)."""
    v0, a, coast = 2.5, 1.2, 0.5
    t = np.arange(0.0, 8.0, 0.001)
    v = np.where(t < coast, v0, np.clip(v0 - a * (t - coast), 0.0, None))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    mode = np.where(t < coast, 2, np.where(t < coast + v0 / a + 0.5, 3, 1))
    s = stop_after_cut(t, v, x, np.zeros_like(t), mode, 0.0, 0.02)
    assert s.still_s == pytest.approx(coast + (v0 - 0.02) / a, abs=2e-3)
    assert s.distance_m == pytest.approx(v0 * coast + v0**2 / (2 * a), abs=2e-3)
    assert s.failsafe_s == pytest.approx(coast, abs=2e-3)
    assert s.disarmed_s == pytest.approx(coast + v0 / a + 0.5, abs=2e-3)


def test_memory_growth_is_relative_to_the_first_samples_after_warm_up() -> None:
    samples = [(0.0, 50), (10.0, 100), (20.0, 100), (30.0, 100), (40.0, 110), (50.0, 110),
               (60.0, 110)]  # fmt: skip
    assert memory_growth_pct(samples, 10.0) == pytest.approx(10.0)
    assert memory_growth_pct(samples[:1], 10.0) is None


def test_scenario_file_is_the_full_speed_lossy_mission() -> None:
    sc = load_scenario("soak_full_speed")
    assert sc.radio.model == "nrf24" and sc.radio.loss == pytest.approx(0.1)
    assert sc.radio.mean_burst > 1.0
    speeds = [v for _, v, _ in sc.drive.reference]
    assert min(speeds) == max(speeds) == pytest.approx(2.5)
    assert {lat > 0 for _, _, lat in sc.drive.reference if lat} == {True, False}
    assert default_params()["pack_low_v"] > 0  # the soak's pack stays far above it


def test_cli_json_and_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "soak", "--minutes", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames_lost_unmodelled"] == 0 and out["sim_minutes"] == pytest.approx(0.2)
    assert main(["bench", "soak", "--minutes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--minutes must be > 0" in err[0]
    assert main(["bench", "soak", "--minutes", "1", "--rate", "-2"]) == 2
    assert "--rate must be >= 0" in capsys.readouterr().err
