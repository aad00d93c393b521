"""``spherebench bench soak``: a long full-speed mission through lossy radio, and the stop after.

The twin (``soak_full_speed``: C firmware in the loop, 2.5 m/s cruising with turns both ways)
flies ``--minutes`` of simulated time behind the NRF24 model at 10 % bursty loss, then the link
is cut at full speed and the run goes on until the failsafe has stopped and disarmed the rover.
The far side of the radio is the real ground-station core, not a stand-in: the bridge's own
frame filters (``bridge.frames.FrameFilter``, whole samples up, a stream down), the
``GroundStation`` with its ``GcsSession`` flying the mission as a script (``ScriptInput``:
HEARTBEAT, arm command, MANUAL_CONTROL at 25 Hz), the battery estimator and the mission log
(``MissionLogWriter``, a real file).

Lockstep, not Zenoh-paced: live, the ground station's clocks (25 Hz commands, 3.5 s link
loss, 10 s battery debounce) are wall-clock; compressed into a CI-length run they would shrink
against the rover's 0.5 s failsafe. In lockstep both share one simulated clock, exact at any
speed (docs/faults.md). ``--rate X`` paces it at X times real time (0: flat out).

Figures: ``memory_growth_pct`` (the process's resident set, VmRSS, median of the last three
samples against the median of the first three after warm-up), ``frames_lost_unmodelled``
(rover frames the radio model delivered whole but the ground never decoded: must be 0; frames
the model lost, by a dropped write or a MAX_RT packet, are counted apart), and the stop after
the cut: ``failsafe_stop_s`` (cut to the first instant the rover is still, |speed| < 0.02 m/s)
and ``failsafe_stop_m`` (path from the cut to that instant), beside the physics' closed-form
lower bound (``failsafe.bounds.physics_stop_min_s`` / ``_m``: braking at the pendulum's weight
torque from the earliest failsafe).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from protocol.codec import split_frames
from spherebench.bench.soak_figures import (
    FrameLedger,
    memory_growth_pct,
    stop_after_cut,
    stop_bounds,
)

SCENARIO = "soak_full_speed"
BOOT_S = 2.0
"""Rest before the mission: the firmware's 1 s boot calibration, then the arm command."""
ARM_AT_S = 1.5
STOP_WINDOW_S = 12.0
"""Simulated time after the cut in which the failsafe must have stopped and disarmed."""
RSS_PERIOD_S = 10.0
"""Simulated seconds between resident-set samples."""
WARMUP_FRACTION = 0.25
WARMUP_MAX_S = 300.0


def mission_script(cycle: Sequence[Sequence[float]], minutes: float) -> dict[str, Any]:
    """The ground station's script (groundstation.input.script format) for ``minutes`` of the
    60-s reference ``cycle`` after the boot rest; the dead-man is held to the end."""
    mission_s = minutes * 60.0
    rows: list[list[float]] = [[0.0, 0.0, 0.0]]
    k = 0
    while BOOT_S + 60.0 * k < BOOT_S + mission_s:
        for t, v, lat in cycle:
            tt = BOOT_S + 60.0 * k + float(t)
            if tt < BOOT_S + mission_s:
                rows.append([tt, float(v), float(lat)])
        k += 1
    end = BOOT_S + mission_s + STOP_WINDOW_S
    return {
        "duration": end,
        "reference": rows,
        "enable": [[ARM_AT_S + 0.1, end + 1.0]],
        "arm": [ARM_AT_S],
    }


