"""The twin's and the bridge's report lines (bridge.status_report), from statuses as the
bridge publishes them."""

from __future__ import annotations

from bridge.status_report import GCS_GONE_S, REPORT_PERIOD_S, BridgeReport, TwinReport


def _status(ep: str, alive: bool, up: int, down: int, garbage: int = 0) -> dict:
    return {
        "endpoint": ep,
        "peer_alive": alive,
        "up": {"frames": up, "garbage_samples": garbage, "bad_crc": 0, "unknown_msgid": 0},
        "down": {"frames": down, "garbage_samples": 0, "bad_crc": 0, "unknown_msgid": 0},
    }


def test_the_bridge_reports_each_change_once_and_its_rates_every_period():
    r = BridgeReport()
    assert r.feed(_status("twin", True, 0, 0), 0.0) == []
    assert r.feed(_status("twin", True, 25, 140), 1.0) == [
        "ground station joined (its frames arrive on gcs/tx)"
    ]
    assert r.feed(_status("twin", True, 50, 280), 2.0) == []  # nothing new: nothing said
    assert r.feed(_status("twin", False, 75, 280), 3.0) == ["twin is silent"]
    assert r.feed(_status("twin", True, 100, 420), 4.0) == ["twin is answering"]
    assert r.feed(_status("replay:m.tlog", True, 125, 560), 5.0) == [
        "endpoint switched: twin -> replay:m.tlog",
        "replay:m.tlog is answering",
    ]
    assert r.feed(_status("replay:m.tlog", True, 150, 700, garbage=3), 6.0) == [
        "garbage dropped: 3 more (ground 3, rover 0 in all)"
    ]
    # the ground station stops sending
    lines = r.feed(_status("replay:m.tlog", True, 150, 840, garbage=3), 6.5 + GCS_GONE_S)
    assert f"ground station left (no frame for {GCS_GONE_S:g} s)" in lines
    lines = r.feed(_status("replay:m.tlog", True, 150, 980, garbage=3), REPORT_PERIOD_S + 0.5)
    assert lines == ["up 14 frames/s, down 93 frames/s, replay:m.tlog answering"]  # /10.5 s


def test_the_twin_reports_a_ground_station_coming_and_going():
    r = TwinReport()
    assert r.feed(0, 0, 0.0) == []
    assert r.feed(10, 500, 0.5) == ["commands arriving: a ground station is on the bridge"]
    assert r.feed(20, 1000, 1.0) == []
    assert r.feed(20, 1500, 1.0 + GCS_GONE_S + 0.1) == [
        f"no commands for {GCS_GONE_S:g} s: the ground station left"
    ]
    assert r.feed(20, 5000, REPORT_PERIOD_S) == ["up 2 samples/s, down 500 bytes/s"]
