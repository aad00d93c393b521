"""The pure half of the Rerun telemetry: layout, series, blueprint, geometry, decisions, buffers.

No recording stream, no I/O, no clock: ``groundstation.rerun_view`` sends what this builds.

Entity tree (world frame x forward, y left, z up, metres):

- ``world/rover``: translation (x, y, R) and heading about z; not rolling.
- ``world/rover/shell``: the shell's roll about the rover's lateral (+y) axis; three great
  circles, one red, so the rotation is visible.
- ``world/rover/pendulum``: forward angle about -y then lateral angle about +x (the joint axes
  of ``sim/models/rover.xml``); a rod and the pendulum box at its centre of mass.
- ``world/path/seg_NNNN``: the travelled path on the ground, in segments (see ``PathTrace``).
- ``plots/<group>/<series>``: one scalar series each (``SERIES``), grouped one plot per group.
- ``events``: the text log.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import numpy as np
import rerun.blueprint as rrb

from groundstation.rerun_modes import MODES as VIEWER_MODES
from hardware.rover import SHELL_RADIUS_M

PENDULUM_BOX_HALF_M = (0.09, 0.07, 0.05)
"""Half sizes of the pendulum mass box, m (rover.xml ``pendulum_mass``)."""

ROVER_TIMELINE = "rover_time"
"""Duration timeline: the rover's sample time, s since firmware boot (``time_boot_ms``)."""
GCS_TIMELINE = "gcs_time"
"""Timestamp timeline: ground-station receive wall time, s since 1970."""

ROVER_PATH = "world/rover"
SHELL_PATH = "world/rover/shell"
PENDULUM_PATH = "world/rover/pendulum"
PATH_PREFIX = "world/path"
EVENTS_PATH = "events"
MODES = VIEWER_MODES


class ViewError(ValueError):
    """A telemetry view that cannot be opened or fed; the message is one line with the fix."""


@dataclass(frozen=True)
class Series:
    """One plotted scalar: its keyword in ``log_series``, its entity, legend label and colour."""

    key: str
    group: str
    label: str
    color: tuple[int, int, int]

    @property
    def path(self) -> str:
        """Entity path of the series, ``plots/<group>/<key>``."""
        return f"plots/{self.group}/{self.key}"


@dataclass(frozen=True)
class Plot:
    """One time-series view: the group it shows and its title (with the unit)."""

    group: str
    title: str


PLOTS: tuple[Plot, ...] = (
    Plot("speed", "Speed (m/s)"),
    Plot("lateral", "Lateral pendulum angle (deg)"),
    Plot("forward", "Forward pendulum angle (deg)"),
    Plot("current", "Motor currents (A)"),
    Plot("voltage", "Pack voltage (V)"),
    Plot("soc", "State of charge (%)"),
    Plot("remaining", "Remaining time (min)"),
    Plot("link", "Link quality (%)"),
)

_REF = (150, 150, 150)
_MEAS = (31, 119, 180)
_EST = (255, 127, 14)
SERIES: tuple[Series, ...] = (
    Series("speed_ref_mps", "speed", "reference", _REF),
    Series("speed_mps", "speed", "measured", _MEAS),
    Series("lateral_ref_deg", "lateral", "reference", _REF),
    Series("lateral_deg", "lateral", "measured (firmware)", _MEAS),
    Series("lateral_est_deg", "lateral", "estimated (ground)", _EST),
    Series("forward_deg", "forward", "measured (firmware)", _MEAS),
    Series("forward_est_deg", "forward", "estimated (ground)", _EST),
    Series("current1_a", "current", "motor 1", _MEAS),
    Series("current2_a", "current", "motor 2", _EST),
    Series("pack_v", "voltage", "pack", _MEAS),
    Series("soc_pct", "soc", "SoC", _MEAS),
    Series("remaining_min", "remaining", "at present draw", _MEAS),
    Series("link_quality_pct", "link", "link quality", _MEAS),
)
SERIES_BY_KEY: dict[str, Series] = {s.key: s for s in SERIES}


