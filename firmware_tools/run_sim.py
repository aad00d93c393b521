#!/usr/bin/env python3
"""The flight firmware's tick cost in simavr, flown over MAVLink through its UART0 pty.

    make -C firmware avr-sim-cost
    python3 -m uv run --frozen python firmware/avr/run_sim.py [--seconds 10] [--speed 1]
        [--signing off|on|both] [--json-out firmware/build/avr/sim_cost.json]

Runs build/avr/rover_core_uart0.elf (the flight build, radio on UART0) in build/host/simavr_pty
at 16 MHz, paced to the wall clock, and flies it the way a ground station does, through the
bridge's serial-raw endpoint on the pty: HEARTBEAT at 1 Hz, MANUAL_CONTROL at 25 Hz with the
dead-man held (a speed ramp to 1 m/s and a lateral weave), arm every 0.5 s until COMMAND_ACK
ACCEPTED. After --seconds of AVR time it stops the simulator and reports what the firmware
itself counted in rc_loop_stats (avr/main.c): Timer1 cycles per tick from the end of the wait
to the end of the tick's work, interrupts included, by mode, against the 160 000-cycle period,
and the ticks that overran. Prints a table, then one JSON line; exits 1 when the rover never
armed or the stats are missing, 2 when the build is missing.

--signing: "off" runs with an erased EEPROM (signing off, as before provisioning); "on" with a
fresh key in the simulated EEPROM (spherebench.keygen.eeprom_image, loaded by simavr_pty
--eeprom-in) and the ground station signing its uplink with it; "both" (the default) runs one
after the other and reports the two side by side.

The helpers (SimavrPty, parse_line, tick_cost) are what tests/test_avr_sim_uart0.py uses too.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

FIRMWARE = Path(__file__).resolve().parents[1]
REPO = FIRMWARE.parent
HARNESS = FIRMWARE / "build/host/simavr_pty"
ELF = FIRMWARE / "build/avr/rover_core_uart0.elf"
MODES = ("calibrating", "disarmed", "armed", "failsafe")
LATERAL_MAX_RAD = 0.45
"""rc_params_default lateral_max_rad: the MANUAL_CONTROL y scale, rad."""


def parse_line(line: str) -> tuple[str, dict[str, Any]] | None:
    """One line of simavr_pty's stdout as (tag, object) for its SIMAVR_PTY and TICKSTATS lines;
    None for anything else."""
    tag, _, rest = line.strip().partition(" ")
    if tag not in ("SIMAVR_PTY", "TICKSTATS"):
        return None
    try:
        return tag, json.loads(rest)
    except json.JSONDecodeError:
        return None


def tick_cost(stats: dict[str, Any], f_cpu_hz: float = 16e6) -> dict[str, Any]:
    """Cycles per tick from one TICKSTATS object: by mode and over all ticks, as min / mean /
    max cycles, ms at ``f_cpu_hz`` and % of the control period; plus overruns and the pacing.
    Raises ValueError when the object holds no tick statistics (an ELF without rc_loop_stats)."""
    by_mode = stats.get("by_mode")
    if not by_mode:
        raise ValueError("no rc_loop_stats in this run: is the ELF a flight build of avr/main.c?")
    period = int(stats["period_cycles"])

    def summary(n: int, lo: int, hi: int, total: int) -> dict[str, Any]:
        mean = total / n
        return {
            "n": n,
            "cycles": {"min": lo, "mean": round(mean, 1), "max": hi},
            "ms": {
                k: round(1e3 * v / f_cpu_hz, 4)
                for k, v in (("min", lo), ("mean", mean), ("max", hi))
            },
            "pct_of_period": {
                k: round(100.0 * v / period, 2)
                for k, v in (("min", lo), ("mean", mean), ("max", hi))
            },
        }

    modes = {m: summary(s["n"], s["min"], s["max"], s["sum"]) for m, s in by_mode.items()}
    every = list(by_mode.values())
    return {
        "period_cycles": period,
        "ticks": sum(s["n"] for s in every),
        "overruns": stats["overruns"],
        "all": summary(
            sum(s["n"] for s in every),
            min(s["min"] for s in every),
            max(s["max"] for s in every),
            sum(s["sum"] for s in every),
        ),
        "by_mode": modes,
        "sim_s": stats["sim_s"],
        "wall_s": stats["wall_s"],
        "realtime_factor": stats["realtime_factor"],
        "slips": stats["slips"],
        "uart": stats["uart"],
    }


class SimavrPty:
    """simavr_pty as a child process: ``start()`` waits for its pty; its TICKSTATS lines are
    collected as they come (``stats``); ``stop()`` ends it (SIGTERM) and returns the last one."""

    def __init__(
        self,
        elf: Path = ELF,
        *,
        harness: Path = HARNESS,
        speed: float = 1.0,
        stats_period_s: float = 1.0,
        link: Path | None = None,
        eeprom_in: Path | None = None,
        eeprom_out: Path | None = None,
    ) -> None:
        """``speed``: x real time (0 = as fast as it goes); ``stats_period_s``: AVR seconds
        between TICKSTATS lines; ``link``: a symlink to the pty, as udev's by-id names;
        ``eeprom_in``: a raw EEPROM image loaded before the run (none: erased);
        ``eeprom_out``: where the whole EEPROM is written when the run ends."""
        self.cmd = [str(harness), "-s", f"{speed:g}", "-p", f"{stats_period_s:g}"]
        if link is not None:
            self.cmd += ["-l", str(link)]
        if eeprom_in is not None:
            self.cmd += ["--eeprom-in", str(eeprom_in)]
        if eeprom_out is not None:
            self.cmd += ["--eeprom-out", str(eeprom_out)]
        self.cmd.append(str(elf))
        self.info: dict[str, Any] = {}
        self.stats: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._proc: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None

    @property
    def pty(self) -> str:
        """The pty's name (/dev/pts/N), or the link when one was asked for."""
        return str(self.info.get("link") or self.info["pty"])

    def start(self, timeout_s: float = 10.0) -> SimavrPty:
        """Start the simulator; returns once it has printed its pty. Raises RuntimeError with
        its stderr when it does not."""
        self._proc = subprocess.Popen(
            self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace"
        )
        got = threading.Event()

        def read() -> None:
            assert self._proc is not None and self._proc.stdout is not None
            for line in self._proc.stdout:
                parsed = parse_line(line)
                if parsed is None:
                    continue
                tag, obj = parsed
                with self._lock:
                    if tag == "SIMAVR_PTY":
                        self.info = obj
                        got.set()
                    else:
                        self.stats.append(obj)
            got.set()

        self._reader = threading.Thread(target=read, name="simavr_pty", daemon=True)
        self._reader.start()
        if not got.wait(timeout_s) or not self.info:
            err = self._finish()
            raise RuntimeError(f"simavr_pty did not start: {err.strip() or 'no output'}")
        return self

    def latest(self) -> dict[str, Any] | None:
        """The last TICKSTATS object so far, or None."""
        with self._lock:
            return self.stats[-1] if self.stats else None

    def wait(
        self, pred: Callable[[dict[str, Any]], bool], timeout_s: float
    ) -> dict[str, Any] | None:
        """The first TICKSTATS object (new or old) for which ``pred`` holds, waiting up to
        ``timeout_s`` wall seconds; None if none."""
        end = time.monotonic() + timeout_s
        seen = 0
        while True:
            with self._lock:
                fresh, seen = self.stats[seen:], len(self.stats)
            for s in fresh:
                if pred(s):
                    return s
            if time.monotonic() > end or (self._proc is not None and self._proc.poll() is not None):
                return None
            time.sleep(0.02)

    def stop(self) -> dict[str, Any] | None:
        """End the simulator; its final TICKSTATS object (None if it printed none)."""
        self._finish()
        return self.latest()

    def _finish(self) -> str:
        proc, self._proc = self._proc, None
        if proc is None:
            return ""
        if proc.poll() is None:
            proc.terminate()
        try:
            _, err = proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return err or ""

    def __enter__(self) -> SimavrPty:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self._finish()


