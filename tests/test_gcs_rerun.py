"""The ground station's Rerun telemetry, read back with rerun's own .rrd reader.

A synthetic mission (closed-form signals, known events) is logged through ``TelemetryView`` to
a real .rrd; ``rerun.chunk.RrdReader`` reads it back and every sample is compared with the
function that produced it. The web viewer is a real ``rerun --serve-web`` child on loopback.
"""

from __future__ import annotations

import io
import math
import os
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from groundstation.rerun_blueprint import (
    PLOTS,
    SERIES,
    SHELL_RADIUS_M,
    PathTrace,
    flush_due,
)
from groundstation.rerun_view import (
    TelemetryView,
    ViewerProcess,
    ViewError,
    decide_view,
    free_port,
    has_display,
    open_view,
    recording_id_for,
    rerun_executable,
    viewer_env,
    web_viewer_url,
)
from hardware.rover import PENDULUM_COM_M

RATE_HZ = 25.0
DURATION_S = 40.0
GCS0 = 1_767_225_600.0  # 2026-01-01T00:00:00Z: the ground clock at rover t = 0
LATENCY_S = 0.013  # radio + bridge delay added to the ground receive time
EVENTS = [
    (0.5, "info", "armed"),
    (12.0, "warn", "link lost"),
    (12.1, "error", "failsafe: motors off"),
    (14.0, "info", "link regained"),
    (30.0, "info", "endpoint switched to replay"),
]


# --- the synthetic mission: closed-form signals ---------------------------------------------


def speed_ref(t: float) -> float:
    return 0.5 + 0.3 * math.sin(2 * math.pi * t / 10.0)


def speed_meas(t: float) -> float:
    return 0.5 + 0.3 * math.sin(2 * math.pi * (t - 0.4) / 10.0)


def lateral_ref(t: float) -> float:
    return 15.0 if t >= 20.0 else 0.0


def lateral_meas(t: float) -> float:
    return 15.0 * (1.0 - math.exp(-(t - 20.0) / 0.5)) if t >= 20.0 else 0.0


def soc(t: float) -> float:
    return 98.0 - 0.01 * t


def pose(t: float) -> tuple[float, float, float, float, float, float]:
    """x, y (m), heading, shell roll, pendulum forward, lateral (rad): a circle at 0.4 m/s."""
    r, v = 3.0, 0.4
    a = v * t / r
    return (
        r * math.sin(a),
        r * (1 - math.cos(a)),
        a,
        v * t / SHELL_RADIUS_M,
        math.radians(20.0 * math.sin(t / 3.0)),
        math.radians(10.0 * math.cos(t / 5.0)),
    )


def gcs(t: float) -> float:
    return GCS0 + t + LATENCY_S


def log_mission(view: TelemetryView) -> dict[str, list[float]]:
    """Feed the mission; returns the rover times at which each series was logged."""
    times: dict[str, list[float]] = {s.key: [] for s in SERIES}
    n = int(DURATION_S * RATE_HZ)
    events = list(EVENTS)
    for i in range(n):
        t = i / RATE_HZ
        view.log_pose(t, *pose(t), gcs_s=gcs(t))
        fast = {
            "speed_ref_mps": speed_ref(t),
            "speed_mps": speed_meas(t),
            "lateral_ref_deg": lateral_ref(t),
            "lateral_deg": lateral_meas(t),
            "lateral_est_deg": lateral_meas(t) + 0.25,
            "forward_deg": 20.0 * math.sin(t / 3.0),
            "forward_est_deg": 20.0 * math.sin(t / 3.0) - 0.1,
            "current1_a": 1.0 + 0.1 * t,
            "current2_a": 1.0 - 0.01 * t,
        }
        view.log_series(t, gcs_s=gcs(t), **fast)
        for k in fast:
            times[k].append(t)
        if i % 25 == 0:  # 1 Hz battery/link telemetry, no ground time known for SoC
            view.log_series(t, gcs_s=gcs(t), pack_v=28.0 - 0.02 * t, link_quality_pct=100.0 - t)
            view.log_series(t, soc_pct=soc(t), remaining_min=None)
            times["pack_v"].append(t)
            times["link_quality_pct"].append(t)
            times["soc_pct"].append(t)
        while events and events[0][0] <= t:
            et, level, text = events.pop(0)
            view.log_event(et, level, text, gcs_s=gcs(et))
    return times


