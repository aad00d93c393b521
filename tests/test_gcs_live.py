"""The ground station end to end on loopback: the live twin, the bridge and ``spherebench gcs``
with a scripted mission, over real Zenoh sessions; then the same mission through
``spherebench replay``. What the operator gets is checked against the twin's own truth and
against the recorded files."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import json
import math
import socket
import threading

import pytest

from protocol.codec import MavCodec
from protocol.mission_log import MissionLog
from sim.scenario import load_scenario
from spherebench.cli import main
from spherebench.commands.demo import loopback_twin_and_bridge

ROVER = "gcs1"
TWIN_DURATION_S = 4.0  # the twin's scenario says 4 s; the scripted mission flies 9
# arm at 2 s: well after the rover's 1-s boot calibration, so the arm is never retried because
# the rover was still calibrating (a retry moves the arm by 0.5 s, in resim as much as live)
SCRIPT = """
duration = 9.0
reference = [[0.0, 0.0, 0.0], [2.5, 0.8, 0.0], [5.5, 0.0, 0.0]]
enable = [[2.2, 7.5]]
arm = [2.0]
disarm = [7.6]
"""


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """One scripted mission through twin + bridge + ``spherebench gcs``; the files it wrote,
    its JSON summary, and the twin's path."""
    tmp = tmp_path_factory.mktemp("gcs")
    script = tmp / "mission.toml"
    script.write_text(SCRIPT)
    out = tmp / "summary.json"
    outside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # an outside GCS (QGC, MAVProxy)
    outside.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    outside.bind(("127.0.0.1", 0))
    truth: list[tuple[float, float]] = []
    lock = threading.Lock()

    def keep_position(sample):
        d = json.loads(sample.payload.to_bytes())
        with lock:
            truth.append((d["x"], d["y"]))

    # a twin scenario shorter than the mission: a live twin runs until stopped, whatever its
    # duration, and resim must re-fly the whole log all the same
    twin = dataclasses.replace(load_scenario("demo"), duration=TWIN_DURATION_S)
    with loopback_twin_and_bridge(ROVER, twin) as (_, bridge, bridge_ep):
        sub = bridge.session.declare_subscriber(f"spherebench/{ROVER}/twin/truth", keep_position)
        args = [
            "gcs", "--rover", ROVER, "--connect", bridge_ep, "--script", str(script),
            "--viewer", "none", "--save", str(tmp / "m.rrd"), "--log", str(tmp / "m.tlog"),
            "--mavlink-out", f"udpout:127.0.0.1:{outside.getsockname()[1]}", "--json",
        ]  # fmt: skip
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = main(args)
        out.write_text(buf.getvalue())
        sub.undeclare()
    assert code == 0
    outside.setblocking(False)
    datagrams = []
    with contextlib.suppress(BlockingIOError):
        while True:
            datagrams.append(outside.recv(4096))
    outside.close()
    (tmp / "outside.bin").write_bytes(b"".join(datagrams))
    with lock:
        path = list(truth)
    return tmp, json.loads(out.read_text()), path


@pytest.mark.live
def test_the_scripted_mission_arms_drives_and_disarms(mission):
    _, s, _ = mission
    texts = [e["text"] for e in s["events"]]
    assert "arm accepted by the rover" in texts and "disarm accepted by the rover" in texts
    armed = texts.index("rover mode: armed")
    assert "rover mode: disarmed" in texts[armed:]  # and disarmed after it
    assert s["mode"] == "disarmed"
    assert 0.6 < s["top_speed_mps"] < 1.0  # 0.8 m/s asked for


@pytest.mark.live
def test_dead_reckoned_distance_matches_the_twins_path(mission):
    _, s, path = mission
    travelled = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
    assert travelled > 1.5
    assert s["distance_m"] == pytest.approx(travelled, rel=0.1)


@pytest.mark.live
def test_the_pendulum_estimate_is_scored_against_the_twins_truth(mission):
    _, s, _ = mission
    est = s["estimator"]
    assert est["truth"] == "twin/truth" and est["samples"] > 50
    assert est["rms_deg"] < 1.0 and est["max_deg"] < 3.0


@pytest.mark.live
def test_the_log_holds_both_directions_with_manual_control_at_25_hz(mission):
    tmp, s, _ = mission
    log = MissionLog.open(tmp / "m.tlog")
    assert log.complete and log.meta["rover"] == ROVER
    assert log.meta["scenario"]["name"] == "demo" and log.meta["seed"] == 1  # the twin told it
    up = MavCodec()
    manual = [r.t_us for r in log.uplink for m in up.feed(r.frame)
              if m.get_type() == "MANUAL_CONTROL"]  # fmt: skip
    assert len(manual) == s["link"]["manual_control_sent"]
    span_s = (manual[-1] - manual[0]) * 1e-6
    assert len(manual) - 1 == pytest.approx(span_s * 25, abs=3)  # a steady 25 Hz on the wall
    assert len(log.downlink) == s["frames"]["down"] + s["frames"]["foreign"]
    assert (tmp / "m.rrd").stat().st_size > 10_000


