"""Rerun telemetry for the ground station: one recording stream, batched columns, a viewer.

``open_view(mode, save_path, recording_id=...)`` decides from the environment: with a display
(``DISPLAY`` / ``WAYLAND_DISPLAY``) it spawns the native viewer, without one it serves the web
viewer on 127.0.0.1 and prints the URL; ``save_path`` also writes an ``.rrd``. Either way it
prints the decision in one line. The returned ``TelemetryView`` takes plain numbers (SI; angles
in rad unless the name says deg) with the rover's sample time ``t_s`` (s since firmware boot)
and, where known, the ground receive time ``gcs_s`` (s since 1970)::

    view = open_view("auto", "out/mission.rrd", recording_id=recording_id_for("r1", t0))
    view.log_pose(t, x, y, heading, pitch, fwd, lat, gcs_s=now)
    view.log_series(t, gcs_s=now, speed_ref_mps=0.5, speed_mps=0.48, soc_pct=87.0)
    view.log_event(t, "warn", "link lost", gcs_s=now)
    view.close()

Samples are buffered and sent with ``send_columns`` (every ``max_batch`` samples, every
``max_age_s`` of wall time, every ``max_span_s`` of rover time, and on ``close``), so a
60-minute mission replays in seconds (``tests/bench/bench_rerun.py``).

Analytics: in rerun 0.41 the native viewer and the web-viewer server skip analytics when the
environment variable ``CI`` is set (unless ``FORCE_RERUN_ANALYTICS`` is), and the browser-side
viewer skips them in notebook mode (``?notebook=true``). The viewer therefore runs as a child
process (the ``rerun`` CLI from rerun-sdk) with ``CI=1`` and without ``FORCE_RERUN_ANALYTICS``
in *its* environment, and the printed web URL carries ``notebook=true``; this process's own
environment is never changed. Nothing is served on other than 127.0.0.1.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import rerun as rr

from groundstation import rerun_blueprint as bp

# re-exported, so a caller needs only this module
from groundstation.rerun_blueprint import MODES as MODES
from groundstation.rerun_blueprint import ViewDecision as ViewDecision
from groundstation.rerun_blueprint import ViewError as ViewError
from groundstation.rerun_blueprint import decide_view as decide_view
from groundstation.rerun_blueprint import has_display as has_display
from groundstation.rerun_blueprint import recording_id_for as recording_id_for
from groundstation.rerun_blueprint import viewer_env as viewer_env
from groundstation.rerun_blueprint import web_viewer_url as web_viewer_url
from groundstation.rerun_viewer import SPAWN_GRACE_S as SPAWN_GRACE_S
from groundstation.rerun_viewer import ViewerProcess as ViewerProcess
from groundstation.rerun_viewer import free_port as free_port
from groundstation.rerun_viewer import rerun_executable as rerun_executable
from hardware import rover as hw

APPLICATION_ID = "spherebench"
PATH_COLOR = (240, 160, 0)


def _dur(seconds: Any) -> np.ndarray:
    return bp.seconds_to_ns(seconds).astype("timedelta64[ns]")


def _stamp(seconds: Any) -> np.ndarray:
    return bp.seconds_to_ns(seconds).astype("datetime64[ns]")


class TelemetryView:
    """The ground station's Rerun recording: 3D pose, scalar series and an event log.

    One explicit ``rr.RecordingStream`` (application id ``spherebench``, the caller's recording
    id), two timelines (``rover_time``, ``gcs_time``), the blueprint sent with it. Use
    ``open_view`` to pick the sinks from the environment; construct directly to force them.
    """

    def __init__(
        self,
        recording_id: str,
        *,
        live: str = "none",
        save_path: str | Path | None = None,
        max_batch: int = 4096,
        max_age_s: float = 0.5,
        max_span_s: float = 30.0,
        path_dt_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        viewer: ViewerProcess | None = None,
        grpc_port: int | None = None,
        web_port: int | None = None,
        viewer_extra_env: Mapping[str, str] | None = None,
    ) -> None:
        """Open the stream. ``live``: spawn | web | none | memory. Batches go out every
        ``max_batch`` samples, ``max_age_s`` s of wall time (``clock``) or ``max_span_s`` s of
        rover time; the path grows in steps of ``path_dt_s`` s of rover time. Viewer ports
        default to free ones."""
        if live not in ("spawn", "web", "none", "memory"):
            raise ViewError(f"live sink must be spawn, web, none or memory, got {live!r}")
        if not recording_id:
            raise ViewError("rerun recording id is empty; give rover and mission start")
        self.recording_id = recording_id
        self.live = live
        self.save_path = Path(save_path) if save_path is not None else None
        self.max_batch, self.max_age_s, self.max_span_s = max_batch, max_age_s, max_span_s
        self.path_dt_s = path_dt_s
        self._clock = clock
        self.viewer = viewer
        self.enabled = live != "none" or self.save_path is not None
        self._series = {s.key: bp.ColumnBuffer(1) for s in bp.SERIES}
        self._pose = bp.ColumnBuffer(6)
        self._trace = bp.PathTrace()
        self._buffered = 0
        self._first_t = math.nan
        self._last_flush = clock()
        self._memory: Any = None
        self._closed = False
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        if not self.enabled:
            return
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        blueprint = bp.build_blueprint()
        if live in ("spawn", "web") and self.viewer is None:
            self.viewer = ViewerProcess(live, grpc_port, web_port, viewer_extra_env)
        sinks: list[Any] = []
        if self.viewer is not None:
            sinks.append(rr.GrpcSink(self.viewer.grpc_url))
        if self.save_path is not None:
            try:
                if self.save_path.is_dir():
                    raise IsADirectoryError("it is a directory")
                self.save_path.parent.mkdir(parents=True, exist_ok=True)
                sinks.append(rr.FileSink(self.save_path))
            except (OSError, ValueError) as exc:
                self.close()
                raise ViewError(
                    f"cannot write {self.save_path}: {exc}; pick another --save"
                ) from None
        if live == "memory":
            self._memory = self.rec.memory_recording()
        else:
            self.rec.set_sinks(*sinks, default_blueprint=blueprint)
        if self.viewer is not None:
            self.rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._log_static()

    @property
    def url(self) -> str | None:
        """The web viewer's URL when serving one, else None."""
        return self.viewer.url if self.viewer is not None else None

    def _log_static(self) -> None:
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        m = bp.shell_meridians(hw.SHELL_RADIUS_M)
        rec.log(
            bp.SHELL_PATH,
            rr.LineStrips3D(m, colors=[(220, 40, 40), (120, 170, 230), (120, 170, 230)]),
            static=True,
        )
        rec.log(
            f"{bp.PENDULUM_PATH}/rod",
            rr.LineStrips3D(
                [[(0.0, 0.0, 0.0), (0.0, 0.0, -hw.PENDULUM_COM_M)]], colors=[(90, 90, 90)]
            ),
            static=True,
        )
        rec.log(
            f"{bp.PENDULUM_PATH}/mass",
            rr.Boxes3D(
                centers=[(0.0, 0.0, -hw.PENDULUM_COM_M)],
                half_sizes=[bp.PENDULUM_BOX_HALF_M],
                colors=[(80, 80, 95)],
                fill_mode="solid",
            ),
            static=True,
        )
        for s in bp.SERIES:
            rec.log(s.path, rr.SeriesLines(names=s.label, colors=[s.color]), static=True)

    # --- logging API (values in, nothing back) ---

    def _note_time(self, t_s: float, n: int = 1) -> None:
        if self._buffered == 0:
            self._first_t = t_s
        self._buffered += n

    def log_pose(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        heading_rad: float,
        shell_pitch_rad: float,
        pendulum_forward_rad: float,
        pendulum_lateral_rad: float,
        *,
        gcs_s: float | None = None,
    ) -> None:
        """The rover at rover time ``t_s`` (s): position (m), heading about z, shell roll about
        the lateral axis (rolled distance / R), pendulum forward and lateral angles (rad).
        A pose with a None or non-finite part is skipped: it cannot be drawn."""
        if not self.enabled:
            return
        vals = (x_m, y_m, heading_rad, shell_pitch_rad, pendulum_forward_rad, pendulum_lateral_rad)
        try:
            if not all(math.isfinite(v) for v in (t_s, *vals)):
                return
        except TypeError:
            if t_s is not None and all(v is not None for v in vals):
                raise ViewError(f"log_pose: every part must be a number, got {vals!r}") from None
            return
        g = math.nan if gcs_s is None else float(gcs_s)
        p = self._pose
        p.t.append(float(t_s))
        p.g.append(g)
        p.v.append(vals)
        self._trace.add(float(x_m), float(y_m), float(t_s), g)
        self._note_time(t_s)
        self._maybe_flush(t_s)

    def log_series(self, t_s: float, *, gcs_s: float | None = None, **values: float | None) -> None:
        """Scalar samples at rover time ``t_s`` (s), by name (see ``rerun_blueprint.SERIES``:
        speed_ref_mps, speed_mps, lateral_ref_deg, lateral_deg, lateral_est_deg, forward_deg,
        forward_est_deg, current1_a, current2_a, pack_v, soc_pct, remaining_min,
        link_quality_pct). None or NaN values are skipped."""
        if not self.enabled:
            return
        g = math.nan if gcs_s is None else float(gcs_s)
        t = float(t_s)
        n = 0
        series, isfinite = self._series, math.isfinite
        for key, value in values.items():
            col = series.get(key)
            if col is None:
                raise ViewError(
                    f"unknown telemetry series {key!r}; known: {', '.join(bp.SERIES_BY_KEY)}"
                )
            if value is None:
                continue
            try:
                if not isfinite(value):
                    continue
            except TypeError:
                raise ViewError(f"telemetry series {key}: {value!r} is not a number") from None
            col.t.append(t)
            col.g.append(g)
            col.v.append((value,))
            n += 1
        if n:
            self._note_time(t, n)
            self._maybe_flush(t)

    def log_event(self, t_s: float, level: str, text: str, *, gcs_s: float | None = None) -> None:
        """A line in the event log at rover time ``t_s`` (s); ``level``: trace | debug | info |
        warn | error | critical. Sent at once (events are rare)."""
        lvl = bp.level_name(level)
        if not self.enabled:
            return
        self._set_time(float(t_s), gcs_s)
        self.rec.log(bp.EVENTS_PATH, rr.TextLog(text, level=lvl))

    def _set_time(self, t_s: float, gcs_s: float | None) -> None:
        self.rec.set_time(bp.ROVER_TIMELINE, duration=_dur(t_s))
        if gcs_s is None:
            self.rec.disable_timeline(bp.GCS_TIMELINE)
        else:
            self.rec.set_time(bp.GCS_TIMELINE, timestamp=_stamp(gcs_s))

    # --- batching ---

    def _maybe_flush(self, t_s: float) -> None:
        span = t_s - self._first_t if math.isfinite(self._first_t) else 0.0
        age = self._clock() - self._last_flush
        if bp.flush_due(self._buffered, age, span, self.max_batch, self.max_age_s, self.max_span_s):
            self.flush()

    def _send(
        self, path: str, t: np.ndarray, g: np.ndarray, columns: Callable[[np.ndarray], Any]
    ) -> None:
        known = np.isfinite(g)
        for mask in (known, ~known):
            if not mask.any():
                continue
            idx = [rr.TimeColumn(bp.ROVER_TIMELINE, duration=_dur(t[mask]))]
            if mask is known:
                idx.append(rr.TimeColumn(bp.GCS_TIMELINE, timestamp=_stamp(g[mask])))
            self.rec.send_columns(path, indexes=idx, columns=columns(mask))

    def flush(self) -> None:
        """Send everything buffered now (the stream's own batcher then writes it out)."""
        if not self.enabled or self._closed:
            return
        for s in bp.SERIES:
            col = self._series[s.key]
            if len(col):
                t, g, v = col.take()
                self._send(s.path, t, g, lambda m, v=v: rr.Scalars.columns(scalars=v[m, 0]))
        if len(self._pose):
            t, g, v = self._pose.take()
            x, y, head, pitch, fwd, lat = v.T
            xyz = np.stack([x, y, np.full_like(x, hw.SHELL_RADIUS_M)], axis=-1)
            q_yaw, q_roll, q_pend = (
                bp.quat_yaw(head),
                bp.quat_roll_forward(pitch),
                bp.quat_pendulum(fwd, lat),
            )
            self._send(
                bp.ROVER_PATH,
                t,
                g,
                lambda m: rr.Transform3D.columns(translation=xyz[m], quaternion=q_yaw[m]),
            )
            self._send(bp.SHELL_PATH, t, g, lambda m: rr.Transform3D.columns(quaternion=q_roll[m]))
            self._send(bp.PENDULUM_PATH, t, g,
                       lambda m: rr.Transform3D.columns(quaternion=q_pend[m]))  # fmt: skip
        for up in self._trace.take_updates(self.path_dt_s):
            strips = [np.column_stack([p, np.zeros(len(p))]) for p in up.strips]
            self._send(bp.PathTrace.segment_path(up.index), up.t_s, up.gcs_s,
                       lambda m, s=strips: rr.LineStrips3D.columns(
                           strips=[x for x, k in zip(s, m, strict=True) if k],
                           colors=[PATH_COLOR] * int(m.sum())))  # fmt: skip
        self._buffered = 0
        self._first_t = math.nan
        self._last_flush = self._clock()

    def memory_bytes(self) -> bytes:
        """The recording so far as .rrd bytes (``memory`` sink only)."""
        if self._memory is None:
            raise ViewError("memory_bytes() needs a view opened with live='memory'")
        self.flush()
        self.rec.flush()
        return bytes(self._memory.drain_as_bytes())

    def close(self) -> None:
        """Flush and finalize the sinks (the .rrd footer), stop a served web viewer."""
        if self._closed:
            return
        if self.enabled:
            self.flush()
            self.rec.flush()
            if self._memory is None:
                self.rec.disconnect()
        self._closed = True
        if self.viewer is not None:
            self.viewer.close()

    def __enter__(self) -> TelemetryView:
        """Context manager: ``close`` on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the view."""
        self.close()


