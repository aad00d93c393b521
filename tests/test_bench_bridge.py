"""``spherebench bench bridge``: a short real run (bridge process, three Zenoh sessions on
loopback) and the air-time closed form it reports beside the latency."""

from __future__ import annotations

import json

import pytest

from protocol.nrf24 import LinkConfig
from spherebench.bench.bridge import RATE_TARGET_X, modelled_air_time_s
from spherebench.cli import main


def test_air_time_of_a_command_is_its_ack_payload_transactions_plus_the_replys_packet():
    cfg = LinkConfig(air_rate_bps=250_000)
    bit = 1 / 250_000
    packet = lambda n: (8 * (1 + 5 + n + 2) + 9) * bit  # noqa: E731
    up = (2 * 130e-6 + packet(32) + packet(32)) + (2 * 130e-6 + packet(32) + packet(12))
    down = 2 * 130e-6 + packet(14) + packet(0)
    assert modelled_air_time_s(44, 14, cfg) == pytest.approx(up + down, rel=1e-12)
    fast = modelled_air_time_s(44, 14, LinkConfig(air_rate_bps=2_000_000, ard_s=500e-6))
    assert fast < modelled_air_time_s(44, 14, cfg) / 3


@pytest.mark.live
def test_bench_bridge_routes_10x_the_telemetry_and_times_every_command(capsys):
    code = main(["bench", "bridge", "--seconds", "0.6", "--commands", "40", "--json"])
    report = json.loads(capsys.readouterr().out)
    lat = report["latency"]
    assert lat["commands"] == 40 and lat["lost"] == 0
    assert 0 < lat["p50_s"] <= lat["p99_s"] < 0.1
    at10 = report["at_10x"]
    assert at10["delivered_fraction"] > 0.99
    assert at10["routed_fps"] > 0.95 * RATE_TARGET_X * report["default_telemetry_fps"]
    assert 0 < at10["cpu_cores"] < 1.0
    assert report["at_100x"]["routed_fps"] > at10["routed_fps"]
    assert float(report["air_time_s"]["250000"]) > float(report["air_time_s"]["2000000"])
    assert code == (0 if report["all_pass"] else 1)


def test_bench_bridge_refuses_a_nonpositive_duration_in_one_line(capsys):
    assert main(["bench", "bridge", "--seconds", "0"]) == 2
    err = capsys.readouterr().err
    assert "--seconds" in err and err.count("\n") == 1
