"""``replay:FILE.tlog@SPEED``: a recorded mission played at its pace on the endpoint's clock;
``spherebench record-tlog`` makes such a log from a closed-loop scenario."""

from __future__ import annotations

from pathlib import Path

import pytest

from bridge.endpoint import EndpointContext, EndpointError, make_endpoint, parse_endpoint
from bridge.replay_endpoint import GAP_AFTER_S, ReplayEndpoint
from protocol.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MavCodec, dialect
from protocol.tlog import encode_record, read_tlog
from spherebench.cli import main

GOLDEN = Path(__file__).parent / "data" / "demo_4s.tlog"
"""Made by: spherebench record-tlog --scenario demo --duration 4 --out tests/data/demo_4s.tlog"""


class FakeClock:
    """Seconds that move only when told (the endpoint's clock is injectable)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _replay(path: Path, speed: float = 1.0, **kw) -> tuple[ReplayEndpoint, FakeClock]:
    clock = FakeClock()
    ep = ReplayEndpoint(
        parse_endpoint(f"replay:{path}@{speed}"), EndpointContext("r1"), clock=clock, **kw
    )
    ep.open()
    return ep, clock


def _count(data: bytes) -> int:
    return len(MavCodec().feed(data))


def _write(path: Path, records: list[tuple[int, bytes]]) -> Path:
    path.write_bytes(b"".join(encode_record(t, f) for t, f in records))
    return path


def _heartbeats(n: int, sysid: int = 1) -> list[bytes]:
    c = MavCodec(sysid, 1)
    return [c.encode(dialect.MAVLink_heartbeat_message(10, 8, 0, 0, 3, 3)) for _ in range(n)]


def test_the_registry_makes_a_replay_endpoint_from_its_string():
    ep = make_endpoint(f"replay:{GOLDEN}@2", EndpointContext("r1"))
    assert isinstance(ep, ReplayEndpoint) and ep.speed == 2.0


def test_frames_come_out_at_the_recorded_pace():
    records, _ = read_tlog(GOLDEN.read_bytes())
    t0 = records[0].t_us
    ep, clock = _replay(GOLDEN)
    got = _count(ep.poll())
    assert got == sum(1 for r in records if r.t_us == t0)
    for t in (0.5, 1.0, 2.0, 3.0):
        clock.t = 100.0 + t
        got += _count(ep.poll())
        assert got == sum(1 for r in records if r.t_us - t0 <= t * 1e6)
    assert ep.status()["state"] == "playing" and ep.alive()


def test_speed_two_plays_the_log_in_half_the_time():
    records, _ = read_tlog(GOLDEN.read_bytes())
    t0 = records[0].t_us
    ep, clock = _replay(GOLDEN, speed=2.0)
    clock.t += 1.0
    n = _count(ep.poll())
    assert n == sum(1 for r in records if r.t_us - t0 <= 2.0e6)


def test_the_replay_loops_by_default_and_says_so():
    records, _ = read_tlog(GOLDEN.read_bytes())
    ep, clock = _replay(GOLDEN)
    length = (records[-1].t_us - records[0].t_us) / 1e6
    clock.t += length + GAP_AFTER_S + 0.5
    n = _count(ep.poll())
    assert len(records) < n < 2 * len(records)
    st = ep.status()
    assert st["state"] == "looping" and st["pass"] == 2 and ep.alive()


def test_a_replay_that_does_not_loop_stops_at_the_end_and_goes_dead():
    records, _ = read_tlog(GOLDEN.read_bytes())
    ep, clock = _replay(GOLDEN, loop=False)
    clock.t += 60.0
    assert _count(ep.poll()) == len(records)
    assert ep.poll() == b""
    st = ep.status()
    assert st["state"] == "ended" and not st["alive"] and not st["loop"]


def test_what_the_ground_station_sends_is_ignored_and_counted():
    ep, _ = _replay(GOLDEN)
    gcs = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    frame = gcs.encode(
        dialect.MAVLink_command_long_message(
            1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
        )
    )
    ep.send(frame)
    ep.send(frame)
    st = ep.status()
    assert st["ignored_sends"] == 2 and st["ignored_bytes"] == 2 * len(frame)


def test_a_malformed_log_is_reported_in_one_line_and_its_good_records_still_play(tmp_path):
    good = GOLDEN.read_bytes()
    records, _ = read_tlog(good)
    bad = bytearray(good)
    cut = 8 + len(records[0].frame)
    bad[cut + 8 + 12] ^= 0xFF  # damage the second record's frame
    path = tmp_path / "bad.tlog"
    path.write_bytes(bytes(bad[:-7]))  # and cut the last record short
    ep, clock = _replay(path, loop=False)
    clock.t += 60.0
    assert _count(ep.poll()) == len(records) - 2
    problem = ep.status()["problem"]
    assert "\n" not in problem and str(path) in problem
    assert "damaged" in problem and "truncated" in problem


def test_a_missing_or_empty_log_is_one_line(tmp_path):
    ep = make_endpoint(f"replay:{tmp_path / 'nope.tlog'}", EndpointContext("r1"))
    with pytest.raises(EndpointError, match="cannot read") as err:
        ep.open()
    assert "\n" not in str(err.value) and "record-tlog" in str(err.value)
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"not a log at all" * 10)
    with pytest.raises(EndpointError, match="no MAVLink records"):
        make_endpoint(f"replay:{junk}", EndpointContext("r1")).open()


def test_the_ground_stations_own_frames_in_a_log_are_not_played_back(tmp_path):
    rover, gcs = _heartbeats(3, sysid=1), _heartbeats(3, sysid=GCS_SYSTEM_ID)
    path = _write(tmp_path / "both.tlog", [(i * 1000, f) for i, f in enumerate(rover + gcs)])
    ep, clock = _replay(path, loop=False)
    clock.t += 1.0
    msgs = MavCodec().feed(ep.poll())
    assert [m.get_srcSystem() for m in msgs] == [1, 1, 1]
    assert ep.status()["skipped_gcs_frames"] == 3


def test_a_long_gap_in_the_log_is_shortened_and_a_step_back_plays_at_once(tmp_path):
    f = _heartbeats(4)
    path = _write(tmp_path / "gap.tlog", [(0, f[0]), (3_600_000_000, f[1]), (10, f[2]), (20, f[3])])
    ep, clock = _replay(path, loop=False)
    assert _count(ep.poll()) == 1
    clock.t += GAP_AFTER_S  # an hour in the log, a second here; 10 us back: at once
    assert _count(ep.poll()) == 2
    clock.t += 20e-6
    assert _count(ep.poll()) == 1
    assert ep.status()["gaps_shortened"] == 1


def test_record_tlog_writes_a_log_the_replay_plays(tmp_path, capsys):
    out = tmp_path / "demo.tlog"
    assert main(["record-tlog", "--scenario", "demo", "--duration", "2", "--out", str(out)]) == 0
    assert "records" in capsys.readouterr().out
    records, stats = read_tlog(out.read_bytes())
    assert stats.problem is None and len(records) > 150
    down = [r for r in records if r.sysid != GCS_SYSTEM_ID]
    up = [r for r in records if r.sysid == GCS_SYSTEM_ID]
    types = {dialect.mavlink_map[r.msgid].msgname for r in down}
    assert {"HEARTBEAT", "COMMAND_ACK", "ATTITUDE", "RADIO_STATUS"} <= types
    # both ways: the ground station's own frames are in the log too
    assert {dialect.mavlink_map[r.msgid].msgname for r in up} == {
        "HEARTBEAT", "COMMAND_LONG", "MANUAL_CONTROL"
    }  # fmt: skip
    # the same scenario gives the same log, byte for byte
    again = tmp_path / "again.tlog"
    assert main(["record-tlog", "--scenario", "demo", "--duration", "2", "--out", str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()
    # and the same kinds of rover frame as the golden log (made the same way, 4 s, downlink only)
    golden, _ = read_tlog(GOLDEN.read_bytes())
    assert types == {dialect.mavlink_map[r.msgid].msgname for r in golden}
    assert down[0].t_us == golden[0].t_us
    ep, clock = _replay(out, loop=False)
    clock.t += 10.0
    assert _count(ep.poll()) == len(down)


def test_record_tlog_refuses_an_open_loop_scenario_in_one_line(tmp_path, capsys):
    out = tmp_path / "x.tlog"
    assert main(["record-tlog", "--scenario", "bench_drive", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "closed-loop" in err and err.count("\n") == 1
    assert not out.exists()


def test_seeking_starts_at_the_first_frame_at_or_after_the_time(tmp_path):
    # 10 heartbeats 1 s apart; from 3.5 s: the frame at 4 s is first, due 0.5 s later
    path = _write(tmp_path / "hb.tlog", [(i * 1_000_000, f) for i, f in enumerate(_heartbeats(10))])
    ep, clock = _replay(path, loop=False, from_s=3.5)
    assert ep.elapsed_s == pytest.approx(3.5)
    assert _count(ep.poll()) == 0
    clock.t += 0.5
    assert _count(ep.poll()) == 1
    clock.t += 5.0
    assert _count(ep.poll()) == 5  # 5..9 s: the rest, then the end
    assert ep.finished


def test_seeking_past_the_end_is_refused_in_one_line(tmp_path):
    path = _write(tmp_path / "hb.tlog", [(i * 1_000_000, f) for i, f in enumerate(_heartbeats(3))])
    with pytest.raises(EndpointError, match=r"cannot start at 9\.0 s, the log is 2\.0 s long"):
        _replay(path, from_s=9.0)
