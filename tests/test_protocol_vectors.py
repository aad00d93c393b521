"""The golden MAVLink vectors (tests/data/mavlink_vectors.*), byte for byte both ways: Python
decodes and re-encodes them, the generated C library (protocol/tests/vectors.c) decodes, checks
and re-packs them, C packs them from their field values alone and Python decodes that."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as pymavlink_common

from protocol.codec import MavCodec, dialect
from protocol.sizes import BENCH_MESSAGES, table
from protocol.vectors import (
    JSON_PATH,
    TXT_PATH,
    build,
    canonical_fields,
    fields_from_json,
    json_fields,
    main,
)

REPO = Path(__file__).resolve().parent.parent
VECTORS = json.loads(JSON_PATH.read_text())["vectors"]
IDS = [f"{v['message']}/{v['label']}" for v in VECTORS]
C_CHECKER = REPO / "build" / "protocol" / "tests" / "vectors"


def frame_of(v: dict) -> bytes:
    return bytes.fromhex(v["hex"])


def decode_one(frame: bytes) -> dialect.MAVLink_message:
    codec = MavCodec()
    (msg,) = codec.feed(frame)
    assert codec.frames_ok == 1 and codec.garbage_bytes == 0 and codec.pending == 0
    return msg


@pytest.fixture(scope="session")
def c_checker() -> Path:
    """The C checker, built by the Makefile (with the generated C library it needs). Under
    `uv run`, $UV is the uv binary: the Makefile's `python3 -m uv` would find the venv's python,
    which has no uv module."""
    uv = os.environ.get("UV") or shutil.which("uv") or "uv"
    subprocess.run(
        ["make", "--no-print-directory", "-s", f"UV={uv}", str(C_CHECKER.relative_to(REPO))],
        cwd=REPO,
        check=True,
    )
    return C_CHECKER


def test_the_vector_files_are_what_the_generator_makes():
    assert main(["--check"]) == 0


def test_every_message_the_bench_uses_has_vectors_with_truncation_and_extremes():
    names = {name for name, _, _ in BENCH_MESSAGES}
    assert {v["message"] for v in VECTORS} == names
    for name in names:
        assert sum(v["message"] == name for v in VECTORS) >= 3, name
    truncated = {v["message"] for v in VECTORS if v["payload_len"] < v["full_payload_len"]}
    # HEARTBEAT always ends in mavlink_version = 3; PARAM_VALUE/PARAM_SET in a non-zero type
    assert names - truncated == {"HEARTBEAT", "PARAM_VALUE", "PARAM_SET"}
    assert any(v["payload_len"] == 1 for v in VECTORS)  # an all-zero payload keeps one byte


@pytest.mark.parametrize("v", VECTORS, ids=IDS)
def test_python_decodes_each_vector_to_its_fields(v):
    msg = decode_one(frame_of(v))
    assert (msg.get_type(), msg.get_msgId()) == (v["message"], v["msgid"])
    assert (msg.get_seq(), msg.get_srcSystem(), msg.get_srcComponent()) == (
        v["seq"],
        v["system_id"],
        v["component_id"],
    )
    assert json_fields(msg) == v["fields"]
    assert canonical_fields(msg) == v["canonical"]  # exact float bits: NaN, -0.0


@pytest.mark.parametrize("v", VECTORS, ids=IDS)
def test_python_encodes_each_vector_from_its_field_values_byte_for_byte(v):
    codec = MavCodec(v["system_id"], v["component_id"])
    codec.seq = v["seq"]
    assert codec.encode(build(v["message"], fields_from_json(v["message"], v["fields"]))) == (
        frame_of(v)
    )
    codec.seq = v["seq"]
    assert codec.encode(decode_one(frame_of(v))) == frame_of(v)


@pytest.mark.parametrize("v", [v for v in VECTORS if v["msgid"] < 52500], ids=lambda v: v["label"])
def test_standard_messages_match_the_dialect_pymavlink_ships(v):
    mav = pymavlink_common.MAVLink(None, v["system_id"], v["component_id"])
    mav.seq = v["seq"]
    cls = getattr(pymavlink_common, f"MAVLink_{v['message'].lower()}_message")
    msg = cls(**fields_from_json(v["message"], v["fields"]))
    assert cls.crc_extra == v["crc_extra"]
    assert msg.pack(mav) == frame_of(v)


@pytest.mark.parametrize("v", VECTORS, ids=IDS)
def test_each_checksum_covers_the_crc_extra(v):
    frame = frame_of(v)
    crc = dialect.x25crc(frame[1:-2])
    without = crc.crc
    crc.accumulate(bytes((v["crc_extra"],)))
    assert struct.unpack("<H", frame[-2:])[0] == crc.crc != without
    other = dialect.x25crc(frame[1:-2])
    other.accumulate(bytes((v["crc_extra"] ^ 0x5A,)))
    codec = MavCodec()
    assert codec.feed(frame[:-2] + struct.pack("<H", other.crc)) == []
    assert codec.bad_crc == 1


@pytest.mark.parametrize(
    "v", [v for v in VECTORS if v["payload_len"] < v["full_payload_len"]], ids=lambda v: v["label"]
)
def test_zero_truncated_vectors_drop_only_trailing_zeros_and_decode_them_back(v):
    frame = frame_of(v)
    plen = frame[1]
    assert len(frame) == 12 + plen and (plen == 1 or frame[10 + plen - 1] != 0)
    msg = decode_one(frame)
    full = msg.pack(dialect.MAVLink(None))  # re-packed: same truncation
    assert full[1] == plen
    cls = type(msg)
    flat = []
    for field in cls.ordered_fieldnames:
        value = getattr(msg, f"_{field}_raw", getattr(msg, field))
        flat += value if isinstance(value, list) else [value]
    payload = cls.unpacker.pack(*flat)
    assert payload[:plen] == frame[10 : 10 + plen] and payload[plen:] == bytes(len(payload) - plen)


def test_c_decodes_checks_and_repacks_every_vector(c_checker):
    run = subprocess.run(
        [c_checker, "check", TXT_PATH], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stdout
    assert run.stdout.strip().endswith(f"{len(VECTORS)} vectors, 0 failures")


def test_the_c_checker_fails_on_a_wrong_field_or_a_wrong_byte(c_checker, tmp_path):
    lines = TXT_PATH.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("SB_MOTORS/"))
    wrong_field = lines[i].replace(" mode=2", " mode=3")
    words = lines[i].split(" ")
    frame = bytearray.fromhex(words[3])
    frame[-3] ^= 0x01  # the last payload byte
    wrong_byte = " ".join([*words[:3], frame.hex(), *words[4:]])
    for bad, expected in ((wrong_field, "field mode=2, expected mode=3"), (wrong_byte, "FAIL")):
        path = tmp_path / "bad.txt"
        path.write_text(bad + "\n")
        run = subprocess.run([c_checker, "check", path], capture_output=True, text=True)
        assert run.returncode == 1 and expected in run.stdout


def test_c_packs_from_field_values_alone_what_python_decodes(c_checker):
    run = subprocess.run([c_checker, "pack", TXT_PATH], capture_output=True, text=True, check=True)
    packed = dict(line.split() for line in run.stdout.splitlines())
    assert list(packed) == IDS
    for v, name in zip(VECTORS, IDS, strict=True):
        c_frame = bytes.fromhex(packed[name])
        assert c_frame == frame_of(v), name
        msg = decode_one(c_frame)
        assert json_fields(msg) == v["fields"] and canonical_fields(msg) == v["canonical"]


def test_the_size_table_in_protocol_readme_is_current():
    readme = (REPO / "docs" / "protocol.md").read_text()
    assert table() in readme