# --- reading an .rrd back with rerun's reader -----------------------------------------------


def _ns(col: pa.Array) -> np.ndarray:
    return np.asarray(col.cast(pa.int64()).to_numpy(zero_copy_only=False))


def read_entities(path: Path) -> dict[str, list[pa.RecordBatch]]:
    """The recording's temporal chunks by entity path."""
    store = RrdReader(path).stream().collect()
    out: dict[str, list[pa.RecordBatch]] = {}
    for ch in store.stream():
        if not ch.is_static:
            out.setdefault(ch.entity_path, []).append(ch.to_record_batch())
    return out


def rows(batches: list[pa.RecordBatch], component: str) -> list[tuple[int, int | None, object]]:
    """(rover_time ns, gcs_time ns or None, value) per row, sorted by rover time."""
    out = []
    for rb in batches:
        rt = _ns(rb.column("rover_time"))
        gt = (
            rb.column("gcs_time").cast(pa.int64()).to_pylist()
            if "gcs_time" in rb.schema.names
            else [None] * len(rt)
        )
        vals = rb.column(component).to_pylist()
        out += list(zip(rt.tolist(), gt, vals, strict=True))
    return sorted(out, key=lambda r: r[0])


@pytest.fixture(scope="module")
def mission_rrd(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[float]]]:
    path = tmp_path_factory.mktemp("rrd") / "mission.rrd"
    with TelemetryView("r1-20260101T000000Z", live="none", save_path=path) as view:
        times = log_mission(view)
    return path, times


def test_saved_rrd_is_one_spherebench_recording_with_the_callers_id(mission_rrd):
    path, _ = mission_rrd
    recs = RrdReader(path).recordings()
    assert [(r.application_id, r.recording_id) for r in recs] == [
        ("spherebench", "r1-20260101T000000Z")
    ]


def test_every_series_sample_is_read_back_at_its_rover_and_ground_time(mission_rrd):
    path, times = mission_rrd
    ents = read_entities(path)
    expected = {
        "speed_ref_mps": speed_ref,
        "speed_mps": speed_meas,
        "lateral_ref_deg": lateral_ref,
        "lateral_deg": lateral_meas,
        "lateral_est_deg": lambda t: lateral_meas(t) + 0.25,
        "soc_pct": soc,
        "pack_v": lambda t: 28.0 - 0.02 * t,
    }
    for s in SERIES:
        logged = times[s.key]
        if not logged:  # remaining_min was only ever None: nothing may appear
            assert f"/{s.path}" not in ents
            continue
        got = rows(ents[f"/{s.path}"], "Scalars:scalars")
        assert len(got) == len(logged), s.key
        assert [r[0] for r in got] == [round(t * 1e9) for t in logged], s.key
        if s.key == "soc_pct":
            assert all(r[1] is None for r in got)  # logged without a ground time
        else:
            assert all(abs(r[1] - gcs(t) * 1e9) < 1e3 for r, t in zip(got, logged, strict=True))
        if s.key in expected:
            f = expected[s.key]
            for r, t in zip(got, logged, strict=True):
                assert r[2] == [f(t)], (s.key, t)


def test_the_lateral_step_reads_back_as_a_step_at_twenty_seconds(mission_rrd):
    path, _ = mission_rrd
    got = rows(read_entities(path)["/plots/lateral/lateral_ref_deg"], "Scalars:scalars")
    before = {r[2][0] for r in got if r[0] < 20e9}
    after = {r[2][0] for r in got if r[0] >= 20e9}
    assert before == {0.0} and after == {15.0}


