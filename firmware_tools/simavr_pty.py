"""simavr_pty (firmware/avr/simavr_pty.c, built as firmware/build/host/simavr_pty) as a child
process: it runs an AVR ELF in simavr at 16 MHz with UART0 on a pty, prints one SIMAVR_PTY line
(the pty's name) and then TICKSTATS lines (what the flight firmware counted in rc_loop_stats).

SimavrPty starts it and collects those lines; parse_line reads one; tick_cost turns a TICKSTATS
object into cycles, ms and % of the control period. firmware_tools.run_sim and the simavr
tests (tests/test_avr_sim_*.py) use them.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
FIRMWARE = REPO / "firmware"
HARNESS = FIRMWARE / "build/host/simavr_pty"
"""The simavr harness (make -C firmware build/host/simavr_pty)."""
ELF = FIRMWARE / "build/avr/rover_core_uart0.elf"
"""The flight build with its radio on UART0 (make -C firmware avr-sim)."""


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