def build_blueprint() -> rrb.Blueprint:
    """The ground station's layout: 3D view and event log on the left, a grid of plots right."""
    scene = rrb.Vertical(
        rrb.Spatial3DView(
            name="Rover", origin="/world", line_grid=rrb.LineGrid3D(visible=True, spacing=1.0)
        ),
        rrb.TextLogView(name="Events", origin=f"/{EVENTS_PATH}"),
        row_shares=[3.0, 1.0],
    )
    plots = rrb.Grid(
        *[rrb.TimeSeriesView(name=p.title, origin=f"/plots/{p.group}") for p in PLOTS],
        grid_columns=2,
    )
    return rrb.Blueprint(rrb.Horizontal(scene, plots, column_shares=[1.0, 1.2]))


# --- geometry (quaternions are [x, y, z, w], as Rerun takes them) ---------------------------


def quat_yaw(heading_rad: np.ndarray) -> np.ndarray:
    """Rotations about +z by ``heading_rad`` (rad, positive turns +x towards +y); shape (n, 4)."""
    h = 0.5 * np.asarray(heading_rad, dtype=np.float64)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


def quat_roll_forward(pitch_rad: np.ndarray) -> np.ndarray:
    """Shell roll about +y by ``pitch_rad`` (rad; positive = rolled forward, distance / R)."""
    p = 0.5 * np.asarray(pitch_rad, dtype=np.float64)
    z = np.zeros_like(p)
    return np.stack([z, np.sin(p), z, np.cos(p)], axis=-1)


def quat_pendulum(forward_rad: np.ndarray, lateral_rad: np.ndarray) -> np.ndarray:
    """Pendulum attitude: ``forward_rad`` about -y, then ``lateral_rad`` about +x (rad).

    The product R_-y(forward) R_x(lateral), written out: a point hanging at (0, 0, -l) goes to
    (l cos(lat) sin(fwd), l sin(lat), -l cos(lat) cos(fwd)), so positive forward swings the
    pendulum towards +x and positive lateral towards +y (docs/twin.md conventions).
    """
    f = 0.5 * np.asarray(forward_rad, dtype=np.float64)
    lat = 0.5 * np.asarray(lateral_rad, dtype=np.float64)
    cf, sf, cl, sl = np.cos(f), np.sin(f), np.cos(lat), np.sin(lat)
    return np.stack([cf * sl, -sf * cl, sf * sl, cf * cl], axis=-1)


def shell_meridians(radius_m: float = SHELL_RADIUS_M, n: int = 49) -> list[np.ndarray]:
    """Three great circles of the shell (in the xz, yz and xy planes), ``n`` points each, m."""
    a = np.linspace(0.0, 2.0 * math.pi, n)
    c, s, z = radius_m * np.cos(a), radius_m * np.sin(a), np.zeros_like(a)
    return [np.stack(v, axis=-1) for v in ((c, z, s), (z, c, s), (c, s, z))]


@dataclass(frozen=True)
class PathUpdate:
    """Rows to send for one path segment: row k is the segment up to a point, at its time."""

    index: int
    t_s: np.ndarray
    gcs_s: np.ndarray
    strips: list[np.ndarray]