def test_events_are_read_back_in_order_with_their_levels_and_times(mission_rrd):
    path, _ = mission_rrd
    ents = read_entities(path)
    texts = rows(ents["/events"], "TextLog:text")
    levels = rows(ents["/events"], "TextLog:level")
    assert [r[2][0] for r in texts] == [e[2] for e in EVENTS]
    assert [r[2][0] for r in levels] == [e[1].upper() for e in EVENTS]
    assert [r[0] for r in texts] == [round(e[0] * 1e9) for e in EVENTS]
    assert all(abs(r[1] - gcs(e[0]) * 1e9) < 1e3 for r, e in zip(texts, EVENTS, strict=True))


def test_pose_transforms_put_shell_and_pendulum_where_the_closed_form_says(mission_rrd):
    path, _ = mission_rrd
    ents = read_entities(path)
    n = int(DURATION_S * RATE_HZ)
    rover = rows(ents["/world/rover"], "Transform3D:translation")
    yaw = rows(ents["/world/rover"], "Transform3D:quaternion")
    roll = rows(ents["/world/rover/shell"], "Transform3D:quaternion")
    pend = rows(ents["/world/rover/pendulum"], "Transform3D:quaternion")
    assert len(rover) == len(yaw) == len(roll) == len(pend) == n
    for i in (0, 137, 512, n - 1):
        t = i / RATE_HZ
        x, y, head, pitch, fwd, lat = pose(t)
        assert rover[i][0] == round(t * 1e9)
        np.testing.assert_allclose(rover[i][2][0], [x, y, SHELL_RADIUS_M], atol=1e-6)
        # heading: the rover's +x axis points along (cos h, sin h) on the ground
        nose = Rotation.from_quat(yaw[i][2][0]).apply([1.0, 0.0, 0.0])
        np.testing.assert_allclose(nose, [math.cos(head), math.sin(head), 0.0], atol=1e-6)
        # rolling forward by `pitch` carries the shell's top point forward and down
        top = Rotation.from_quat(roll[i][2][0]).apply([0.0, 0.0, SHELL_RADIUS_M])
        r = SHELL_RADIUS_M
        np.testing.assert_allclose(top, [r * math.sin(pitch), 0, r * math.cos(pitch)], atol=1e-6)
        # pendulum centre of mass: forward swings it to +x, lateral to +y (docs/twin.md)
        com = Rotation.from_quat(pend[i][2][0]).apply([0.0, 0.0, -PENDULUM_COM_M])
        ell = PENDULUM_COM_M
        want = [
            ell * math.cos(lat) * math.sin(fwd),
            ell * math.sin(lat),
            -ell * math.cos(lat) * math.cos(fwd),
        ]
        np.testing.assert_allclose(com, want, atol=1e-6)


def test_path_on_the_ground_follows_the_circle_decimated_and_continuous(mission_rrd):
    path, _ = mission_rrd
    ents = read_entities(path)
    segs = sorted(k for k in ents if k.startswith("/world/path/seg_"))
    assert segs
    points = []
    for k in segs:
        last = rows(ents[k], "LineStrips3D:strips")[-1][2][0]  # latest state of the segment
        if points:
            assert last[0] == points[-1]  # each segment starts where the previous one ended
            last = last[1:]
        points += last
    p = np.asarray(points)
    assert np.all(p[:, 2] == 0.0)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1] - 3.0), 3.0, atol=1e-5)
    steps = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert steps.min() >= 0.05 - 1e-6
    # 16 m travelled at 0.4 m/s x 40 s, sampled every 1.6 cm: every 4th sample is kept
    arc = 0.4 * (DURATION_S - 1 / RATE_HZ)
    assert len(p) == int(arc / (4 * 0.4 / RATE_HZ)) + 1


def test_path_rows_end_at_the_rover_position_of_their_time_so_the_path_grows_on_replay(
    mission_rrd,
):
    path, _ = mission_rrd
    ents = read_entities(path)
    n_rows = 0
    for k in (k for k in ents if k.startswith("/world/path/seg_")):
        for t_ns, g_ns, strips in rows(ents[k], "LineStrips3D:strips"):
            t = t_ns / 1e9
            x, y = pose(t)[:2]
            np.testing.assert_allclose(strips[0][-1], [x, y, 0.0], atol=1e-5)
            assert abs(g_ns - gcs(t) * 1e9) < 1e3
            n_rows += 1
    assert n_rows >= DURATION_S - 1  # about one row per second of rover time