@pytest.mark.live
def test_replay_of_the_log_gives_the_same_picture(mission, capsys):
    tmp, live, _ = mission
    capsys.readouterr()
    code = main(["replay", str(tmp / "m.tlog"), "--fast", "--viewer", "none", "--json"])
    assert code == 0
    r = json.loads(capsys.readouterr().out)
    assert r["frames"]["down"] == live["frames"]["down"]
    assert r["distance_m"] == pytest.approx(live["distance_m"], rel=1e-6)
    assert r["top_speed_mps"] == pytest.approx(live["top_speed_mps"], rel=1e-9)
    assert r["battery"]["charge_used_ah"] == pytest.approx(live["battery"]["charge_used_ah"])


@pytest.mark.live
def test_replay_from_a_time_skips_what_came_before(mission, capsys):
    tmp, live, _ = mission
    capsys.readouterr()
    assert main(["replay", str(tmp / "m.tlog"), "--fast", "--from", "4", "--viewer", "none",
                 "--json"]) == 0  # fmt: skip
    r = json.loads(capsys.readouterr().out)
    assert 0 < r["frames"]["down"] < live["frames"]["down"]
    assert r["distance_m"] < live["distance_m"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["gcs", "--rover", "r1", "--script", "/nonexistent.toml"], "nonexistent.toml"),
        (["gcs", "--rover", "bad name", "--script", "x.toml"], "bad rover name"),
        (["gcs", "--rover", "r1", "--joystick"], "--script"),
        (["replay", "/nonexistent.tlog"], "nonexistent.tlog"),
        (
            ["gcs", "--rover", "r1", "--battery-calibration", "/nonexistent.toml", "--script", "x"],
            "nonexistent.toml",
        ),
        (["gcs", "--rover", "r1", "--mavlink-out", "tcp:1.2.3.4:5", "--script", "x"], "udpout"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, expected, capsys, tmp_path):
    if "x" in argv or "x.toml" in argv:
        (tmp_path / "x.toml").write_text(SCRIPT)
        (tmp_path / "x").write_text(SCRIPT)
        argv = [str(tmp_path / a) if a in ("x", "x.toml") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err and "Traceback" not in err


@pytest.mark.live
def test_the_live_mission_resimulates_as_the_same_flight(mission, capsys):
    tmp, _, _ = mission
    capsys.readouterr()
    code = main(["resim", str(tmp / "m.tlog"), "--json"])
    r = json.loads(capsys.readouterr().out)
    departed = {k: v["rms"] for k, v in r["signals"].items() if v["ok"] is False}
    assert code == 0 and r["ok"] is True and r["uplink_frames_fed"] > 100, (departed, r["modes"])
    # the whole 9 s log, not the twin scenario's 4 s
    assert r["sim_seconds"] >= 8.5 > TWIN_DURATION_S and r["verdict"] == "same flight"
    assert all(s["coverage"] >= 0.95 for s in r["signals"].values() if s["n_recorded"])


@pytest.mark.live
def test_a_firmware_change_shows_in_the_resim_of_the_live_mission(mission, capsys):
    tmp, _, _ = mission
    capsys.readouterr()
    code = main(["resim", str(tmp / "m.tlog"), "--firmware-param", "current_limit_a=0.5", "--json"])
    assert code == 1


@pytest.mark.live
def test_an_outside_gcs_on_mavlink_out_sees_the_rover_and_its_position(mission):
    from pymavlink.dialects.v20 import common

    tmp, s, _ = mission
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer((tmp / "outside.bin").read_bytes()) or []
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(beats) >= 5 and beats[0].type == common.MAV_TYPE_GROUND_ROVER
    assert not [m for m in msgs if m.get_type() == "BAD_DATA"]  # no dialect frames leaked
    pos = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert pos and pos[-1].x == pytest.approx(s["position_m"][0], abs=0.1)


@pytest.mark.live
def test_the_missions_rerun_recording_holds_the_plots_the_station_showed(mission):
    from rerun.chunk import RrdReader

    tmp, _, _ = mission
    counts: dict[str, int] = {}
    for ch in RrdReader(tmp / "m.rrd").stream().collect().stream():
        if not ch.is_static:
            counts[ch.entity_path] = counts.get(ch.entity_path, 0) + ch.to_record_batch().num_rows
    for path in ("/plots/speed/speed_mps", "/plots/speed/speed_ref_mps",
                 "/plots/lateral/lateral_est_deg", "/plots/soc/soc_pct", "/events"):  # fmt: skip
        assert counts.get(path, 0) > 0, (path, sorted(counts))
    # 10 Hz of rover time over the span the ground station heard the rover
    heard_s = MissionLog.open(tmp / "m.tlog").duration_s
    assert counts["/plots/speed/speed_mps"] == pytest.approx(10 * heard_s, rel=0.15)
    assert any(p.startswith("/world/rover") for p in counts)


@pytest.mark.live
def test_a_fast_replay_never_starts_a_web_server_only_to_quit(mission, capsys, monkeypatch):
    tmp, _, _ = mission
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    capsys.readouterr()
    rrd = tmp / "fast.rrd"
    code = main(["replay", str(tmp / "m.tlog"), "--fast", "--save", str(rrd), "--json"])
    err = capsys.readouterr().err
    assert code == 0 and rrd.exists()
    assert "no live viewer" in err and f"rerun {rrd}" in err
    assert "serving the web viewer" not in err and "web viewer at" not in err


def test_the_web_viewer_line_says_how_to_reach_it_over_ssh():
    from groundstation.rerun_view import ssh_tunnel_hint

    hint = ssh_tunnel_hint(9090, 9876, "op@bench")
    assert "ssh -N -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 op@bench" in hint
