"""The ground station's core (groundstation.station) on real downlink frames: what it shows,
that a failing part is dropped and reported while the rest goes on, and the status line."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from groundstation.app import status_line
from groundstation.session import GcsSession
from groundstation.station import DISPLAY_PERIOD_S, GroundStation, StationParts
from protocol.tlog import read_tlog
from spherebench.commands.gcs import battery_estimator, pendulum_filter

GOLDEN = Path(__file__).parent / "data" / "demo_4s.tlog"
"""The firmware core's downlink in the offline SIL (4 s of the demo scenario)."""


class RecordingView:
    """Keeps what the station shows (the interface of groundstation.rerun_view)."""

    def __init__(self) -> None:
        self.poses: list[tuple] = []
        self.series: list[tuple[float, dict]] = []
        self.events: list[tuple[float, str, str]] = []

    def log_pose(self, t, *values) -> None:
        self.poses.append((t, *values))

    def log_series(self, t, **values) -> None:
        self.series.append((t, values))

    def log_event(self, t, level, text) -> None:
        self.events.append((t, level, text))


class BrokenFilter:
    def on_message(self, msg) -> None:
        raise RuntimeError("matrix not positive definite")

    def estimate(self, t):
        return None


def _play(station: GroundStation) -> None:
    records, _ = read_tlog(GOLDEN.read_bytes())
    t0 = records[0].t_us
    for r in records:
        station.on_downlink(r.frame, (r.t_us - t0) * 1e-6)


def test_the_view_gets_samples_at_the_display_rate_of_rover_time():
    view = RecordingView()
    st = GroundStation(GcsSession(), StationParts(view=view, pendulum=pendulum_filter(),
                                                  battery=battery_estimator()))  # fmt: skip
    _play(st)
    times = [t for t, _ in view.series]
    assert all(b - a >= DISPLAY_PERIOD_S - 1e-9 for a, b in itertools.pairwise(times))
    assert len(times) >= 0.9 * (times[-1] - times[0]) / DISPLAY_PERIOD_S
    last = view.series[-1][1]
    assert {"speed_mps", "speed_ref_mps", "forward_est_deg", "pack_v", "link_quality_pct"} <= set(
        last
    )
    assert last["forward_est_deg"] == pytest.approx(last["forward_deg"], abs=1.0)


def test_a_failing_part_is_reported_once_and_dropped_while_the_rest_goes_on():
    view = RecordingView()
    st = GroundStation(GcsSession(), StationParts(view=view, pendulum=BrokenFilter()))
    _play(st)
    assert st.parts.pendulum is None and "pendulum" in st.failed_parts
    errors = [e for e in st.events if e.level == "error"]
    assert len(errors) == 1 and "pendulum estimator stopped" in errors[0].text
    assert st.vehicle.frames["SB_PENDULUM"] > 30  # telemetry still decoded
    assert st.session.link_state == "connected"
    assert view.series  # and shown


def test_the_status_line_names_link_mode_speed_and_battery():
    st = GroundStation(GcsSession(), StationParts(battery=battery_estimator()))
    _play(st)
    line = status_line(st, 4.0)
    assert line.startswith("link connected") and "m/s" in line and "SoC" in line
    assert math.isfinite(st.battery_estimate.soc)


def test_the_ground_battery_estimator_takes_the_benchs_divider_calibration(tmp_path):
    from estimator.battery_calibration import calibrate, format_calibration

    cal = calibrate(30.53, [30.393, 30.395, 30.391], "bench voltmeter")
    path = tmp_path / "divider.toml"
    path.write_text(format_calibration(cal))
    assert battery_estimator(str(path)).p.voltage_scale == pytest.approx(cal.gain)
    assert battery_estimator().p.voltage_scale == 1.0


def test_the_status_line_labels_what_is_commanded_apart_from_what_is_measured():
    from groundstation.input.base import OperatorInput

    class Stick:
        def poll(self, now_s: float) -> OperatorInput:
            return OperatorInput(0.4, -6.0, True, source="test")

    st = GroundStation(GcsSession(), StationParts(battery=battery_estimator()))
    st.parts.input = Stick()
    _play(st)
    st.step(4.0)
    line = status_line(st, 4.0, "twin")
    assert line.startswith("cmd +0.40 m/s steer -6 deg dead-man ON | link connected")
    assert "endpoint twin" in line and "| meas " in line and "pendulum fwd" in line
    assert "SoC" in line


def test_events_carry_utc_and_the_rovers_own_time_beside_the_ground_clock():
    wall0 = 1_767_225_600.0  # 2026-01-01T00:00:00Z
    st = GroundStation(GcsSession(), StationParts(wall_us=lambda now: round((wall0 + now) * 1e6)))
    _play(st)
    ev = st.summary()["events"]
    assert ev and all(
        e["utc"].startswith("2026-01-01T00:00:") and e["utc"].endswith("Z") for e in ev
    )
    timed = [e for e in ev if e["rover_time_s"] is not None]
    assert timed and all(0.0 <= e["rover_time_s"] < 60.0 for e in timed)