def test_blueprint_is_inside_the_rrd_with_a_3d_view_the_plots_and_the_event_log(mission_rrd):
    path, _ = mission_rrd
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    assert bp.application_id == "spherebench"
    views = {}
    for ch in reader.stream(store=bp).collect().stream():
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kind = rb.column("ViewBlueprint:class_identifier").to_pylist()[-1][0]
            origin = rb.column("ViewBlueprint:space_origin").to_pylist()[-1][0]
            views[origin] = kind
    want = {"/world": "3D", "/events": "TextLog"}
    want.update({f"/plots/{p.group}": "TimeSeries" for p in PLOTS})
    assert views == want
    # every series sits under exactly one plot's origin
    for s in SERIES:
        assert sum(s.path.startswith(f"plots/{p.group}/") for p in PLOTS) == 1


# --- the path trace on its own --------------------------------------------------------------


def test_path_trace_keeps_spaced_points_in_overlapping_segments_and_stays_bounded():
    trace = PathTrace(spacing_m=0.05, segment_points=10, max_points=40)
    kept = [trace.add(0.01 * i, 0.0, 0.01 * i) for i in range(1001)]  # 10 m, 1 cm per 10 ms
    assert kept[0] and not kept[1]
    total = sum(kept)
    # 0.05 m up to 40 points (1.95 m), then 0.1 m up to 80, 0.2 m up to 160 ...: bounded
    assert total < 100
    flat = [trace.segments[0][0]] + [pt for seg in trace.segments for pt in seg[1:]]
    assert len(flat) == total
    for a, b in zip(trace.segments, trace.segments[1:], strict=False):
        assert b[0] == a[-1]
    assert not trace.add(float("nan"), 0.0)
    ups = trace.take_updates(min_dt_s=1.0)
    assert [u.index for u in ups] == list(range(len(trace.segments)))
    for u in ups:
        # rows at least 1 s apart except the newest point, each the segment up to that time
        assert np.all(np.diff(u.t_s)[:-1] >= 1.0 - 1e-9)
        assert [len(s) for s in u.strips] == sorted(len(s) for s in u.strips)
        assert u.strips[-1].tolist() == [list(p) for p in trace.segments[u.index]]
    assert trace.take_updates() == []
    trace.add(20.0, 0.0, 20.0)
    (u,) = trace.take_updates()
    assert u.index == len(trace.segments) - 1 and u.t_s.tolist() == [20.0]


# --- decisions (pure) -----------------------------------------------------------------------


def test_display_detection_picks_spawn_with_a_display_and_web_without():
    assert not has_display({}, "linux")
    assert has_display({"DISPLAY": ":0"}, "linux")
    assert has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert not has_display({"DISPLAY": ""}, "linux")
    assert has_display({}, "darwin")
    d = decide_view("auto", {"DISPLAY": ":1"}, None, "linux")
    assert (d.live, d.save_path) == ("spawn", None)
    assert "DISPLAY=:1" in d.line and "native viewer" in d.line
    d = decide_view("auto", {}, "out/m.rrd", "linux")
    assert (d.live, d.save_path) == ("web", Path("out/m.rrd"))
    assert "no display" in d.line and "127.0.0.1" in d.line and "saving out/m.rrd" in d.line
    assert "\n" not in d.line
    assert decide_view("web", {"DISPLAY": ":0"}, None, "linux").live == "web"
    assert decide_view("none", {"DISPLAY": ":0"}, "a.rrd", "linux").live == "none"


@pytest.mark.parametrize(
    ("mode", "save", "needle"),
    [
        ("browser", None, "mode must be one of"),
        ("auto", "mission.txt", "must name an .rrd"),
        ("memory", "m.rrd", "drop --save"),
        ("spawn", None, "cannot spawn the Rerun viewer: no display"),
    ],
)
def test_bad_view_choices_are_one_line_errors(mode, save, needle):
    with pytest.raises(ViewError, match=needle) as exc:
        decide_view(mode, {}, save, "linux")
    assert "\n" not in str(exc.value)