class PathTrace:
    """The travelled path, decimated and split into segments so each update stays small.

    A point is kept when it is at least ``spacing_m`` from the last kept one; whenever the kept
    points reach ``max_points`` the spacing doubles, so a mission of any length stays bounded.
    Points go into segments of ``segment_points``; each new segment starts with the previous
    one's last point so the drawn line is continuous. Only the open segment grows, so an update
    re-sends at most ``segment_points`` points per row instead of the whole path.
    """

    def __init__(
        self, spacing_m: float = 0.05, segment_points: int = 500, max_points: int = 20_000
    ) -> None:
        """Empty trace; ``spacing_m`` in m, the two counts in points."""
        if spacing_m <= 0 or segment_points < 2 or max_points < 2:
            raise ValueError(
                "PathTrace: spacing_m must be > 0 m and the point counts >= 2, "
                f"got {spacing_m}, {segment_points}, {max_points}"
            )
        self.spacing_m = spacing_m
        self.segment_points = segment_points
        self.max_points = max_points
        self.segments: list[list[tuple[float, float]]] = []
        self.times: list[list[tuple[float, float]]] = []  # (rover s, gcs s or NaN) per point
        self.kept = 0
        self._sent: dict[int, int] = {}  # segment -> points already sent

    def add(self, x_m: float, y_m: float, t_s: float = 0.0, gcs_s: float = math.nan) -> bool:
        """Offer a position (m) at rover time ``t_s`` (s); returns True when it was kept."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return False
        if self.segments:
            lx, ly = self.segments[-1][-1]
            if math.hypot(x_m - lx, y_m - ly) < self.spacing_m:
                return False
        if not self.segments or len(self.segments[-1]) >= self.segment_points:
            carry = bool(self.segments)
            self.segments.append([self.segments[-1][-1]] if carry else [])
            self.times.append([self.times[-1][-1]] if carry else [])
            self._sent[len(self.segments) - 1] = 1 if carry else 0
        self.segments[-1].append((x_m, y_m))
        self.times[-1].append((t_s, gcs_s))
        self.kept += 1
        if self.kept >= self.max_points:
            self.spacing_m *= 2.0
            self.max_points *= 2
        return True

    def take_updates(self, min_dt_s: float = 1.0) -> list[PathUpdate]:
        """What changed since the last call, as rows: one per ``min_dt_s`` s of rover time and
        always the newest point, so the path grows in the viewer as the timeline plays."""
        out = []
        for i, sent in sorted(self._sent.items()):
            n = len(self.segments[i])
            if n <= sent:
                continue
            ends, last_t = [], -math.inf
            for k in range(sent, n):
                if self.times[i][k][0] - last_t >= min_dt_s or k == n - 1:
                    ends.append(k)
                    last_t = self.times[i][k][0]
            pts = np.asarray(self.segments[i], dtype=np.float64)
            t = np.asarray([self.times[i][k] for k in ends], dtype=np.float64)
            out.append(PathUpdate(i, t[:, 0], t[:, 1], [pts[: k + 1] for k in ends]))
            self._sent[i] = n
        for i in [j for j in self._sent if j < len(self.segments) - 1]:
            del self._sent[i]  # closed and sent
        return out

    @staticmethod
    def segment_path(index: int) -> str:
        """Entity path of segment ``index``."""
        return f"{PATH_PREFIX}/seg_{index:04d}"


# --- pure decisions -------------------------------------------------------------------------


def has_display(env: Mapping[str, str], platform: str = sys.platform) -> bool:
    """True when a native window can open: macOS/Windows, or DISPLAY / WAYLAND_DISPLAY set."""
    if platform == "darwin" or platform.startswith("win"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


@dataclass(frozen=True)
class ViewDecision:
    """Where the telemetry goes: ``live`` is spawn | web | none | memory; ``line`` says why."""

    live: str
    save_path: Path | None
    line: str


def decide_view(
    mode: str,
    env: Mapping[str, str],
    save_path: str | Path | None = None,
    platform: str = sys.platform,
) -> ViewDecision:
    """Resolve ``mode`` (auto | spawn | web | none | memory) against the environment ``env``."""
    if mode not in MODES:
        raise ViewError(f"rerun view mode must be one of {', '.join(MODES)}, got {mode!r}")
    path = Path(save_path) if save_path is not None else None
    if path is not None and path.suffix != ".rrd":
        raise ViewError(f"--save must name an .rrd file, got {str(path)!r}")
    if mode == "memory" and path is not None:
        raise ViewError("rerun view mode 'memory' keeps the recording in memory; drop --save")
    if mode == "spawn" and not has_display(env, platform):
        raise ViewError(
            "cannot spawn the Rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); "
            "use the web viewer or --save FILE.rrd"
        )
    live = mode
    if mode == "auto":
        live = "spawn" if has_display(env, platform) else "web"
    if live == "spawn":
        if mode == "auto":
            why = "display found"
            for k in ("WAYLAND_DISPLAY", "DISPLAY"):
                if env.get(k):
                    why = f"display found ({k}={env[k]})"
        else:
            why = "asked for"
        head = f"rerun: {why}: spawning the native viewer"
    elif live == "web":
        why = "no display (DISPLAY/WAYLAND_DISPLAY unset)" if mode == "auto" else "asked for"
        head = f"rerun: {why}: serving the web viewer on 127.0.0.1"
    elif live == "memory":
        head = "rerun: recording to memory"
    else:
        head = "rerun: no viewer"
    tail = f"; saving {path}" if path is not None else ""
    return ViewDecision(live, path, head + tail)


def viewer_env(base: Mapping[str, str]) -> dict[str, str]:
    """The environment for a viewer child process: ``base`` with Rerun's analytics off."""
    env = {k: v for k, v in base.items() if k != "FORCE_RERUN_ANALYTICS"}
    env["CI"] = "1"  # rerun 0.41 re_analytics: no analytics pipeline when CI is set
    env["RERUN_APP_ONLY"] = "true"  # as rerun.spawn(): the viewer is only an app here
    return env


