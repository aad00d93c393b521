"""``spherebench resim``: a mission log's recorded commands flown again in the twin, the new
telemetry compared with the recorded one (sim.resim)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from protocol.codec import GCS_SYSTEM_ID
from protocol.mission_log import MissionLog, sidecar_path
from sim.resim import (
    THRESHOLDS,
    Telemetry,
    clock_from_downlink,
    compare,
    resim,
    unwrap_ms,
)
from spherebench.cli import main
from spherebench.commands.record_tlog import DEFAULT_START_UNIX_S

# demo: at rest to 2 s (calibration, arming), then 1 m/s straight; 4 s reach the moving part
RECORD = ["record-tlog", "--scenario", "demo", "--duration", "4"]


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("resim") / "demo.tlog"
    assert main([*RECORD, "--out", str(path)]) == 0
    return path


def test_record_tlog_writes_a_sidecar_resim_can_rebuild_the_run_from(demo_log):
    side = json.loads(sidecar_path(demo_log).read_text())
    assert side["complete"] and side["seed"] == 1
    assert side["scenario"]["name"] == "demo" and side["scenario"]["fields"]["duration"] == 4.0
    assert side["clock"] == {"time_base": "sim", "t0_unix_us": DEFAULT_START_UNIX_S * 1_000_000}
    log = MissionLog.open(demo_log)
    assert side["frames"] == {
        "uplink": len(log.uplink), "downlink": len(log.downlink), "other": 0
    }  # fmt: skip
    assert {r.msgid for r in log.uplink} == {0, 69, 76}  # HEARTBEAT, MANUAL_CONTROL, COMMAND_LONG


def test_a_lockstep_log_resims_to_zero_departure(demo_log, capsys):
    report = resim(MissionLog.open(demo_log))
    assert report["ok"] and report["clock"]["source"] == "sidecar"
    # the deterministic twin gives back every recorded rover frame, byte for byte
    n = report["downlink_frames"]["recorded"]
    assert report["downlink_frames"]["new"] == n == report["identical_frames"] > 400
    for name, s in report["signals"].items():
        if s["n_recorded"]:
            assert s["rms"] == 0.0 and s["max"] == 0.0 and s["coverage"] == 1.0, name
    assert report["modes"]["recorded"] == report["modes"]["new"]
    assert [m["mode"] for m in report["modes"]["new"]] == [0, 1, 2]  # calibrating, disarmed, armed
    assert main(["resim", str(demo_log), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_a_changed_firmware_parameter_departs_and_exits_1(demo_log, capsys):
    # a 1 A current limit (5 A tuned) cannot swing the pendulum far enough for 1 m/s
    args = ["resim", str(demo_log), "--json", "--firmware-param", "current_limit_a=1.0"]
    assert main(args) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False and report["firmware_params"] == {"current_limit_a": 1.0}
    speed = report["signals"]["speed_mps"]
    assert not speed["ok"] and speed["rms"] > 3 * THRESHOLDS["speed_mps"]
    # the motor setpoints cannot exceed the new limit, so they depart by what the limit cut
    assert not report["signals"]["setpoint1_a"]["ok"]
    # the change acts on forward drive only: the lateral channel stays within its threshold
    assert report["signals"]["lateral_rad"]["ok"]
    assert report["identical_frames"] < report["downlink_frames"]["recorded"]
    assert main(["resim", str(demo_log)]) == 0  # human output, same log, back to 0
    assert "same flight" in capsys.readouterr().out


def test_without_the_sidecar_clock_the_time_boot_ms_mapping_is_within_a_tick(demo_log, tmp_path):
    live = tmp_path / "live.tlog"
    live.write_bytes(demo_log.read_bytes())
    side = json.loads(sidecar_path(demo_log).read_text())
    side["clock"] = None  # as a live ground station writes it: wall-clock µs
    sidecar_path(live).write_text(json.dumps(side))
    report = resim(MissionLog.open(live))
    clock = report["clock"]
    assert clock["source"] == "time_boot_ms" and clock["rate"] == 1.0
    late_us = clock["epoch_us"] - DEFAULT_START_UNIX_S * 1e6
    assert 0 <= late_us <= 10_000  # the fastest delivery through the NRF24 model: <= one tick
    assert report["ok"]


def test_clock_from_downlink_finds_the_epoch_rate_and_wrap():
    epoch = 1_700_000_000_000_000
    delays = [3000, 12000, 7000, 2500, 9000]
    samples = [(epoch + 1000 * 1000 * k + d, 1000 * k) for k, d in enumerate(delays)]
    c = clock_from_downlink(samples)
    assert c.rate == 1.0 and c.epoch_us == epoch + 2500
    # a twin at 2x real time: the firmware clock runs twice as fast as the log's
    fast = [(epoch + 500 * ms + 2000, ms) for ms in range(0, 30_000, 100)]
    c = clock_from_downlink(fast)
    assert c.rate == pytest.approx(2.0) and c.sim_us(epoch + 2000 + 1_000_000) == 2_000_000
    # across the firmware's 32-bit µs wrap (71.6 min) time_boot_ms goes back to 0
    wrap = 4_294_967.296
    assert unwrap_ms([4_294_960, 4_294_967, 3, 10]) == [4_294_960, 4_294_967, 3 + wrap, 10 + wrap]


def test_compare_wraps_angles_and_flags_a_different_mode_sequence():
    rec = Telemetry({"yaw_rad": {0.0: math.pi - 0.01, 2000.0: 0.0}}, [(0.0, 0), (1000.0, 1)])
    new = Telemetry({"yaw_rad": {0.0: -math.pi + 0.01, 2000.0: 0.0}}, [(0.0, 0), (1000.0, 1)])
    r = compare(rec, new)
    assert r["signals"]["yaw_rad"]["max"] == pytest.approx(0.02)
    assert r["modes"]["ok"] and r["ok"]
    moved = Telemetry(new.signals, [(0.0, 0), (1500.0, 1)])
    assert compare(rec, moved)["modes"]["max_shift_s"] == pytest.approx(0.5)
    assert not compare(rec, moved)["ok"]
    other = Telemetry(new.signals, [(0.0, 0), (1000.0, 3)])
    assert compare(rec, other)["modes"]["max_shift_s"] is None and not compare(rec, other)["ok"]
    # a log that starts after boot: the new run's earlier modes are outside it, not departures
    late = Telemetry({"yaw_rad": {3000.0: 0.0, 9000.0: 0.0}}, [(3000.0, 1), (5000.0, 2)])
    booted = Telemetry(late.signals, [(0.0, 0), (1000.0, 1), (5000.0, 2), (9500.0, 3)])
    r = compare(late, booted)
    assert r["modes"]["new"] == [{"t_s": 3.0, "mode": 1}, {"t_s": 5.0, "mode": 2}]
    assert r["modes"]["ok"] and r["ok"]
    # samples the new run does not have count against it
    sparse = Telemetry({"yaw_rad": {0.0: math.pi - 0.01}}, rec.modes)
    assert compare(rec, sparse)["signals"]["yaw_rad"]["coverage"] == 0.5
    assert not compare(rec, sparse)["ok"]


def test_resim_refuses_in_one_line(demo_log, tmp_path, capsys):
    bad = [
        (["resim", str(tmp_path / "missing.tlog")], "no sidecar"),
        (["resim", str(demo_log), "--firmware-param", "no_such=1"], "no_such"),
        (["resim", str(demo_log), "--firmware-param", "speed_kp"], "NAME=VALUE"),
        (["resim", str(demo_log), "--firmware-param", "speed_kp=fast"], "not a number"),
        (["resim", str(demo_log), "--threshold", "speed_mps=-1"], ">= 0"),
    ]
    noscen = tmp_path / "real_rover.tlog"
    noscen.write_bytes(demo_log.read_bytes())
    side = json.loads(sidecar_path(demo_log).read_text())
    sidecar_path(noscen).write_text(json.dumps({**side, "scenario": None}))
    bad.append((["resim", str(noscen)], "names no scenario"))
    ground_only = tmp_path / "ground_only.tlog"
    log = MissionLog.open(demo_log)
    ground_only.write_bytes(
        b"".join(
            r.t_us.to_bytes(8, "big") + r.frame for r in log.records if r.sysid != GCS_SYSTEM_ID
        )
    )
    sidecar_path(ground_only).write_text(json.dumps(side))
    bad.append((["resim", str(ground_only)], "no ground-station frames"))
    for args, what in bad:
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert what in err and err.count("\n") == 1, (args, err)


def test_a_live_logs_clock_follows_a_twin_that_fell_behind_and_resynchronised():
    # frames every 40 ms; at 5 s the paced twin lost 0.25 s (a resync): its clock jumps behind
    samples = []
    for k in range(250):
        t_sim_ms = 40 * k
        lag_us = 250_000 if t_sim_ms >= 5000 else 0
        samples.append((1_000_000_000 + 1000 * t_sim_ms + lag_us + 3000, t_sim_ms))
    clock = clock_from_downlink(samples)
    before, after = samples[50][0], samples[200][0]
    assert clock.sim_us(before) == pytest.approx(50 * 40_000, abs=1)
    assert clock.sim_us(after) == pytest.approx(200 * 40_000, abs=1)  # not 0.25 s late


def test_a_signal_the_re_fly_did_not_cover_is_not_called_departed():
    rec = Telemetry({"speed_mps": {float(k): 0.0 for k in range(0, 100_000, 100)}}, [(0.0, 2)])
    short = Telemetry({"speed_mps": {float(k): 0.0 for k in range(0, 7_000, 100)}}, [(0.0, 2)])
    r = compare(rec, short)
    s = r["signals"]["speed_mps"]
    assert s["rms"] == 0.0 and s["status"] == "not covered" and not r["ok"]
    assert "departs" not in r["verdict"] and "7 % of its samples" in r["verdict"]


def test_a_departure_names_the_signal_its_rms_max_and_when_it_first_left_its_limit():
    base = {float(k): 0.0 for k in range(0, 10_000, 100)}
    moved = {k: (0.5 if k >= 6_000 else 0.0) for k in base}
    r = compare(
        Telemetry({"speed_mps": base}, [(0.0, 2)]), Telemetry({"speed_mps": moved}, [(0.0, 2)])
    )
    s = r["signals"]["speed_mps"]
    assert s["status"] == "departs" and s["first_exceeds_s"] == pytest.approx(6.0)
    assert r["verdict"].startswith("DEPARTS from the recording: speed_mps departs (rms ")
    assert "max 0.5" in r["verdict"] and "at 6.00 s" in r["verdict"]
    same = compare(
        Telemetry({"speed_mps": base}, [(0.0, 2)]), Telemetry({"speed_mps": base}, [(0.0, 2)])
    )
    assert same["verdict"] == "same flight" and same["signals"]["speed_mps"]["status"] == "ok"
