"""Cost of rc_link_rx, rc_tick and rc_link_tx on the ATmega2560, measured by running the bench
ELF in simavr with a MAVLink ground station on the AVR itself.

    make -C firmware avr-bench
    python3 -m firmware_tools.run_bench firmware/build/avr/rover_core_bench.elf
        [--su-dir firmware/build/avr/bench] [--json-out firmware/build/avr/bench.json]

The bench firmware (avr/bench_main.c, built with -DRC_AVR_BENCH) packs the ground station's frames
with the generated MAVLink library (HEARTBEAT 1 Hz, MANUAL_CONTROL 20 Hz, arm every 0.5 s
until acknowledged, silence from 4 s on) into the radio's RX ring, runs the flight loop's
rc_link_rx / rc_tick / rc_link_tx through boot calibration, armed control and failsafe, times
each call with Timer1 at clk/1, lets the ground station parse what the interrupt-driven UART
would have sent in each period, and prints one "RCBENCH {...}" line of integers on UART0,
which simavr echoes (coloured, in chunks) on stderr. This script reassembles that line, checks
the run (the core initialised; arming was acknowledged and the rover reported armed, then
failsafe, in its own telemetry; no frame was lost or corrupt either way; Timer1 timed a known
busy loop right), and prints min/mean/max cycles per call and per tick, by mode, in ms at the
clock and in % of the control period (params.tick_s), the bytes per second both ways, then
the same as one JSON line ("rc_tick" and "by_mode" are rc_tick's, as before the link).
Exits 1 when the run is not sound or the slowest tick (rx + tick + tx) exceeds --max-pct.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

from firmware_tools.size_report import MCUS, stack_bound

MODES = ("calibrating", "disarmed", "armed", "failsafe")
TIMED = ("rc_link_rx", "rc_tick", "rc_link_tx", "tick_sum")
# the ground station's frame counts, in the order of DOWN_IDS in avr/main.c, then the rest
DOWN = (
    "HEARTBEAT",
    "SYS_STATUS",
    "BATTERY_STATUS",
    "ATTITUDE",
    "SB_IMU_PENDULUM",
    "SB_IMU_DIFFERENTIAL",
    "SB_ENCODERS",
    "SB_MOTORS",
    "SB_PENDULUM",
    "SB_CONTROL",
    "COMMAND_ACK",
    "PARAM_VALUE",
    "other",
)
ANSI = re.compile(r"\x1b\[[0-9;]*m")


def run_simavr(simavr: str, mcu: str, f_cpu: int, elf: str, timeout: float) -> str:
    """simavr's whole console output (stdout + stderr), colour codes removed."""
    proc = subprocess.run(
        [simavr, "-m", mcu, "-f", str(f_cpu), elf],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    return ANSI.sub("", proc.stdout + proc.stderr)


def parse_report(console: str) -> dict:
    """The RCBENCH object: simavr prints the UART in chunks, one per line, so the lines after
    the tag are joined until the braces balance."""
    start = console.find("RCBENCH")
    if start < 0:
        raise ValueError("no RCBENCH line in the simulator's output")
    text = "".join(console[start:].splitlines())
    begin = text.index("{")
    depth = 0
    for i, ch in enumerate(text[begin:], begin):
        depth += ch == "{"
        depth -= ch == "}"
        if depth == 0:
            return json.loads(text[begin : i + 1])
    raise ValueError("the RCBENCH line is cut short")


def summary(stats: dict, f_cpu: int, tick_s: float) -> dict | None:
    """min/mean/max in cycles, ms and % of the control period."""
    n = stats["n"]
    if n == 0:
        return None
    cyc = {"min": stats["min"], "mean": stats["sum"] / n, "max": stats["max"]}
    ms = {k: 1e3 * v / f_cpu for k, v in cyc.items()}
    return {
        "n": n,
        "cycles": {k: round(v, 1) for k, v in cyc.items()},
        "ms": {k: round(v, 4) for k, v in ms.items()},
        "pct_of_tick": {k: round(100.0 * v / (1e3 * tick_s), 2) for k, v in ms.items()},
    }


def timed(raw: dict, fn: str, f_cpu: int, tick_s: float) -> dict:
    """One timed function: over all calls and by the core's mode at the start of the tick."""
    by_mode = {m: summary(raw[f"{fn}.{m}"], f_cpu, tick_s) for m in MODES}
    return {
        "all": summary(raw[fn], f_cpu, tick_s),
        "by_mode": {m: s for m, s in by_mode.items() if s is not None},
    }


def modes(bits: int) -> list[str]:
    """The mode names of a bit set (bit i: MODES[i])."""
    return [m for i, m in enumerate(MODES) if bits & (1 << i)]


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("elf")
    ap.add_argument("--simavr", default="simavr")
    ap.add_argument("--mcu", default="atmega2560")
    ap.add_argument("--f-cpu", type=int, default=16_000_000)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument(
        "--max-pct", type=float, default=100.0, help="fail above this % of a tick (rx+tick+tx)"
    )
    ap.add_argument("--json-out", help="also write the JSON result here")
    ap.add_argument(
        "--su-dir",
        type=Path,
        help="the bench objects' -fstack-usage files: check the measured stack against the bound",
    )
    args = ap.parse_args(argv)

    try:
        console = run_simavr(args.simavr, args.mcu, args.f_cpu, args.elf, args.timeout)
        raw = parse_report(console)
    except (OSError, subprocess.TimeoutExpired, ValueError) as exc:
        print(f"run_bench: {args.elf} in {args.simavr}: {exc}", file=sys.stderr)
        return 1

    f_cpu, tick_s = raw["f_cpu_hz"], raw["tick_us"] * 1e-6
    seconds = raw["ticks"] * tick_s
    problems = []
    if f_cpu != args.f_cpu:
        problems.append(f"firmware built for {f_cpu} Hz, simulated at {args.f_cpu} Hz")
    if raw["rc_init"] != 0:
        problems.append("rc_init refused the default parameters")
    for mode in ("calibrating", "armed"):
        if raw[f"rc_tick.{mode}"]["n"] == 0:
            problems.append(f"the run never ticked in mode {mode}")
    # armed, then failsafe, as the ground station learns it: over MAVLink
    if raw["armed_ack_tick"] < 0:
        problems.append("no COMMAND_ACK accepted MAV_CMD_COMPONENT_ARM_DISARM")
    reported = modes(raw["modes_reported"])
    for mode in ("armed", "failsafe"):
        if mode not in reported:
            problems.append(f"the rover's HEARTBEAT/SB_MOTORS never reported mode {mode}")
    if not raw["armed_flag_seen"]:
        problems.append("no HEARTBEAT carried MAV_MODE_FLAG_SAFETY_ARMED")
    for key, what in (
        ("rover_frames_bad", "frames the rover received were corrupt"),
        ("down_bad", "frames the ground station received were corrupt"),
        ("rx_lost", "bytes were lost in the rover's RX ring"),
    ):
        if raw[key]:
            problems.append(f"{raw[key]} {what}")
    busy, expected = raw["busy_loop_cycles"], raw["busy_loop_expected"]
    if abs(busy - expected) > 0.01 * expected:
        problems.append(f"Timer1 timed a {expected}-cycle busy loop as {busy} cycles")

    bound = None
    if args.su_dir:
        try:
            bound = stack_bound("avr-objdump", args.elf, args.su_dir, MCUS[args.mcu][2])
        except (OSError, subprocess.CalledProcessError, KeyError) as exc:
            problems.append(f"no stack bound for {args.elf}: {exc}")
    if bound is not None and raw["stack_peak_bytes"] > bound["total"]:
        problems.append(
            f"the stack reached {raw['stack_peak_bytes']} B, above the {bound['total']} B "
            "size_report.py bounds it by: the analysis misses a path"
        )

    fns = {fn: timed(raw, fn, f_cpu, tick_s) for fn in TIMED}
    down = dict(zip(DOWN, raw["down"], strict=True))
    result = {
        "mcu": args.mcu,
        "f_cpu_hz": f_cpu,
        "tick_s": tick_s,
        "ticks": raw["ticks"],
        "simulator": "simavr",
        "elf": args.elf,
        "rc_tick": fns["rc_tick"]["all"],
        "by_mode": fns["rc_tick"]["by_mode"],
        "rc_link_rx": {
            "per_call": fns["rc_link_rx"]["all"],
            "by_mode": fns["rc_link_rx"]["by_mode"],
            "bytes": raw["rx_bytes"],
            "bytes_per_s": round(raw["rx_bytes"] / seconds, 1),
            "frames_ok": raw["rover_frames_ok"],
            "frames_bad": raw["rover_frames_bad"],
            "frames_ignored": raw["rover_frames_ignored"],
        },
        "rc_link_tx": {
            "per_call": fns["rc_link_tx"]["all"],
            "by_mode": fns["rc_link_tx"]["by_mode"],
            "bytes": raw["tx_bytes"],
            "bytes_per_s": round(raw["tx_bytes"] / seconds, 1),
            "max_bytes_per_call": raw["tx_max_call"],
            "cap_per_call": raw["tx_chunk"],
            "frames_deferred": raw["tx_deferred"],
        },
        "per_tick": fns["tick_sum"],
        "radio": {
            "baud": raw["radio_baud"],
            "wire_bytes_per_s": round(raw["wire_bytes"] / seconds, 1),
            "tx_ring_peak_bytes": raw["tx_ring_peak"],
            "rx_lost_bytes": raw["rx_lost"],
        },
        "ground_station": {
            "sent": {
                "HEARTBEAT": raw["up_heartbeat"],
                "MANUAL_CONTROL": raw["up_manual"],
                "COMMAND_LONG": raw["up_arm"],
            },
            "received": down,
            "bad_frames": raw["down_bad"],
            "arm_acks": {
                "accepted": raw["ack_accepted"],
                "temporarily_rejected": raw["ack_temporarily_rejected"],
                "other": raw["ack_other"],
            },
            "armed_ack_s": (
                round(raw["armed_ack_tick"] * tick_s, 3) if raw["armed_ack_tick"] >= 0 else None
            ),
            "armed_reported_s": (
                round(raw["armed_report_tick"] * tick_s, 3)
                if raw["armed_report_tick"] >= 0
                else None
            ),
            "modes_reported": reported,
        },
        "modes_seen": modes(raw["modes_seen"]),
        "final_mode": MODES[raw["final_mode"]] if raw["final_mode"] < 4 else raw["final_mode"],
        "stack_peak_bytes": raw["stack_peak_bytes"],
        "stack_bound_bytes": bound["total"] if bound else None,
        "sizeof_rc_ctx": raw["sizeof_rc_ctx"],
        "sizeof_rc_link": raw["sizeof_rc_link"],
        "timer_check": {
            "busy_loop_cycles": busy,
            "expected_cycles": expected,
            "timer_overhead_cycles": raw["timer_overhead_cycles"],
        },
    }
    tick = fns["tick_sum"]["all"]
    if tick is not None and tick["pct_of_tick"]["max"] > args.max_pct:
        problems.append(
            f"slowest tick (rx + tick + tx) is {tick['pct_of_tick']['max']} % of the "
            f"{tick_s * 1e3:g} ms period (limit {args.max_pct:g} %)"
        )
    result["ok"] = not problems

    print(
        f"rc_link_rx / rc_tick / rc_link_tx on {args.mcu} at {f_cpu / 1e6:g} MHz in simavr"
        f" (Timer1 clk/1), {raw['ticks']} ticks"
    )
    print(f"  control period {tick_s * 1e3:g} ms; cycles / ms / % of period as min  mean  max")
    labels = {
        "rc_link_rx": "rc_link_rx/call",
        "rc_tick": "rc_tick",
        "rc_link_tx": "rc_link_tx/call",
        "tick_sum": "rx+tick+tx/tick",
    }
    for fn in TIMED:
        rows = [("all", fns[fn]["all"]), *fns[fn]["by_mode"].items()]
        for mode, s in rows:
            if s is None:
                continue
            c, ms, pct = s["cycles"], s["ms"], s["pct_of_tick"]
            print(
                f"  {labels[fn]:15s} {mode:11s} n={s['n']:4d}"
                f"  {c['min']:8.0f} {c['mean']:8.0f} {c['max']:8.0f} cyc"
                f"  {ms['min']:6.3f} {ms['mean']:6.3f} {ms['max']:6.3f} ms"
                f"  {pct['min']:6.2f} {pct['mean']:6.2f} {pct['max']:6.2f} %"
            )
    rx, tx, radio, gcs = (
        result["rc_link_rx"],
        result["rc_link_tx"],
        result["radio"],
        result["ground_station"],
    )
    print(
        f"  rc_link_rx: {rx['bytes']} B in {seconds:g} s ({rx['bytes_per_s']:g} B/s),"
        f" {rx['frames_ok']} frames, {rx['frames_bad']} bad, {rx['frames_ignored']} ignored"
    )
    print(
        f"  rc_link_tx: {tx['bytes']} B ({tx['bytes_per_s']:g} B/s), at most"
        f" {tx['max_bytes_per_call']} B a call (cap {tx['cap_per_call']} B),"
        f" {tx['frames_deferred']} frames deferred; the UART1 at {radio['baud']} baud"
        f" sent {radio['wire_bytes_per_s']:g} B/s, at most {radio['tx_ring_peak_bytes']} B waiting"
    )
    print(
        f"  ground station: arm acknowledged at {gcs['armed_ack_s']} s"
        f" ({gcs['arm_acks']['temporarily_rejected']} refused while calibrating),"
        f" armed reported at {gcs['armed_reported_s']} s; modes reported"
        f" {', '.join(reported)}; frames received "
        + ", ".join(f"{k} {v}" for k, v in down.items() if v)
    )
    bound_text = f" (bound {bound['total']} B: " + " > ".join(bound["main_chain"]) + ")"
    print(
        f"  stack peak {raw['stack_peak_bytes']} B{bound_text if bound else ''},"
        f" rc_ctx {raw['sizeof_rc_ctx']} B,"
        f" rc_link {raw['sizeof_rc_link']} B, Timer1 check {busy} cycles for a"
        f" {expected}-cycle loop (+{busy - expected}: its overflow interrupts)"
    )
    line = json.dumps(result)
    if args.json_out:
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json_out).write_text(line + "\n")
    print(line)
    for p in problems:
        print(f"run_bench: FAIL: {p}", file=sys.stderr)
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