def test_viewer_child_environment_has_analytics_off_and_ours_is_untouched():
    ours = dict(os.environ)
    env = viewer_env({"PATH": "/bin", "FORCE_RERUN_ANALYTICS": "1"})
    assert env["CI"] == "1" and "FORCE_RERUN_ANALYTICS" not in env and env["PATH"] == "/bin"
    assert dict(os.environ) == ours
    url = web_viewer_url(9090, 9876)
    assert url.startswith("http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876")
    assert url.endswith("&notebook=true")


def test_flush_is_due_on_count_wall_age_or_rover_span_never_when_empty():
    assert not flush_due(0, 99.0, 99.0, 10, 0.5, 1.0)
    assert flush_due(10, 0.0, 0.0, 10, 0.5, 1.0)
    assert flush_due(1, 0.5, 0.0, 10, 0.5, 1.0)
    assert flush_due(1, 0.0, 1.0, 10, 0.5, 1.0)
    assert not flush_due(9, 0.49, 0.99, 10, 0.5, 1.0)


def test_recording_id_names_rover_and_mission_start_in_utc():
    assert recording_id_for("r1", GCS0) == "r1-20260101T000000Z"


# --- bad input to the view ------------------------------------------------------------------


def test_bad_samples_are_one_line_errors_naming_the_problem(tmp_path):
    with TelemetryView("r1-x", live="none", save_path=tmp_path / "x.rrd") as view:
        with pytest.raises(ViewError, match="unknown telemetry series 'sped_mps'"):
            view.log_series(0.0, sped_mps=1.0)
        with pytest.raises(ViewError, match="speed_mps: 'fast' is not a number"):
            view.log_series(0.0, speed_mps="fast")
        with pytest.raises(ViewError, match="event level must be one of"):
            view.log_event(0.0, "loud", "x")
        with pytest.raises(ViewError, match="log_pose: every part must be a number"):
            view.log_pose(0.0, "x", 0, 0, 0, 0, 0)
    with pytest.raises(ViewError, match="cannot write") as exc:
        TelemetryView("r1-x", live="none", save_path=tmp_path)
    with pytest.raises(ViewError, match="recording id is empty"):
        TelemetryView("", live="none")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ViewError, match="cannot write") as exc:
        TelemetryView("r1-x", live="none", save_path=blocker / "sub" / "x.rrd")
    assert "\n" not in str(exc.value)