def fly(port: str, seconds: float, sim: SimavrPty, key: bytes | None = None) -> dict[str, Any]:
    """The scripted ground station on serial-raw:``port`` until the AVR has run ``seconds``:
    what it sent and saw. With ``key`` it signs its uplink (timestamp from the wall clock, run
    on with the monotonic one) and takes only rover frames signed with it (the high-rate
    streams unsigned, as GcsSession)."""
    import math

    sys.path.insert(0, str(REPO))
    from bridge.endpoint import EndpointContext, make_endpoint
    from protocol.codec import (
        GCS_COMPONENT_ID,
        GCS_SYSTEM_ID,
        ROVER_UNSIGNED_OK,
        MavCodec,
        dialect,
        manual_control_from,
    )
    from protocol.signing import SigningClock, timestamp_at

    ep = make_endpoint(f"serial-raw:{port}", EndpointContext("avr-sim"))
    ep.open()
    tx, rx = MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID), MavCodec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    clock: SigningClock | None = None
    if key is not None:
        tx.enable_signing(key, timestamp=timestamp_at(time.time()))
        rx.enable_signing(key, allow_unsigned=ROVER_UNSIGNED_OK)
        assert tx.signing is not None
        clock = SigningClock(tx.signing)
    seen: dict[str, int] = {}
    armed_at: float | None = None
    t0 = time.monotonic()
    next_hb = next_manual = next_arm = 0.0
    try:
        while True:
            latest = sim.latest()
            if latest is not None and latest["sim_s"] >= seconds:
                break
            now = time.monotonic() - t0
            out = []
            if now >= next_hb:
                next_hb += 1.0
                out.append(
                    dialect.MAVLink_heartbeat_message(
                        dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
                    )
                )
            if armed_at is None and now >= next_arm:
                next_arm = now + 0.5
                out.append(
                    dialect.MAVLink_command_long_message(
                        1, 1, dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                    )
                )
            if now >= next_manual:
                next_manual += 0.04
                t_arm = 0.0 if armed_at is None else now - armed_at
                speed = min(1.0, max(0.0, t_arm - 1.0))
                lateral = 0.2 * math.sin(0.8 * t_arm) if t_arm > 2.0 else 0.0
                out.append(manual_control_from(speed, lateral, LATERAL_MAX_RAD, True))
            if out:
                if clock is not None:
                    clock.tick(time.monotonic())
                ep.send(b"".join(tx.encode(m) for m in out))
            for m in rx.feed(ep.poll()):
                seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
                if (
                    m.get_type() == "COMMAND_ACK"
                    and m.command == dialect.MAV_CMD_COMPONENT_ARM_DISARM
                    and m.result == dialect.MAV_RESULT_ACCEPTED
                    and armed_at is None
                ):
                    armed_at = now
            time.sleep(0.005)
    finally:
        status = ep.status()
        ep.close()
    return {
        "armed_after_s": armed_at,
        "received": seen,
        "signature_rejected": rx.signature_rejects,
        "endpoint": status,
    }


