"""``spherebench bench replay`` on a one-minute mission: a real SIL run (the C firmware in the
twin, over the lossy NRF24 model) recorded as a mission log, replayed through the real
``spherebench replay --fast`` path with the estimators and a Rerun .rrd. The report is checked
against the log's own records and against the measured numbers it is made of; no timing is
asserted."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from groundstation.station import DISPLAY_PERIOD_S
from protocol.codec import GCS_SYSTEM_ID, MavCodec
from protocol.tlog import read_tlog
from spherebench.bench.replay import ABLATIONS, TARGET_X, bench_replay, log_downlink
from spherebench.cli import main

MINUTES = 1.0


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """One bench run on a one-minute lossy mission, its files kept."""
    work = tmp_path_factory.mktemp("bench_replay")
    return bench_replay(MINUTES, radio="nrf24", baselines="all", workdir=work), work


def _downlink(work: Path) -> list:
    records, _ = read_tlog((work / "mission.tlog").read_bytes())
    return [r for r in records if r.sysid != GCS_SYSTEM_ID]


def test_every_downlink_frame_of_the_log_is_played_and_taken_by_the_station(bench):
    report, work = bench
    down = _downlink(work)
    assert report["log"]["downlink_frames"] == len(down)
    assert report["replay"]["frames"] == len(down)
    assert report["outputs"]["frames_down"] == len(down)
    for stage in report["baselines"]:
        if stage["name"] != "read + index the log":
            assert stage["frames"] == len(down), stage["name"]


def test_log_length_is_the_mission_and_the_lossy_radio_left_gaps_in_it(bench):
    report, work = bench
    down = _downlink(work)
    length = report["log"]["length_s"]
    assert length == pytest.approx((down[-1].t_us - down[0].t_us) * 1e-6)
    assert 60.0 * MINUTES - 0.5 < length <= 60.0 * MINUTES
    made = report["log"]["made"]
    assert made["radio"]["model"] == "nrf24" and made["sim_seconds"] == pytest.approx(60 * MINUTES)
    # frames lost on the air show up as sequence gaps, and the ground session counted them
    assert report["log"]["sequence_gaps"] > 0
    assert report["outputs"]["link"]["frames_missing"] > 0


def test_rates_and_target_are_computed_from_the_measured_numbers(bench):
    report, _ = bench
    full, length = report["replay"], report["log"]["length_s"]
    assert full["x_realtime"] == pytest.approx(length / full["wall_s"])
    assert full["frames_per_s"] == pytest.approx(full["frames"] / full["wall_s"])
    t = report["target"]
    assert t["x_realtime"] == TARGET_X
    assert t["budget_s"] == pytest.approx(length / TARGET_X)
    assert t["met"] == (full["wall_s"] < t["budget_s"])
    for stage in report["baselines"]:
        assert stage["share_of_replay"] == pytest.approx(stage["wall_s"] / full["wall_s"])
        assert stage["x_realtime"] == pytest.approx(length / stage["wall_s"])


def test_baselines_are_read_decode_and_the_station_without_each_part(bench):
    report, _ = bench
    names = [s["name"] for s in report["baselines"]]
    assert names[:2] == ["read + index the log", "endpoint + MAVLink decode, no station"]
    assert names[2:] == [name for name, _ in ABLATIONS]
    # one part's cost is the full replay's wall time less the run without that part
    full = report["replay"]["wall_s"]
    single = {s["off"][0]: s["wall_s"] for s in report["baselines"] if len(s.get("off", [])) == 1}
    assert set(single) == {"view", "pendulum", "battery"}
    for part, wall in single.items():
        assert report["part_cost_s"][part] == pytest.approx(full - wall)


def test_battery_estimate_counts_the_charge_the_log_reports(bench):
    report, work = bench
    bat = report["outputs"]["battery"]
    assert bat is not None and 0.0 < bat["soc_pct"] < 100.0
    # independent coulomb count from the log: the pack current of every SB_MOTORS frame, less
    # the current sensor's zero (the mean reading while both motor setpoints are 0, when the
    # pack current is truly 0), trapezoid rule over the rover's sample times
    codec, t, a, zero = MavCodec(), [], [], []
    for rec in _downlink(work):
        for msg in codec.feed(rec.frame):
            if msg.get_type() == "SB_MOTORS":
                t.append(msg.time_boot_ms * 1e-3)
                a.append(msg.pack_current * 0.01)
                if msg.setpoint1 == 0 and msg.setpoint2 == 0 and msg.pack_voltage > 1000:
                    zero.append(a[-1])
    off = sum(zero) / len(zero)
    ah = sum((0.5 * (a[i] + a[i - 1]) - off) * (t[i] - t[i - 1]) for i in range(1, len(t))) / 3600
    assert ah > 0
    assert bat["charge_used_ah"] == pytest.approx(ah, rel=0.02)


def test_saved_rrd_has_the_ground_estimates_at_the_display_rate(bench):
    report, work = bench
    counts: dict[str, int] = {}
    store = RrdReader(work / "replay.rrd").stream().collect()
    for ch in store.stream():
        if not ch.is_static:
            counts[ch.entity_path] = counts.get(ch.entity_path, 0) + ch.to_record_batch().num_rows
    # at most one sample per DISPLAY_PERIOD_S of rover time; the ground estimates on every
    # display sample but those before the filters have started (the first seconds at rest)
    most = report["log"]["length_s"] / DISPLAY_PERIOD_S + 1
    shown = counts["/plots/forward/forward_deg"]
    assert 0.5 * most < shown <= most
    for entity in ("/plots/forward/forward_est_deg", "/plots/lateral/lateral_est_deg",
                   "/plots/soc/soc_pct"):  # fmt: skip
        assert shown - 2.0 / DISPLAY_PERIOD_S <= counts.get(entity, 0) <= shown, entity
    assert report["outputs"]["failed_parts"] == {}


def test_cli_replays_a_given_log_and_exits_by_the_target(bench, capsys):
    _, work = bench
    log = work / "mission.tlog"
    code = main(
        ["bench", "replay", "--log", str(log), "--baselines", "none", "--repeats", "2", "--json"]
    )
    r = json.loads(capsys.readouterr().out)
    assert code == (0 if r["target"]["met"] else 1)
    assert r["log"]["path"] == str(log) and r["log"]["made"] is None
    assert r["baselines"] == [] and r["repeats"] == 2
    assert r["replay"]["frames"] == log_downlink(log)["downlink_frames"]
    assert math.isfinite(r["replay"]["wall_s"]) and r["replay"]["wall_s"] > 0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--minutes", "0"], "--minutes must be > 0"),
        (["--minutes", "61"], "--minutes must be > 0 and <= 60"),
        (["--log", "/nonexistent/m.tlog"], "/nonexistent/m.tlog: cannot read"),
        (["--repeats", "0"], "--repeats must be >= 1"),
    ],
)
def test_bad_values_are_one_line_errors_exit_2(argv, needle, capsys):
    assert main(["bench", "replay", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err