def open_view(
    mode: str = "auto",
    save_path: str | Path | None = None,
    *,
    recording_id: str,
    env: Mapping[str, str] | None = None,
    out: IO[str] | None = None,
    **kwargs: Any,
) -> TelemetryView:
    """Decide the sinks from ``mode`` and the environment, print the decision (and the web URL)
    as one line each on ``out`` (stderr by default), and open the view."""
    decision = decide_view(mode, os.environ if env is None else env, save_path)
    stream = sys.stderr if out is None else out
    view = TelemetryView(recording_id, live=decision.live, save_path=decision.save_path, **kwargs)
    print(decision.line, file=stream)
    if view.url:
        print(f"rerun: web viewer at {view.url}", file=stream)
        v = view.viewer
        if v is not None and v.web_port is not None:
            print(ssh_tunnel_hint(v.web_port, v.grpc_port), file=stream)
    if decision.save_path is not None and decision.live in ("web", "none"):
        print(
            f"rerun: afterwards, on a machine with a display: rerun {decision.save_path}",
            file=stream,
        )
    return view


def ssh_tunnel_hint(web_port: int, grpc_port: int, user_host: str | None = None) -> str:
    """One line: how to reach the web viewer (its page on ``web_port`` and its gRPC proxy on
    ``grpc_port``, both on 127.0.0.1 here) from another machine over SSH. ``user_host``
    defaults to this user at this host."""
    import getpass
    import socket

    if user_host is None:
        user_host = f"{getpass.getuser()}@{socket.gethostname()}"
    return (
        f"rerun: from a laptop: ssh -N -L {web_port}:127.0.0.1:{web_port} "
        f"-L {grpc_port}:127.0.0.1:{grpc_port} {user_host}, then open the URL above there"
    )
