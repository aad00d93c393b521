"""Mission logs (protocol.mission_log): both directions in a .tlog that pymavlink reads,
the sidecar, crash safety under kill -9, and seeking by time."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.mission_log import (
    MissionLog,
    MissionLogError,
    MissionLogWriter,
    MissionMeta,
    sidecar_path,
)
from protocol.tlog import read_tlog
from sim.scenario import load_scenario
from sim.scenario_record import scenario_from_record, scenario_record
from spherebench.provenance import DIALECT_XML, software_versions

REPO = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).parent / "data" / "demo_4s.tlog"
"""Downlink of the real firmware core flying the twin (spherebench record-tlog, 4 s of demo)."""
META = MissionMeta(rover="r1", endpoint="twin", started_unix=1_767_225_600.0, seed=3)


def _rover_frames() -> list[bytes]:
    return [r.frame for r in read_tlog(GOLDEN.read_bytes())[0]]


def _gcs_frames(n: int) -> list[bytes]:
    c = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    hb = dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_GCS, 8, 0, 0, 4, 3)
    return [c.encode(hb) for _ in range(n)]


def _mission(n_down: int, n_up: int) -> list[tuple[int, bytes]]:
    """Frames both ways, 10 ms apart, uplink interleaved every 4th."""
    down, up = iter(_rover_frames()[:n_down]), iter(_gcs_frames(n_up))
    out, t = [], 1_767_225_600_000_000
    for i in range(n_down + n_up):
        f = next(up, None) if i % 4 == 3 else next(down, None)
        f = f or next(down, None) or next(up)
        out.append((t, f))
        t += 10_000
    return out


def test_both_directions_go_into_one_tlog_and_come_back_split_by_system_id(tmp_path):
    path = tmp_path / "m.tlog"
    mission = _mission(300, 100)
    with MissionLogWriter(path, META, versions=software_versions()) as w:
        for t, f in mission:
            w.write(t, f)
    log = MissionLog.open(path)
    assert [(r.t_us, r.frame) for r in log.records] == mission
    assert [r.frame for r in log.uplink] == [f for _, f in mission if f[5] == GCS_SYSTEM_ID]
    assert len(log.uplink) == 100 and len(log.downlink) == 300
    assert log.problem is None and log.complete
    meta = log.meta
    assert meta["frames"] == {"uplink": 100, "downlink": 300, "other": 0}
    assert meta["duration_s"] == pytest.approx((400 - 1) * 0.01)
    assert meta["rover"] == "r1" and meta["endpoint"] == "twin" and meta["seed"] == 3
    assert meta["sysids"] == {"gcs": 255, "rover": 1}
    assert meta["dialect"]["xml_sha256"] == hashlib.sha256(DIALECT_XML.read_bytes()).hexdigest()
    assert meta["firmware"]["abi_version"] >= 1 and meta["pymavlink"]


def test_the_sidecar_exists_from_the_start_and_says_incomplete_until_close(tmp_path):
    path = tmp_path / "m.tlog"
    w = MissionLogWriter(path, META)
    side = json.loads(sidecar_path(path).read_text())
    assert side["complete"] is False and side["frames"]["downlink"] == 0
    w.write(1_000_000, _rover_frames()[0])
    assert json.loads(sidecar_path(path).read_text())["complete"] is False
    assert w.close()["complete"] is True
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write left no temporary behind


def test_records_reach_the_file_within_half_a_second_of_the_callers_clock(tmp_path):
    path = tmp_path / "m.tlog"
    w = MissionLogWriter(path, META)
    frames = _rover_frames()
    t0 = 5_000_000
    sizes = []
    for k in range(8):  # 0.1 s apart: buffered until the clock is 0.5 s past the last flush
        w.write(t0 + k * 100_000, frames[k])
        sizes.append(path.stat().st_size)
    written = [8 + len(f) for f in frames[:8]]
    assert sizes[:5] == [0] * 5
    assert sizes[5] == sum(written[:6])  # the record at +0.5 s flushed all six
    assert sizes[7] == sum(written[:6])
    w.maybe_flush(t0 + 900_000)  # idle: nothing flushes before the period is up
    assert path.stat().st_size == sum(written[:6])
    w.maybe_flush(t0 + 1_000_000)
    assert path.stat().st_size == sum(written)
    w.close()


_CHILD = r"""
import sys, time
from pathlib import Path
from protocol.mission_log import MissionLogWriter, MissionMeta
from protocol.codec import MavCodec, dialect
from protocol.tlog import read_tlog

