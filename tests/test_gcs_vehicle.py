"""The ground station's picture of the rover from real MAVLink messages: units, the sample
time, and the dead-reckoned path against closed-form motion."""

from __future__ import annotations

import math

import pytest

from groundstation.vehicle import MAX_DR_GAP_S, VehicleState
from protocol.codec import MavCodec, dialect

CODEC = MavCodec(1, 1)


def _decoded(msg):
    """``msg`` through a real encode/decode, as the ground station receives it."""
    (out,) = MavCodec().feed(CODEC.encode(msg))
    return out


def _drive(state: VehicleState, speed_of_t, yaw_of_t, t_end: float, dt: float = 0.04) -> None:
    n = round(t_end / dt)
    for k in range(n + 1):
        t = k * dt
        ms = round(t * 1000)
        state.on_message(_decoded(dialect.MAVLink_attitude_message(ms, 0, 0, yaw_of_t(t), 0, 0, 0)))
        state.on_message(_decoded(dialect.MAVLink_sb_pendulum_message(ms, 0, 0, 0, speed_of_t(t))))


def test_straight_line_at_constant_speed_is_v_times_t():
    s = VehicleState()
    _drive(s, lambda t: 1.5, lambda t: math.radians(30), 10.0)
    assert s.distance_m == pytest.approx(15.0, abs=1e-3)
    assert s.x_m == pytest.approx(15.0 * math.cos(math.radians(30)), abs=1e-3)
    assert s.y_m == pytest.approx(15.0 * math.sin(math.radians(30)), abs=1e-3)
    assert s.top_speed_mps == pytest.approx(1.5)


def test_constant_turn_traces_the_circle_of_radius_v_over_yaw_rate():
    v, w = 1.0, 0.4  # m/s, rad/s -> radius 2.5 m, centre (0, 2.5)
    s = VehicleState()
    _drive(s, lambda t: v, lambda t: w * t, 2 * math.pi / w / 2, dt=0.02)  # half a lap
    r = v / w
    assert math.hypot(s.x_m, s.y_m - r) == pytest.approx(r, rel=5e-3)
    assert s.y_m == pytest.approx(2 * r, rel=5e-3)  # the far side of the circle


def test_a_long_telemetry_gap_is_bridged_for_at_most_the_cap():
    s = VehicleState()
    for ms in (0, 40, 3040):  # 3 s lost
        s.on_message(_decoded(dialect.MAVLink_sb_pendulum_message(ms, 0, 0, 0, 2.0)))
    assert s.distance_m == pytest.approx(2.0 * (0.04 + MAX_DR_GAP_S), abs=1e-6)


def test_heartbeat_gives_mode_and_armed_state():
    s = VehicleState()
    base = dialect.MAV_MODE_FLAG_SAFETY_ARMED | dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    hb = dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_GROUND_ROVER, 0, base, dialect.SB_FIRMWARE_MODE_ARMED, 4, 3
    )
    s.on_message(_decoded(hb), now_rx=12.5)
    assert s.armed and s.mode_name == "armed" and s.heartbeat_rx == 12.5


def test_motor_and_pack_values_are_scaled_to_si():
    s = VehicleState()
    m = dialect.MAVLink_sb_motors_message(1500, 250, -125, 0x7FFF, 240, 24815, 183, 2)
    s.on_message(_decoded(m))
    assert s.setpoint_a == pytest.approx((2.5, -1.25))
    assert s.current_a[0] is None and s.current_a[1] == pytest.approx(2.4)
    assert s.pack_v == pytest.approx(24.815) and s.pack_a == pytest.approx(1.83)
    assert s.pack_t == pytest.approx(1.5) and s.time_s == pytest.approx(1.5)