def web_viewer_url(web_port: int, grpc_port: int) -> str:
    """URL of the served web viewer connected to our gRPC proxy, notebook mode (no analytics)."""
    proxy = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return f"http://127.0.0.1:{web_port}/?url={proxy}&notebook=true"


def recording_id_for(rover: str, mission_start_unix_s: float) -> str:
    """Recording id from the rover name and mission start (s since 1970): r1-20260101T000000Z."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(mission_start_unix_s))
    return f"{rover}-{stamp}"


def flush_due(
    n_buffered: int,
    wall_age_s: float,
    rover_span_s: float,
    max_batch: int,
    max_age_s: float,
    max_span_s: float,
) -> bool:
    """Whether buffered samples should go out: count, wall age (s) or rover-time span (s)."""
    if n_buffered <= 0:
        return False
    return n_buffered >= max_batch or wall_age_s >= max_age_s or rover_span_s >= max_span_s


# --- buffering -----------------------------------------------------------------------------

LEVELS = {
    "trace": "TRACE",
    "debug": "DEBUG",
    "info": "INFO",
    "warn": "WARN",
    "warning": "WARN",
    "error": "ERROR",
    "critical": "CRITICAL",
}


def level_name(level: str) -> str:
    """Rerun's TextLog level for ``level`` (trace | debug | info | warn[ing] | error | critical)."""
    lvl = LEVELS.get(level.lower()) if isinstance(level, str) else None
    if lvl is None:
        raise ViewError(f"event level must be one of {', '.join(LEVELS)}, got {level!r}")
    return lvl


def seconds_to_ns(seconds: float | np.ndarray) -> np.ndarray:
    """Seconds to integer ns, rounded (not truncated: 8.04 s is 8_040_000_000 ns, not ..._999)."""
    return np.round(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)


class ColumnBuffer:
    """Buffered rows of one entity: rover time, gcs time (NaN = unknown) and value columns."""

    def __init__(self, width: int) -> None:
        """Empty buffer of ``width`` values per row."""
        self.t: list[float] = []
        self.g: list[float] = []
        self.v: list[tuple[float, ...]] = []
        self.width = width

    def __len__(self) -> int:
        """Rows buffered."""
        return len(self.t)

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rover times (s), gcs times (s, NaN = unknown) and values (rows x width); empties."""
        t, g = np.asarray(self.t), np.asarray(self.g)
        v = np.asarray(self.v, dtype=np.float64).reshape(len(self.t), self.width)
        self.t, self.g, self.v = [], [], []
        return t, g, v
