"""The flight firmware's tick cost in simavr, flown over MAVLink through its UART0 pty.

    make -C firmware avr-sim-cost
    python3 -m uv run --frozen python -m firmware_tools.run_sim [--seconds 10] [--speed 1]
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
fresh key in the simulated EEPROM (protocol.key_record.eeprom_image, loaded by simavr_pty
--eeprom-in) and the ground station signing its uplink with it; "both" (the default) runs one
after the other and reports the two side by side.

The harness itself (SimavrPty, parse_line, tick_cost) is firmware_tools.simavr_pty, which
tests/test_avr_sim_uart0.py uses too.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bridge.endpoint import EndpointContext, make_endpoint
from firmware_tools.simavr_pty import ELF, HARNESS, SimavrPty, tick_cost
from protocol.codec import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    ROVER_UNSIGNED_OK,
    MavCodec,
    dialect,
    manual_control_from,
)
from protocol.key_record import eeprom_image
from protocol.signing import SigningClock, timestamp_at

MODES = ("calibrating", "disarmed", "armed", "failsafe")
LATERAL_MAX_RAD = 0.45
"""rc_params_default lateral_max_rad: the MANUAL_CONTROL y scale, rad."""


def fly(port: str, seconds: float, sim: SimavrPty, key: bytes | None = None) -> dict[str, Any]:
    """The scripted ground station on serial-raw:``port`` until the AVR has run ``seconds``:
    what it sent and saw. With ``key`` it signs its uplink (timestamp from the wall clock, run
    on with the monotonic one) and takes only rover frames signed with it (the high-rate
    streams unsigned, as GcsSession)."""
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
    """A fresh random key, and its provisioned EEPROM image (protocol.key_record's, as
    spherebench keygen writes it, raw binary, timestamp from the wall clock now) written to
    ``path``; returns the key."""
    key = os.urandom(32)
    path.write_bytes(eeprom_image(key, timestamp_at(time.time())))
    return key


def measure(seconds: float, speed: float, signing: bool) -> dict[str, Any]:
    """One run: the flight image in simavr flown for ``seconds`` of AVR time, signing off
    (erased EEPROM) or on (a key in EEPROM, signed uplink); tick cost and what was seen.
    Raises ValueError when the simulator printed no tick statistics."""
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
    """One run's table, printed: cycles per tick by mode, overruns, what the ground station
    saw."""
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
    """The command line (see the module docstring); returns the exit code."""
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