def rss_bytes() -> int:
    """Resident set of this process, bytes (Linux /proc/self/status VmRSS)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status (bench soak needs Linux)")


# --- the run (I/O edge: the process's RSS, the mission log file, optional pacing) ----------


class SoakGround:
    """The ground side of the radio for the soak (a sim.sil GroundLink): the NRF24 link, the
    bridge's frame filters and the ground station, with every rover frame accounted."""

    def __init__(self, link: Any, station: Any, rover_system_id: int = 1) -> None:
        """``link``: protocol.nrf24.Nrf24Link; ``station``: groundstation.station.GroundStation
        with its session and script input."""
        from bridge.frames import FrameFilter
        from protocol._generated import spherebench as mavlink

        self.link = link
        self.station = station
        self.up = FrameFilter(whole=True)
        self.down = FrameFilter(whole=False)
        self.ledger = FrameLedger()
        self._mav = mavlink.MAVLink(
            None, srcSystem=rover_system_id, srcComponent=mavlink.MAV_COMP_ID_TELEMETRY_RADIO
        )
        self._next_status = 0.0

    def to_rover(self, now: float) -> bytes:
        """The ground station's frames at ``now`` (s) into the link; what reaches the rover."""
        out = self.station.step(now)
        if out:
            passed, _ = self.up.feed(out)
            if passed:
                self.link.ground.write(passed, now)
        return self.link.rover.read(now)

    def from_rover(self, data: bytes, now: float) -> None:
        """The rover's frames at ``now`` (s), with its radio's RADIO_STATUS once a second
        (as sim.air_link.AirLink), into the link; what arrives goes to the station."""
        if now >= self._next_status - 1e-9:
            self._next_status += 1.0
            st = self.link.rover.radio_status()
            data = data + self._mav.radio_status_encode(
                st.rssi, st.remrssi, st.txbuf, st.noise, st.remnoise, st.rxerrors, st.fixed
            ).pack(self._mav)
        if data:
            offset = self.link.rover.stats.bytes_written
            ok = self.link.rover.write(data, now)
            self.ledger.sent(data, offset if ok else None)
        arrivals = self.link.ground.receive(now)
        if arrivals:
            self.ledger.arrived(arrivals)
            passed, n = self.down.feed(b"".join(a.data for a in arrivals))
            if n:
                self.ledger.received(split_frames(passed))
                self.station.on_downlink(passed, now)

    def summary(self) -> dict:
        """The frame accounting and the link's counters."""
        return {
            "frames": self.ledger.summary(),
            "radio_down": dataclasses.asdict(self.link.rover.stats),
            "radio_up": dataclasses.asdict(self.link.ground.stats),
            "bridge_down": self.down.counts.as_dict(),
            "bridge_up": self.up.counts.as_dict(),
        }


def soak_scenario(minutes: float, seed: int | None = None) -> tuple[Any, list[list[float]]]:
    """The twin's scenario for a soak of ``minutes`` (the mission, then the cut and the stop
    window) and the 60-s reference cycle it repeats."""
    from sim.scenario import load_scenario

    if not (math.isfinite(minutes) and minutes > 0):
        raise ValueError(f"--minutes must be > 0, got {minutes:g}")
    base = load_scenario(SCENARIO)
    cycle = [list(r) for r in base.drive.reference]
    t_cut = BOOT_S + minutes * 60.0
    drive = dataclasses.replace(base.drive, link_down=((t_cut, t_cut + 2 * STOP_WINDOW_S),))
    sc = dataclasses.replace(
        base,
        duration=t_cut + STOP_WINDOW_S,
        drive=drive,
        seed=base.seed if seed is None else seed,
    )
    return sc, cycle


