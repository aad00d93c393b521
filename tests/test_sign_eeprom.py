"""``spherebench keygen --eeprom OUT.eep KEYFILE``: the rover's EEPROM image of a signing key
as Intel HEX for avrdude, in the firmware's layout (firmware/avr/drivers/drv_sign_store.h).
The HEX is parsed back here with its own reader (record checksums, addresses, one EOF) and the
records checked with CRCs computed independently (binascii's CRC-CCITT, CRC-8 by polynomial
division)."""

from __future__ import annotations

import binascii
import json
import os
import stat
import time

import pytest

from protocol.key_record import eeprom_timestamp_record, intel_hex
from protocol.signing import load_key_file, timestamp_at
from spherebench.cli import main


def parse_intel_hex(text: str) -> dict[int, int]:
    """Address -> byte of an Intel HEX text with data (00) and EOF (01) records only; raises
    AssertionError on a bad checksum, a count that does not match, an address written twice,
    anything after EOF or no EOF."""
    out: dict[int, int] = {}
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    assert lines and lines[-1] == ":00000001FF", "no EOF record last"
    for ln in lines:
        assert ln[0] == ":", ln
        rec = bytes.fromhex(ln[1:])
        count, addr, kind = rec[0], rec[1] << 8 | rec[2], rec[3]
        assert len(rec) == 5 + count, f"byte count {count} in {ln}"
        assert sum(rec) % 256 == 0, f"bad checksum in {ln}"
        if kind == 1:
            assert ln is lines[-1] and count == 0
            continue
        assert kind == 0, f"record type {kind}"
        for i, b in enumerate(rec[4:-1]):
            assert addr + i not in out, f"address {addr + i:#x} twice"
            out[addr + i] = b
    return out


def hex_to_image(text: str, size: int = 4096) -> bytes:
    """The raw EEPROM an Intel HEX text leaves in an erased (0xFF) part of ``size`` bytes, as
    avrdude -U eeprom:w:FILE:i writes it."""
    image = bytearray(b"\xff" * size)
    for addr, b in parse_intel_hex(text).items():
        assert addr < size
        image[addr] = b
    return bytes(image)


def crc8_by_division(data: bytes) -> int:
    """CRC-8, polynomial x^8 + x^2 + x + 1, zero init, no reflection: the remainder of
    data(x) * x^8 modulo the polynomial."""
    m = int.from_bytes(data, "big") << 8
    for bit in range(m.bit_length() - 1, 7, -1):
        if m >> bit & 1:
            m ^= 0x107 << (bit - 8)
    return m


def _keygen(*args: str) -> int:
    return main(["keygen", *map(str, args)])


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "bench.key"
    assert _keygen(path) == 0
    return path


def test_the_image_holds_magic_key_crc_and_one_timestamp_record(tmp_path, key_file, capsys):
    out = tmp_path / "rover.eep"
    capsys.readouterr()
    before = timestamp_at(time.time())
    assert _keygen("--eeprom", out, key_file, "--json") == 0
    after = timestamp_at(time.time())
    report = json.loads(capsys.readouterr().out)
    assert report["eeprom"] == str(out) and report["bytes"] == 1088
    assert f"eeprom:w:{out}:i" in report["avrdude"]
    assert stat.S_IMODE(out.stat().st_mode) == 0o600  # it holds the key
    cells = parse_intel_hex(out.read_text())
    assert sorted(cells) == list(range(1088))  # contiguous from 0
    img = bytes(cells[a] for a in range(1088))
    key = load_key_file(key_file)
    assert img[0:4] == b"SBK1"
    assert img[4:36] == key
    assert int.from_bytes(img[36:38], "little") == binascii.crc_hqx(img[0:36], 0xFFFF)
    assert img[38:64] == b"\xff" * 26
    slot0 = img[64:72]
    ts = int.from_bytes(slot0[0:6], "little")
    assert before <= ts <= after
    assert ts == report["timestamp"]
    assert slot0[7] == 0  # sequence number
    assert slot0[6] == crc8_by_division(bytes((0,)) + slot0[0:6])
    assert img[72:1088] == b"\xff" * (1088 - 72)  # every other slot erased


def test_the_crcs_match_the_catalogues_check_values():
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1  # CRC-16/IBM-3740
    assert crc8_by_division(b"123456789") == 0xF4  # CRC-8/SMBUS
    rec = eeprom_timestamp_record(200, 0xA1B2C3D4E5F6)
    assert rec[:6] == bytes.fromhex("f6e5d4c3b2a1") and rec[7] == 200
    assert rec[6] == crc8_by_division(bytes((200,)) + rec[:6])


@pytest.mark.parametrize("base", [0, 0x40, 0xFF00])
def test_intel_hex_round_trips_at_any_base_below_64k(base):
    data = os.urandom(250)
    text = intel_hex(data, base=base)
    cells = parse_intel_hex(text)
    assert bytes(cells[base + i] for i in range(len(data))) == data
    assert len(cells) == len(data)
    with pytest.raises(ValueError, match="64 KB"):
        intel_hex(data, base=0xFFFF)


def test_a_bad_key_file_is_refused_in_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "rover.eep"
    loose = tmp_path / "loose.key"
    loose.write_text("11" * 32 + "\n")
    os.chmod(loose, 0o644)
    for key, needle in (
        (loose, "chmod 600"),
        (tmp_path / "missing.key", "spherebench keygen"),
    ):
        capsys.readouterr()
        assert _keygen("--eeprom", out, key) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
        assert not out.exists()


def test_an_existing_image_is_kept_unless_forced(tmp_path, key_file, capsys):
    out = tmp_path / "rover.eep"
    out.write_text("keep me\n")
    assert _keygen("--eeprom", out, key_file) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert out.read_text() == "keep me\n"
    assert _keygen("--eeprom", out, key_file, "--force") == 0
    assert hex_to_image(out.read_text())[4:36] == load_key_file(key_file)


def test_record_values_out_of_range_are_refused():
    with pytest.raises(ValueError, match="48 bits"):
        eeprom_timestamp_record(0, 1 << 48)
    with pytest.raises(ValueError, match=r"0\.\.255"):
        eeprom_timestamp_record(256, 0)
