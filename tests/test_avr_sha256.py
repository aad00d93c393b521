"""The ATmega2560's SHA-256 (firmware/avr/rc_sha256_avr.S) against hashlib, run in simavr.

firmware/avr/sha256_check.c hashes messages of every length from 0 to 200 bytes and a few
longer ones (every padding case: 55/56/63/64 bytes, one to five blocks), made by a xorshift32
generator repeated here, and prints each full digest. Built twice: on the assembly block
function the flight firmware links, and on the portable C one; both must equal hashlib, and
the hash of a signature's input must fit the tick budget docs/signing.md derives (simavr counts
cycles exactly: not a wall-clock timing); the speed-up over the C is printed
(`pytest tests/test_avr_sha256.py -s`).
"""

from __future__ import annotations

import hashlib
import re
import subprocess
from pathlib import Path

import pytest

from .avr_sim import make_firmware

pytestmark = pytest.mark.avr

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
ELFS = {"asm": "build/avr/sha256_check.elf", "c": "build/avr/sha256_check_c.elf"}
DIGEST = re.compile(r"D (\d+) ([0-9a-f]{64})")
CYCLES = re.compile(r"C block=(\d+) msg62=(\d+)")


def xorshift_bytes(seed: int = 0x2545F491):
    """The check program's message bytes: xorshift32 (13, 17, 5), low byte of each state."""
    r = seed
    while True:
        r ^= (r << 13) & 0xFFFFFFFF
        r ^= r >> 17
        r ^= (r << 5) & 0xFFFFFFFF
        yield r & 0xFF


@pytest.fixture(scope="module")
def runs() -> dict[str, str]:
    """Both check programs built and run to their end in simavr: their UART0 text."""
    make_firmware(*ELFS.values())
    out = {}
    for name, elf in ELFS.items():
        p = subprocess.run(
            ["simavr", "-m", "atmega2560", "-f", "16000000", str(FIRMWARE / elf)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        # simavr echoes UART0 on stderr, one colour-coded line per newline the AVR sent
        out[name] = p.stdout + p.stderr
        assert "END" in out[name], f"{elf} did not finish: {out[name][-500:]}"
    return out


@pytest.mark.parametrize("impl", ["asm", "c"])
def test_avr_sha256_equals_hashlib_for_every_length(runs: dict[str, str], impl: str) -> None:
    digests = DIGEST.findall(runs[impl])
    lengths = [int(n) for n, _ in digests]
    assert lengths == [*range(201), 255, 256, 257, 319, 320]
    gen = xorshift_bytes()
    for n, hexdigest in digests:
        msg = bytes(next(gen) for _ in range(int(n)))
        assert hexdigest == hashlib.sha256(msg).hexdigest(), f"{impl}: length {n}"


SIGNATURE_BUDGET_CYCLES = 75_000
"""docs/signing.md: one check plus the armed worst rc_tick path (~84 k cycles) fits the
160 000-cycle tick when a signature's hash costs under this. simavr counts cycles exactly (no wall
clock)."""


def test_avr_sha256_signature_hash_fits_the_tick_budget(runs: dict[str, str]) -> None:
    (asm_block, asm_msg), (c_block, c_msg) = (
        tuple(map(int, CYCLES.search(runs[k]).groups())) for k in ("asm", "c")
    )
    print(
        f"\nSHA-256 on the ATmega2560 (simavr, 16 MHz): block {asm_block} cycles "
        f"({asm_block / 16e3:.2f} ms) against {c_block} for the C ({c_block / asm_block:.2f}x); "
        f"a 62-byte signature input {asm_msg} against {c_msg} ({c_msg / asm_msg:.2f}x)"
    )
    assert asm_msg < SIGNATURE_BUDGET_CYCLES
    assert asm_block < c_block