frames = [r.frame for r in read_tlog(Path(sys.argv[2]).read_bytes())[0]]
gcs = MavCodec(255, 190)
hb = dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
w = MissionLogWriter(sys.argv[1], MissionMeta("r1", "twin", time.time(), seed=1))
i = 0
while True:  # a ground station at ~200 frames/s on the wall clock, until killed
    t_us = time.time_ns() // 1000
    w.write(t_us, gcs.encode(hb) if i % 5 == 0 else frames[i % len(frames)])
    print(i, t_us, flush=True)
    i += 1
    time.sleep(0.005)
"""


def _mavlogdump(path: Path) -> list[dict]:
    """pymavlink's own mavlogdump.py on ``path`` with the spherebench dialect, JSON lines."""
    code = (
        "import os, runpy, sys\n"
        "from protocol.mission_log import install_pymavlink_dialect\n"
        "install_pymavlink_dialect()\n"
        "script = os.path.join(os.path.dirname(sys.executable), 'mavlogdump.py')\n"
        "sys.argv = ['mavlogdump.py', '--dialect', 'spherebench', '--format', 'json',\n"
        "            sys.argv[1]]\n"
        "runpy.run_path(script, run_name='__main__')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        cwd=REPO, capture_output=True, text=True, check=True, timeout=60,
    )  # fmt: skip
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


@pytest.mark.live
def test_after_kill_9_the_log_reads_back_and_at_most_one_second_is_lost(tmp_path):
    path = tmp_path / "crash.tlog"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path), str(GOLDEN)],
        cwd=REPO, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    reported: list[tuple[int, int]] = []
    try:
        for line in child.stdout:  # type: ignore[union-attr]
            i, t = map(int, line.split())
            reported.append((i, t))
            if t - reported[0][1] >= 1_700_000:  # 1.7 s of mission on the child's clock
                break
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
        rest = child.stdout.read()  # type: ignore[union-attr]
        reported += [(int(a), int(b)) for a, b in (ln.split() for ln in rest.splitlines())]
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL
    records, stats = read_tlog(path.read_bytes())
    n = len(records)
    assert n > 0 and stats.bad_spots == 0  # at most a cut last record
    # what is in the file is what the child handed over, in order
    m = min(n, len(reported))
    assert [r.t_us for r in records[:m]] == [t for _, t in reported[:m]]
    assert n <= len(reported) + 1  # killed between a write and its print: one more at most
    lost_s = (reported[-1][1] - records[-1].t_us) / 1e6
    assert lost_s <= 1.0
    assert [r.sysid for r in records[:10]] == [255, 1, 1, 1, 1, 255, 1, 1, 1, 1]
    side = json.loads(sidecar_path(path).read_text())
    assert side["complete"] is False and side["rover"] == "r1"
    log = MissionLog.open(path)
    assert not log.complete and len(log.records) == n
    # pymavlink reads the crashed log too: mavlogdump.py and mavutil, spherebench dialect
    dumped = _mavlogdump(path)
    assert len(dumped) == n
    kinds = {d["meta"]["type"] for d in dumped}
    assert "HEARTBEAT" in kinds and any(k.startswith("SB_") for k in kinds)
    assert [round(d["meta"]["timestamp"] * 1e6) for d in dumped] == [r.t_us for r in records]