def run_soak(
    minutes: float = 60.0,
    rate: float = 0.0,
    seed: int | None = None,
    log_dir: Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Fly the soak (module docstring) and return its report. ``rate``: pace at that many
    times real time (0: as fast as possible); ``log_dir``: keep the mission log there."""
    from estimator.battery import BatteryEstimator, EstimatorParams
    from estimator.pendulum import PendulumKalman
    from groundstation.input.script import ScriptInput
    from groundstation.session import GcsSession
    from groundstation.station import GroundStation, StationParts
    from protocol.mission_log import MissionLogWriter, MissionMeta
    from sim.air_link import link_from
    from sim.sil import ClosedLoopPilot, closed_loop_twin
    from spherebench.provenance import software_versions

    if not (math.isfinite(rate) and rate >= 0):
        raise ValueError(f"--rate must be >= 0 (0 = as fast as possible), got {rate:g}")
    sc, cycle = soak_scenario(minutes, seed)
    t_cut = sc.drive.link_down[0][0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(log_dir) if log_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        script = folder / "soak_script.toml"
        script.write_text(_toml(mission_script(cycle, minutes)), encoding="utf-8")
        log = MissionLogWriter(
            folder / "soak.tlog",
            MissionMeta(rover="soak", endpoint="lockstep", started_unix=0.0, seed=sc.seed,
                        clock={"time_base": "sim", "t0_unix_us": 0}),
            durable=False,
            versions=software_versions(),
        )  # fmt: skip
        station = GroundStation(
            GcsSession(),
            StationParts(
                input=ScriptInput(script),
                log=log,
                pendulum=PendulumKalman(),
                battery=BatteryEstimator(EstimatorParams.from_pack()),
            ),
        )
        twin = closed_loop_twin(sc)
        seed_link = int(np.random.SeedSequence(sc.seed).generate_state(1)[0])
        ground = SoakGround(link_from(sc.radio, seed_link), station)
        pilot = ClosedLoopPilot(sc, twin, ground=ground)
        report = _fly(sc, twin, pilot, station, t_cut, rate, progress)
        log_summary = log.close()
        report["mission_log"] = {
            "records": log.records,
            "frames": dict(log.frames),
            "path": str(folder / "soak.tlog") if log_dir is not None else None,
            "complete": bool(log_summary.get("complete", True)),
        }
    report["minutes"] = minutes
    return report


def _toml(d: dict[str, Any]) -> str:
    # numbers and nested lists of numbers read the same in JSON and TOML
    return "".join(f"{k} = {json.dumps(v)}\n" for k, v in d.items())


def _fly(sc: Any, twin: Any, pilot: Any, station: Any, t_cut: float, rate: float,
         progress: Callable[[float], None] | None) -> dict[str, Any]:  # fmt: skip
    from sim.firmware import default_params
    from sim.scene import rolling_mass_kg

    n_ticks = round(sc.duration / twin.tick_s)
    per_rss = max(1, round(RSS_PERIOD_S / twin.tick_s))
    per_s = max(1, round(1.0 / twin.tick_s))
    rss: list[tuple[float, int]] = [(0.0, rss_bytes())]
    rows: list[tuple[float, float, float, float, int]] = []  # around the cut
    link_lost_at: float | None = None
    wall0 = time.perf_counter()
    for i in range(1, n_ticks + 1):
        twin.tick(pilot.setpoint_for_tick(twin))
        t = twin.now
        if t >= t_cut - 1.0:
            tr = twin.truth()
            rows.append((t, tr.speed, tr.pos[0], tr.pos[1], int(pilot.core.outputs.mode)))
            if link_lost_at is None and t >= t_cut and station.session.link_state == "lost":
                link_lost_at = t
        if i % per_rss == 0:
            rss.append((t, rss_bytes()))
        if i % per_s == 0:
            if not np.isfinite(twin.data.qpos).all():
                raise RuntimeError(f"physics diverged at t = {t:.3f} s (non-finite state)")
            if progress is not None:
                progress(t)
            if rate > 0:
                ahead = t / rate - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
    wall = time.perf_counter() - wall0
    arr = np.array(rows)
    params = default_params()
    stop = stop_after_cut(
        arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], t_cut, params["still_speed_mps"]
    )
    mission_s = t_cut - BOOT_S
    warmup = BOOT_S + min(WARMUP_MAX_S, WARMUP_FRACTION * mission_s)
    growth = memory_growth_pct([s for s in rss if s[0] <= t_cut], warmup)
    link = pilot.link_summary()
    frames = link["frames"]
    rss_mb = {"start": rss[0][1] / 2**20,
              "after_warmup": next((r for t, r in rss if t >= warmup), rss[-1][1]) / 2**20,
              "end": rss[-1][1] / 2**20, "warmup_s": warmup, "samples": len(rss)}  # fmt: skip
    gcs = {"frames_down": station.frames_down, "frames_up": station.frames_up,
           "foreign_frames": station.foreign_frames, "events": len(station.events),
           "session_frames_missing": station.session.frames_missing}  # fmt: skip
    return {
        "sim_minutes": mission_s / 60.0,
        "sim_seconds_total": twin.now,
        "wall_seconds": wall,
        "realtime_factor": twin.now / wall if wall > 0 else None,
        "rate": rate,
        "memory_growth_pct": growth,
        "rss_mb": rss_mb,
        "frames_lost_unmodelled": frames["unmodelled"],
        "frames_phantom": frames["phantom"],
        "frames": frames,
        "radio_loss": sc.radio.loss,
        "radio_mean_burst": sc.radio.mean_burst,
        "failsafe_stop_s": stop.first_still_s,
        "failsafe_stop_m": stop.first_still_m,
        "failsafe": {
            **dataclasses.asdict(stop),
            "bounds": stop_bounds(
                stop.speed_at_cut,
                params,
                sc.drive.command_period,
                twin.tick_s,
                rolling_mass_kg(twin.model),
            ),
        },
        "gcs_link_lost_after_cut_s": None if link_lost_at is None else link_lost_at - t_cut,
        "gcs": gcs,
        "radio_down": link["radio_down"],
        "bridge_down": link["bridge_down"],
        "firmware_modes": [{"t": t, "mode": m} for t, m in pilot.mode_changes],
    }


def format_soak(r: dict[str, Any]) -> str:
    """The soak report as a table."""

    def f(x: float | None, fmt: str = ".2f", unit: str = "") -> str:
        return "n/a" if x is None else f"{x:{fmt}}{unit}"

    fr, fs, m = r["frames"], r["failsafe"], r["rss_mb"]
    b = fs["bounds"]
    growth = f(r["memory_growth_pct"], "+.2f", " %")
    rows = [
        ("simulated mission", f"{r['sim_minutes']:.1f} min at 2.5 m/s with turns, "
         f"{100 * r['radio_loss']:.0f} % loss in bursts of {r['radio_mean_burst']:g}"),
        ("wall time", f"{r['wall_seconds']:.1f} s "
         f"({f(r['realtime_factor'], '.1f')} x real time)"),
        ("memory_growth_pct", f"{growth} (RSS {m['after_warmup']:.1f} MB after "
         f"{m['warmup_s']:.0f} s warm-up -> {m['end']:.1f} MB, {m['samples']} samples)"),
        ("rover frames sent", f"{fr['sent']}"),
        ("  lost to modelled radio", f"{fr['lost_to_modelled_radio']} (dropped writes "
         f"{fr['lost_dropped_write']}, MAX_RT packets {fr['lost_max_rt']})"),
        ("  decoded at the ground", f"{fr['received']} "
         f"({fr['in_flight_at_end']} in flight at the end)"),
        ("frames_lost_unmodelled", f"{r['frames_lost_unmodelled']} "
         f"(phantom {r['frames_phantom']})"),
        ("failsafe_stop_s", f"{f(r['failsafe_stop_s'])} s cut -> still (failsafe after "
         f"{f(fs['failsafe_s'])} s; closed form >= {b['physics_stop_min_s']:.2f} s; still for "
         f"good {f(fs['still_s'])} s, disarmed {f(fs['disarmed_s'])} s)"),
        ("failsafe_stop_m", f"{r['failsafe_stop_m']:.2f} m from {fs['speed_at_cut']:.2f} m/s "
         f"(closed form >= {b['physics_stop_min_m']:.2f} m)"),
        ("gcs link lost after cut", f"{f(r['gcs_link_lost_after_cut_s'])} s"),
    ]  # fmt: skip
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def cmd_bench_soak(args: argparse.Namespace) -> int:
    """``spherebench bench soak``; exit 1 when a frame was lost unmodelled or the rover did not
    stop, 2 on bad input."""
    try:
        show = sys.stderr.isatty()
        report = run_soak(
            args.minutes, args.rate, args.seed, Path(args.log_dir) if args.log_dir else None,
            progress=(lambda t: print(f"\rsoak: {t / 60:.1f} min", end="", file=sys.stderr))
            if show else None,
        )  # fmt: skip
        if show:
            print(file=sys.stderr)
    except ValueError as exc:
        print(f"spherebench: error: {exc}", file=sys.stderr)
        return 2
    from spherebench.output import emit

    emit(report, args.json, [format_soak(report)], drop=())
    ok = report["frames_lost_unmodelled"] == 0 and report["failsafe_stop_s"] is not None
    return 0 if ok else 1


def add_parsers(bsub: argparse._SubParsersAction) -> None:
    """Register ``bench soak`` under the ``bench`` subcommands."""
    p = bsub.add_parser("soak", help="long full-speed mission through 10 %% bursty loss, then cut")
    p.add_argument("--minutes", type=float, default=60.0, help="simulated mission (default 60)")
    p.add_argument(
        "--rate", type=float, default=0.0, help="pace at X times real time (default 0: flat out)"
    )
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--log-dir", help="keep the mission log (soak.tlog) in this folder")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_bench_soak)
