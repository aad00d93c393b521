"""MAVLink signing within the ATmega2560's 10 ms tick (docs/signing.md "Cost on the Arduino Mega").

firmware/avr/signing_bench.c runs in simavr: one signature check of ours, one of another key's,
one over the budget, then 2 s of armed ticks (rc_link_rx + rc_tick + rc_link_tx, timed with
Timer1 at clk/1) with signing off, on, on with sign_all, on under a flood of 10 foreign signed
frames a tick, and on under foreign frames filling all the NRF24 can deliver in a tick; then
the flight image's way, deferred hashing (no hash in the tick, one SHA-256 block per step from
the idle time after it), normal and under that flood. simavr
counts cycles exactly, so these are cycle budgets, not wall-clock timings: a tick must fit its
160 000 cycles (16 MHz x 10 ms) with signing on, whatever arrives over the radio.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from protocol.nrf24 import LinkConfig

from .avr_sim import make_firmware

pytestmark = pytest.mark.avr

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
ELF = "build/avr/signing_bench.elf"
TICK_CYCLES = 160_000
ARMED = 2
"""sim.firmware.MODES index of armed."""
RC_SIGN_OK, RC_SIGN_BAD, RC_SIGN_SKIPPED = 0, 2, 4
CHECK = re.compile(r"CHECK ok=(\d+):(\d+) bad=(\d+):(\d+) skipped=(\d+):(\d+)")
TICK = re.compile(
    r"TICK (\S+) mean=(\d+) max=(\d+) mode_end=(\d+) skipped=(\d+) bytes=(\d+) "
    r"step_max=(\d+) steps=(\d+)"
)


@pytest.fixture(scope="module")
def bench() -> dict:
    """The bench built and run to its end: its check results and tick figures by scenario."""
    make_firmware(ELF)
    p = subprocess.run(
        ["simavr", "-m", "atmega2560", "-f", "16000000", str(FIRMWARE / ELF)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    text = p.stdout + p.stderr  # simavr echoes UART0 on stderr
    check = CHECK.search(text)
    assert check, text[-2000:]
    keys = ("mean", "max", "mode_end", "skipped", "bytes", "step_max", "steps")
    ticks = {m[0]: dict(zip(keys, map(int, m[1:]), strict=True)) for m in TICK.findall(text)}
    names = {"off", "on", "on+sign_all", "on+flood10", "on+flood_radio", "deferred",
             "deferred+flood_radio"}  # fmt: skip
    assert set(ticks) == names, text[-2000:]
    return {"check": tuple(int(g) for g in check.groups()), "ticks": ticks}


def test_checks_accept_ours_refuse_another_key_and_skip_over_budget(bench: dict) -> None:
    ok, ok_cy, bad, bad_cy, skipped, skipped_cy = bench["check"]
    assert (ok, bad, skipped) == (RC_SIGN_OK, RC_SIGN_BAD, RC_SIGN_SKIPPED)
    # a check is two SHA-256 blocks; one over the budget costs no hash at all
    assert skipped_cy < 0.02 * ok_cy
    print(f"\ncheck: ours {ok_cy} cycles ({ok_cy / TICK_CYCLES:.1%} of a tick), "
          f"another key's {bad_cy}, skipped {skipped_cy}")  # fmt: skip


@pytest.mark.parametrize("scenario", ["on", "on+sign_all", "on+flood_radio"])
def test_armed_tick_with_signing_fits_ten_ms(bench: dict, scenario: str) -> None:
    t = bench["ticks"][scenario]
    print(f"\n{scenario}: mean {t['mean'] / TICK_CYCLES:.1%}, max {t['max'] / TICK_CYCLES:.1%} "
          f"of the tick, {t['bytes']} B a tick at most")  # fmt: skip
    assert t["max"] < TICK_CYCLES
    assert t["mode_end"] == ARMED  # our MANUAL_CONTROL still obeyed: no failsafe


def test_radio_flood_is_what_the_nrf24_can_deliver_and_costs_one_check_a_tick(bench: dict) -> None:
    cfg = LinkConfig()
    # ACK payloads of empty PTX packets back to back: the most a tick can bring the rover
    ceiling = 0.01 / cfg.transaction_s(0, cfg.max_ack_payload) * cfg.max_ack_payload
    t = bench["ticks"]["on+flood_radio"]
    assert ceiling - 36 < t["bytes"] <= ceiling
    # 200 armed ticks, every foreign frame skipped unchecked (ours is held and checked first)
    assert t["skipped"] >= 199 * 3
    off, on = bench["ticks"]["off"], bench["ticks"]["on"]
    assert off["max"] < on["max"] < TICK_CYCLES


@pytest.mark.parametrize("scenario", ["deferred", "deferred+flood_radio"])
def test_deferred_hashing_keeps_the_hash_out_of_the_tick(bench: dict, scenario: str) -> None:
    t, off = bench["ticks"][scenario], bench["ticks"]["off"]
    print(f"\n{scenario}: tick mean {t['mean'] / TICK_CYCLES:.1%}, "
          f"max {t['max'] / TICK_CYCLES:.1%}; a step at most {t['step_max']} cycles "
          f"({t['step_max'] / TICK_CYCLES:.1%}), "
          f"{t['steps']} steps in 200 ticks")  # fmt: skip
    ok_check = bench["check"][1]
    # a step is one block of a check's two, with its bookkeeping: well under a whole check
    assert 0 < t["step_max"] < 0.7 * ok_check
    # the tick itself costs what it costs without signing, plus the bytes it parses
    assert t["max"] < off["max"] + 0.15 * TICK_CYCLES
    # a tick that starts one step late still ends within its period
    assert t["max"] + t["step_max"] < TICK_CYCLES
    assert t["mode_end"] == ARMED
    # every uplink frame of ours got its two blocks: 50 MANUAL_CONTROLs in 2 s at least
    assert t["steps"] >= 2 * 50
