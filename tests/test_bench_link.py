"""The default telemetry table against the dialect XMLs, and ``spherebench bench link`` against
the link model's closed forms."""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pymavlink
import pytest

from protocol.nrf24 import MAX_PAYLOAD, LinkConfig
from protocol.telemetry import DEFAULT_STREAMS, DOWN, ON_DEMAND, UP, load_bytes_per_s
from spherebench.bench.link import bench_link
from spherebench.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIZES = {"char": 1, "int8_t": 1, "uint8_t": 1, "uint8_t_mavlink_version": 1, "int16_t": 2}
SIZES |= {"uint16_t": 2, "int32_t": 4, "uint32_t": 4, "float": 4}
SIZES |= {"int64_t": 8, "uint64_t": 8, "double": 8}


def _payload_sizes() -> dict[str, int]:
    """Payload bytes of every message in common.xml and the minimal.xml it includes (pymavlink's
    copies) and in spherebench.xml, without extension fields."""
    std = Path(os.path.dirname(pymavlink.__file__)) / "dialects" / "v20"
    out = {}
    for path in (std / "minimal.xml", std / "common.xml", ROOT / "protocol" / "spherebench.xml"):
        for msg in ET.parse(path).getroot().iter("message"):
            size = 0
            for child in msg:
                if child.tag == "extensions":
                    break
                if child.tag == "field":
                    m = re.fullmatch(r"(\w+?)(?:\[(\d+)\])?", child.get("type"))
                    size += SIZES[m.group(1)] * int(m.group(2) or 1)
            out[msg.get("name")] = size
    return out


def test_frame_bytes_are_12_plus_the_dialects_payload():
    sizes = _payload_sizes()
    for s in DEFAULT_STREAMS + ON_DEMAND:
        assert s.frame_bytes == 12 + sizes[s.name], s.name
    # docs/reference.md: HEARTBEAT 21 B and MANUAL_CONTROL 23 B on the wire, ATTITUDE 40 B
    wire = {(s.name, s.frame_bytes) for s in DEFAULT_STREAMS}
    assert {("HEARTBEAT", 21), ("MANUAL_CONTROL", 23), ("ATTITUDE", 40)} <= wire
    # every custom message fits one NRF24 packet, as the dialect promises
    assert all(s.frame_bytes <= MAX_PAYLOAD for s in DEFAULT_STREAMS if s.name.startswith("SB_"))


def test_load_is_the_sum_of_frames_times_rates():
    for d in (UP, DOWN):
        rows = [s for s in DEFAULT_STREAMS if s.direction == d]
        assert load_bytes_per_s(direction=d) == sum(s.frame_bytes * s.rate_hz for s in rows)
    assert load_bytes_per_s() == load_bytes_per_s(direction=UP) + load_bytes_per_s(direction=DOWN)
    with pytest.raises(ValueError, match="direction"):
        load_bytes_per_s(direction="sideways")


@pytest.fixture(scope="module")
def report() -> dict:
    return bench_link(duration_s=2.0, seed=1)


def test_measured_ceiling_is_the_closed_form(report):
    for r in report["rates"]:
        ceiling = LinkConfig(air_rate_bps=r["air_rate_bps"]).ceiling_bytes_per_s()
        assert r["ceiling_Bps"] == ceiling
        # whole transactions in the run: short of the ceiling by less than one packet
        assert 0 <= ceiling - r["measured_ceiling_Bps"] < MAX_PAYLOAD / report["duration_s"]


def test_without_loss_everything_arrives_once_without_retries(report):
    for r in report["rates"]:
        clean = r["runs"]["none"]
        for d in (DOWN, UP):
            x = clean[d]
            assert (
                x["delivered_Bps"]
                == x["offered_Bps"]
                == pytest.approx(load_bytes_per_s(direction=d))
            )
            assert (x["retries"], x["lost"], x["dropped_writes"], x["duplicates"]) == (0, 0, 0, 0)
            assert x["frames_whole"] == x["frames"]


def test_busy_share_is_bounded_by_the_closed_forms(report):
    dur = report["duration_s"]
    for r in report["rates"]:
        cfg = LinkConfig(air_rate_bps=r["air_rate_bps"])
        busy = r["runs"]["none"]["busy_pct"] / 100
        packets = r["runs"]["none"][DOWN]["packets"]
        # at least the air time of the downlink bytes in full packets, at most every packet
        # full with a full ack payload
        assert busy >= load_bytes_per_s(direction=DOWN) / cfg.ceiling_bytes_per_s()
        assert busy <= packets * cfg.transaction_s(MAX_PAYLOAD, MAX_PAYLOAD) / dur
        assert r["headroom_pct"] == pytest.approx(100 * (1 - busy))


def test_loss_costs_retries_and_air_time(report):
    for r in report["rates"]:
        runs = r["runs"]
        assert runs["none"]["busy_pct"] < runs["10 %"]["busy_pct"] < runs["30 %"]["busy_pct"]
        assert 0 < runs["10 %"][DOWN]["retries"] < runs["30 %"][DOWN]["retries"]


def test_default_set_fits_250_kbps_with_30_percent_headroom(report):
    r250 = report["rates"][0]
    assert r250["air_rate_bps"] == 250_000
    assert r250["fits"] and r250["headroom_pct"] >= 30.0
    assert report["fits"] == [r["air_rate_bps"] for r in report["rates"] if r["fits"]]


def test_cli_bench_link(capsys):
    assert main(["bench", "link", "--duration", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["air_rate_bps"] for r in out["rates"]] == [250_000, 1_000_000, 2_000_000]
    assert main(["bench", "link", "--duration", "1"]) == 0
    assert "250 kbps: fits" in capsys.readouterr().out
    assert main(["bench", "link", "--duration", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--duration" in err and "\n" not in err
