"""A mission log as a PNG a person can read at a glance: the dead-reckoned path, speed and
lateral angle against their references, and the pack.

The log is read back (protocol.mission_log) and its downlink decoded through the same
``VehicleState`` the ground station used live, so the plot shows what the operator saw.
"""

from __future__ import annotations

import math
from pathlib import Path

from groundstation.vehicle import VehicleState
from protocol.codec import ROVER_SYSTEM_ID, MavCodec
from protocol.mission_log import MissionLog

COLUMNS = (
    "t", "x", "y", "speed", "speed_ref", "lateral", "lateral_ref", "pack_v", "i1", "i2",
    "lateral_joint",
)  # fmt: skip


def mission_series(log: MissionLog) -> dict[str, list[float]]:
    """Per SB_PENDULUM sample of the downlink: rover time (s), position (m), speed and its
    reference (m/s), the pendulum's world-frame lateral angle, the lateral joint's reference
    and the joint itself (deg), pack voltage (V), motor current setpoints (A); NaN where a
    value has not arrived yet."""
    state, codec = VehicleState(), MavCodec()
    out: dict[str, list[float]] = {k: [] for k in COLUMNS}
    nan = math.nan
    for rec in log.downlink:
        for msg in codec.feed(rec.frame):
            if msg.get_srcSystem() != ROVER_SYSTEM_ID:
                continue
            state.on_message(msg)
            if msg.get_type() != "SB_PENDULUM":
                continue
            sp = state.setpoint_a or (nan, nan)
            row = (
                state.time_s, state.x_m, state.y_m, state.speed_mps,
                _or_nan(state.speed_ref_mps), math.degrees(state.lateral_rad or 0.0),
                math.degrees(state.lateral_ref_rad) if state.lateral_ref_rad is not None else nan,
                _or_nan(state.pack_v), sp[0], sp[1],
                math.degrees(state.lateral_joint_rad) if state.lateral_joint_rad is not None
                else nan,
            )  # fmt: skip
            for k, v in zip(COLUMNS, row, strict=True):
                out[k].append(float(v) if v is not None else nan)
    return out


def _or_nan(v: float | None) -> float:
    return math.nan if v is None else v


def plot_mission(log_path: str | Path, png_path: str | Path, title: str = "") -> Path:
    """Write the four-panel plot of ``log_path`` to ``png_path``; returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = MissionLog.open(log_path, require_sidecar=False)
    s = mission_series(log)
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    a = ax[0][0]
    a.plot(s["x"], s["y"], color="tab:orange")
    terrain = ((log.meta or {}).get("scenario") or {}).get("fields", {}).get("terrain", {})
    if terrain.get("kind") == "ramp":
        x0 = terrain["ramp_start"]
        a.axvspan(x0, x0 + terrain["ramp_length"], color="tab:brown", alpha=0.15, label="ramp")
        a.legend(loc="best")
    a.set(xlabel="x (m)", ylabel="y (m)", title="path (dead-reckoned on the ground)")
    a.set_aspect("equal", adjustable="datalim")
    a = ax[0][1]
    a.plot(s["t"], s["speed_ref"], label="reference", color="tab:gray")
    a.plot(s["t"], s["speed"], label="measured", color="tab:blue")
    a.set(xlabel="rover time (s)", ylabel="speed (m/s)", title="speed")
    a.legend(loc="best")
    a = ax[1][0]
    # like against like: the joint's reference against the joint (encoders); the pendulum's
    # world-frame lean (what the slope and the turn add) beside them, dashed
    a.plot(s["t"], s["lateral_ref"], label="joint reference", color="tab:gray")
    a.plot(s["t"], s["lateral_joint"], label="joint (encoders)", color="tab:green")
    a.plot(s["t"], s["lateral"], label="pendulum, world frame", color="tab:olive", ls="--", lw=0.8)
    a.set(xlabel="rover time (s)", ylabel="deg", title="lateral")
    a.legend(loc="best")
    a = ax[1][1]
    a.plot(s["t"], s["i1"], label="motor 1 setpoint", color="tab:red", lw=0.8)
    a.plot(s["t"], s["i2"], label="motor 2 setpoint", color="tab:purple", lw=0.8)
    a.set(xlabel="rover time (s)", ylabel="A", title="motors and pack")
    b = a.twinx()
    b.plot(s["t"], s["pack_v"], color="black", lw=1.0, label="pack voltage (right)")
    b.set_ylabel("pack (V)")
    lines = a.get_lines() + b.get_lines()
    b.legend(lines, [ln.get_label() for ln in lines], loc="upper left", framealpha=0.9)  # on top
    fig.suptitle(title or f"mission {Path(log_path).name}")
    fig.tight_layout()
    png = Path(png_path)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