def signing_eeprom(path: Path) -> bytes:
    """A fresh random key, and its provisioned EEPROM image (spherebench keygen's, raw binary,
    timestamp from the wall clock now) written to ``path``; returns the key."""
    import os

    sys.path.insert(0, str(REPO))
    from protocol.signing import timestamp_at
    from spherebench.keygen import eeprom_image

    key = os.urandom(32)
    path.write_bytes(eeprom_image(key, timestamp_at(time.time())))
    return key


def measure(seconds: float, speed: float, signing: bool) -> dict[str, Any]:
    """One run: the flight image in simavr flown for ``seconds`` of AVR time, signing off
    (erased EEPROM) or on (a key in EEPROM, signed uplink); tick cost and what was seen.
    Raises ValueError when the simulator printed no tick statistics."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="run_sim_") as tmp:
        key = signing_eeprom(Path(tmp) / "eeprom.bin") if signing else None
        sim = SimavrPty(
            ELF,
            speed=speed,
            stats_period_s=0.5,
            eeprom_in=Path(tmp) / "eeprom.bin" if signing else None,
        )
        with sim:
            flown = fly(sim.pty, seconds, sim, key)
            final = sim.stop()
    if final is None:
        raise ValueError("the simulator printed no statistics")
    cost = tick_cost(final)
    ok = flown["armed_after_s"] is not None and "armed" in cost["by_mode"]
    return {
        "ok": ok,
        "signing": signing,
        **cost,
        "sign_store": final.get("sign_store"),
        "ground_station": flown,
    }


def print_run(name: str, cost: dict[str, Any]) -> None:
    """One run's table."""
    period = cost["period_cycles"]
    print(
        f"{name}: flight firmware (radio on UART0) in simavr at 16 MHz: {cost['sim_s']:.2f} s of "
        f"AVR time in {cost['wall_s']:.2f} s wall (x{cost['realtime_factor']:.3f}, "
        f"{cost['slips']} slips)"
    )
    print(f"  cycles per tick (Timer1, interrupts included) against the {period}-cycle period")
    for mode, s in [
        ("all", cost["all"]),
        *[(m, cost["by_mode"][m]) for m in MODES if m in cost["by_mode"]],
    ]:
        c, p = s["cycles"], s["pct_of_period"]
        print(
            f"  {mode:<12} n={s['n']:5d}  min {c['min']:6d}  mean {c['mean']:8.0f}  max "
            f"{c['max']:6d} cyc   {p['min']:5.1f} {p['mean']:5.1f} {p['max']:5.1f} % of period"
        )
    print(f"  overruns {cost['overruns']}; UART0 {cost['uart']}; sign_store {cost['sign_store']}")
    gs = cost["ground_station"]
    print(
        f"  ground station: armed after {gs['armed_after_s']} s wall; received {gs['received']}; "
        f"signature rejected {gs['signature_rejected']}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="AVR seconds to run (10)")
    ap.add_argument("--speed", type=float, default=1.0, help="x real time, 0 = flat out (1)")
    ap.add_argument(
        "--signing",
        choices=("off", "on", "both"),
        default="both",
        help="signing off (erased EEPROM), on (key in EEPROM, signed uplink) or both (both)",
    )
    ap.add_argument("--json-out", type=Path, default=None)
    args = ap.parse_args(argv)
    for path, what in ((HARNESS, "the simavr harness"), (ELF, "the UART0 flight build")):
        if not path.exists():
            print(f"run_sim: {path} missing ({what}) - build it: make -C firmware avr-sim",
                  file=sys.stderr)  # fmt: skip
            return 2
    runs: dict[str, dict[str, Any]] = {}
    for name in ("off", "on") if args.signing == "both" else (args.signing,):
        try:
            runs[name] = measure(args.seconds, args.speed, name == "on")
        except ValueError as exc:
            print(f"run_sim: {exc}", file=sys.stderr)
            return 1
        print_run(f"signing {name}", runs[name])
    if len(runs) == 2:
        print("  armed tick, signing off -> on:")
        for k in ("mean", "max"):
            off, on = (runs[n]["by_mode"].get("armed", {}) for n in ("off", "on"))
            if off and on:
                print(
                    f"    {k:<4} {off['cycles'][k]:9.0f} -> {on['cycles'][k]:9.0f} cycles, "
                    f"{off['pct_of_period'][k]:5.1f} -> {on['pct_of_period'][k]:5.1f} % of period"
                )
    ok = all(r["ok"] for r in runs.values())
    result = {"ok": ok, "runs": runs}
    print(json.dumps(result))
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(json.dumps(result, indent=1) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