def test_mavutil_reads_a_mission_log_with_the_spherebench_dialect(tmp_path):
    from pymavlink import mavutil

    from protocol.mission_log import install_pymavlink_dialect

    path = tmp_path / "m.tlog"
    mission = _mission(200, 50)
    with MissionLogWriter(path, META) as w:
        for t, f in mission:
            w.write(t, f)
    install_pymavlink_dialect()
    saved = mavutil.mavlink, mavutil.current_dialect
    try:
        conn = mavutil.mavlink_connection(str(path), dialect="spherebench")
        got = []
        while (msg := conn.recv_match()) is not None:
            got.append((round(msg._timestamp * 1e6), msg.get_srcSystem(), msg.get_type()))
        conn.close()
    finally:
        mavutil.mavlink, mavutil.current_dialect = saved
    codec = MavCodec()
    want = [(t, f[5], codec.feed(f)[0].get_type()) for t, f in mission]
    assert got == want
    assert any(name == "SB_PENDULUM" for _, _, name in got)


def test_records_between_seeks_by_time(tmp_path):
    path = tmp_path / "m.tlog"
    mission = _mission(250, 50)
    with MissionLogWriter(path, META) as w:
        for t, f in mission:
            w.write(t, f)
    log = MissionLog.open(path)
    t0 = mission[0][0]
    for a, b in [(0.0, 0.5), (0.123, 1.456), (2.0, 2.0), (2.95, 10.0), (-1.0, 0.02)]:
        want = [f for t, f in mission if t0 + a * 1e6 <= t < t0 + b * 1e6]
        assert [r.frame for r in log.records_between(a, b)] == want
    assert log.index_at(1.0) == 100 and log.duration_s == pytest.approx(2.99)


def test_a_clock_that_steps_back_is_still_indexed_by_time(tmp_path):
    path = tmp_path / "m.tlog"
    frames = _rover_frames()[:4]
    stamps = [3_000_000, 4_000_000, 1_000_000, 2_000_000]
    with MissionLogWriter(path, META) as w:
        for t, f in zip(stamps, frames, strict=True):
            w.write(t, f)
    log = MissionLog.open(path)
    assert [r.t_us for r in log.records_between(0.0, 2.5)] == [1_000_000, 2_000_000, 3_000_000]


def test_bad_logs_are_one_line_naming_the_file(tmp_path):
    path = tmp_path / "m.tlog"
    with pytest.raises(MissionLogError, match="no sidecar") as err:
        path.write_bytes(b"")
        MissionLog.open(path)
    assert "m.tlog.json" in str(err.value) and "\n" not in str(err.value)
    cases = {
        "{not json": "not valid JSON",
        '{"format": "other"}': "not a spherebench mission-log sidecar",
        '{"format": "spherebench-mission-log", "format_version": 99}': "format_version 99",
    }
    for text, what in cases.items():
        sidecar_path(path).write_text(text)
        with pytest.raises(MissionLogError, match=what) as err:
            MissionLog.open(path)
        assert "\n" not in str(err.value)
    with MissionLogWriter(path, META):
        pass  # a good sidecar, an empty log
    with pytest.raises(MissionLogError, match="no MAVLink records"):
        MissionLog.open(path)
    with pytest.raises(MissionLogError, match="cannot write") as err:
        MissionLogWriter(tmp_path / "no" / "such" / "dir.tlog", META)
    assert "\n" not in str(err.value)


def test_a_log_without_a_sidecar_opens_when_asked_to():
    log = MissionLog.open(GOLDEN, require_sidecar=False)
    assert log.meta is None and not log.uplink and len(log.downlink) == len(log.records)


@pytest.mark.parametrize("name", ["demo", "speed_step_1mps", "slope_hold_8deg_closed_loop"])
def test_a_scenario_goes_through_the_sidecar_unchanged(name):
    sc = load_scenario(name)
    rec = json.loads(json.dumps(scenario_record(sc)))
    assert scenario_from_record(rec, "x.tlog.json") == sc


def test_a_sidecar_scenario_from_a_newer_version_is_one_line():
    rec = scenario_record(load_scenario("demo"))
    rec["fields"]["terrain"]["lava"] = 1
    with pytest.raises(MissionLogError, match="unknown field 'lava'"):
        scenario_from_record(rec, "x.tlog.json")