def test_poses_with_unknown_parts_are_skipped_not_drawn(tmp_path):
    path = tmp_path / "gaps.rrd"
    with TelemetryView("r1-gaps", live="none", save_path=path) as view:
        view.log_pose(0.0, None, 0.0, 0.0, 0.0, 0.0, 0.0)  # no position fix yet
        view.log_pose(0.04, 0.1, 0.0, float("nan"), 0.0, 0.0, 0.0)
        view.log_pose(0.08, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    got = rows(read_entities(path)["/world/rover"], "Transform3D:translation")
    assert [(r[0], r[2][0][0]) for r in got] == [(80_000_000, pytest.approx(0.2))]


def test_no_sink_view_accepts_everything_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with TelemetryView("r1-none", live="none") as view:
        assert not view.enabled
        view.log_pose(0.0, 0, 0, 0, 0, 0, 0)
        view.log_series(0.0, speed_mps=1.0)
        view.log_event(0.0, "info", "armed")
    assert list(tmp_path.iterdir()) == []


def test_memory_view_yields_rrd_bytes_that_rerun_reads_back(tmp_path):
    view = TelemetryView("r1-mem", live="memory")
    for i in range(50):
        view.log_series(i * 0.04, speed_mps=0.01 * i)
    data = view.memory_bytes()
    view.close()
    path = tmp_path / "mem.rrd"
    path.write_bytes(data)
    got = rows(read_entities(path)["/plots/speed/speed_mps"], "Scalars:scalars")
    assert [r[2][0] for r in got] == [0.01 * i for i in range(50)]


# --- the served web viewer (real rerun child on loopback) -----------------------------------


def pull_from_proxy(url: str, path: Path, entity: str, want_rows: int = 100) -> list:
    """Run `rerun URL --save FILE` until FILE holds ``want_rows`` rows of ``entity``."""
    cmd = [str(rerun_executable()), url, "--save", str(path), "--bind", "127.0.0.1"]
    cmd += ["--port", str(free_port())]
    saver = subprocess.Popen(cmd, env=viewer_env(os.environ), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0  # a timeout for failing, not a measured time
        while time.monotonic() < deadline:
            try:
                got = rows(read_entities(path)[entity], "Scalars:scalars")
                if len(got) >= want_rows:
                    return got
            except (OSError, KeyError, ValueError):
                pass  # not written yet, or mid-write
            time.sleep(0.1)
        raise AssertionError(f"{entity} never reached {path} through {url}")
    finally:
        saver.terminate()
        saver.wait(timeout=10)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the pulled file is still open
@pytest.mark.live
def test_served_web_viewer_answers_on_loopback_with_analytics_off(tmp_path):
    out = io.StringIO()
    view = open_view(
        "auto",
        tmp_path / "live.rrd",
        recording_id="r1-web",
        env={},  # headless: no DISPLAY
        out=out,
        viewer_extra_env={"RUST_LOG": "re_analytics=debug"},
    )
    try:
        lines = out.getvalue().splitlines()
        assert lines[0].startswith("rerun: no display") and "saving" in lines[0]
        assert lines[1] == f"rerun: web viewer at {view.url}"
        assert view.url.startswith("http://127.0.0.1:") and "notebook=true" in view.url
        for i in range(100):
            view.log_series(i * 0.04, gcs_s=gcs(i * 0.04), speed_mps=0.1 * i)
        view.flush()
        port = view.viewer.web_port
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
            assert resp.status == 200
            assert b"re_viewer" in resp.read()
        # what a viewer connecting to the served proxy receives: a second real rerun process
        # pulls the stream from it into a file
        got = pull_from_proxy(
            view.viewer.grpc_url, tmp_path / "pulled.rrd", "/plots/speed/speed_mps"
        )
        assert [r[2][0] for r in got] == [0.1 * i for i in range(100)]
        log = view.viewer.log_text()
        assert "Analytics disabled on CI" in log
        assert f"Listening for gRPC connections on 127.0.0.1:{view.viewer.grpc_port}" in log
        assert f"Hosting a web-viewer at http://127.0.0.1:{port}" in log
    finally:
        view.close()
    assert view.viewer.proc.returncode is not None
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
    got = rows(read_entities(tmp_path / "live.rrd")["/plots/speed/speed_mps"], "Scalars:scalars")
    assert len(got) == 100


@pytest.mark.live
def test_viewer_that_cannot_bind_its_port_is_a_one_line_error():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ViewError, match="rerun viewer exited with code") as exc:
            TelemetryView("r1-busy", live="web", grpc_port=port)
    assert "\n" not in str(exc.value)


def test_throughput_bench_writes_the_same_samples_batched_and_per_sample():
    from tests.bench.bench_rerun import bench_rerun_throughput

    rep = bench_rerun_throughput(mission_s=3.0)
    assert rep["same_samples"] and rep["ticks"] == 75
    assert rep["samples"] == 75 * 12 + 3 * 4  # 3 transforms + 9 series per tick, 4 slow at 1 Hz


@pytest.mark.live
def test_native_viewer_that_cannot_open_a_window_is_a_one_line_error(monkeypatch):
    # a real `rerun` native viewer child with no display: it listens, then fails on the window
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewError, match="rerun viewer exited with code") as exc:
        ViewerProcess("spawn", spawn_grace_s=20.0)
    assert "DISPLAY" in str(exc.value) and "\n" not in str(exc.value)
