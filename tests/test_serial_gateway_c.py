"""The gateway firmware's framing in C (firmware/gateway/gateway_framing.c) against the Python
one (protocol.gateway_framing, whose CRC is pymavlink's and COBS the cobs package's), byte for
byte, built for the host; the constants of gateway_framing.h and gateway_core.h against
Python's; and the firmware itself built for the ATmega328P (a .hex on the rover's own drivers)."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from cobs import cobs
from pymavlink.generator.mavcrc import x25crc

from firmware_tools import gateway_sim_check
from firmware_tools.c_defines import c_defines
from protocol import gateway_framing as gf
from protocol.gateway_framing import (
    FRAME_PAYLOAD,
    FRAME_STATUS,
    FrameDecoder,
    GatewayStatus,
    PayloadFrame,
    StatusFrame,
    encode_frame,
)

from .c_library import build_c_library

GATEWAY = Path(__file__).resolve().parent.parent / "firmware" / "gateway"
BAD_REASONS = ("bad_crc", "bad_cobs", "too_long", "too_short", "bad_length", "unknown_type")
GW = c_defines(GATEWAY / "gateway_framing.h")


class GwFrame(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_uint8),
        ("seq", ctypes.c_uint8),
        ("body", ctypes.POINTER(ctypes.c_uint8)),
        ("body_len", ctypes.c_uint8),
    ]


class GwDecoder(ctypes.Structure):
    _fields_ = [
        ("buf", ctypes.c_uint8 * GW["GW_MAX_ENCODED"]),
        ("raw", ctypes.c_uint8 * GW["GW_MAX_RAW"]),
        ("len", ctypes.c_uint8),
        ("overflow", ctypes.c_uint8),
        ("bad", ctypes.c_uint16 * GW["GW_N_BAD"]),
        ("frames_ok", ctypes.c_uint32),
    ]


class GwStatus(ctypes.Structure):
    _fields_ = [
        *((n, ctypes.c_uint8) for n in ("version", "flags", "max_payload", "queue_free_pct")),
        ("link_quality", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
        *(
            (n, ctypes.c_uint32)
            for n in ("uptime_ms", "rx_packets", "tx_packets", "retries", "max_rt")
        ),
        ("fifo_drops", ctypes.c_uint32),
        ("rx_overflows", ctypes.c_uint32),
        ("host_bad_frames", ctypes.c_uint16),
    ]


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> ctypes.CDLL:
    out = tmp_path_factory.mktemp("gw") / "libgateway_framing.so"
    lib = build_c_library(out, GATEWAY / "gateway_framing.c")
    lib.gw_crc16.restype = ctypes.c_uint16
    lib.gw_crc16.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint16]
    lib.gw_cobs_encode.restype = ctypes.c_size_t
    lib.gw_cobs_encode.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p]
    lib.gw_encode_frame.restype = ctypes.c_size_t
    lib.gw_encode_frame.argtypes = [
        ctypes.c_uint8, ctypes.c_uint8, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p,
    ]  # fmt: skip
    lib.gw_decoder_feed.restype = ctypes.c_int
    lib.gw_decoder_feed.argtypes = [
        ctypes.POINTER(GwDecoder), ctypes.c_uint8, ctypes.POINTER(GwFrame),
    ]  # fmt: skip
    lib.gw_status_pack.argtypes = [ctypes.POINTER(GwStatus), ctypes.c_char_p]
    lib.gw_status_unpack.restype = ctypes.c_int
    lib.gw_status_unpack.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(GwStatus)]
    return lib


def _c_encode(lib, kind: int, seq: int, body: bytes) -> bytes:
    out = ctypes.create_string_buffer(66)
    n = lib.gw_encode_frame(kind, seq, body, len(body), out)
    return out.raw[:n]


def _c_decode(lib, data: bytes) -> tuple[list[tuple[int, int, bytes]], dict[str, int]]:
    dec = GwDecoder()
    frame = GwFrame()
    got = []
    for b in data:
        if lib.gw_decoder_feed(ctypes.byref(dec), b, ctypes.byref(frame)):
            got.append((frame.type, frame.seq, bytes(frame.body[: frame.body_len])))
    return got, dict(zip(BAD_REASONS, dec.bad, strict=True))


def _py_decode(data: bytes) -> tuple[list[tuple[int, int, bytes]], dict[str, int]]:
    dec = FrameDecoder()
    got = []
    for f in dec.feed(data):
        if isinstance(f, PayloadFrame):
            got.append((FRAME_PAYLOAD, f.seq, f.data))
        elif isinstance(f, StatusFrame):
            got.append((FRAME_STATUS, f.seq, f.status.pack()))
    s = dec.stats()
    return got, {r: getattr(s, r) for r in BAD_REASONS}


def test_c_crc_is_the_same_crc(lib):
    assert lib.gw_crc16(b"123456789", 9, 0xFFFF) == 0x6F91


def test_the_c_headers_constants_are_pythons():
    assert (GW["GW_FRAME_PAYLOAD"], GW["GW_FRAME_STATUS"]) == (gf.FRAME_PAYLOAD, gf.FRAME_STATUS)
    assert GW["GW_MAX_PAYLOAD"] == gf.MAX_PAYLOAD
    assert GW["GW_MAX_RAW"] == gf.MAX_RAW
    assert GW["GW_MAX_ENCODED"] == gf.MAX_ENCODED
    assert GW["GW_MAX_WIRE"] == gf.MAX_ENCODED + 1
    assert GW["GW_STATUS_LEN"] == gf.STATUS_BODY_LEN
    assert GW["GW_STATUS_VERSION"] == gf.STATUS_VERSION
    assert GW["GW_FLAG_RADIO_OK"] == 0x01 and GatewayStatus(flags=0x01).radio_ok
    assert GatewayStatus(flags=GW["GW_FLAG_ROLE_PTX"]).role == gf.ROLE_PTX
    # the decoder's reject counters, in the C enum's order (gw_decoder.bad)
    assert [GW[f"GW_{r.upper()}"] for r in BAD_REASONS] == list(range(GW["GW_N_BAD"]))
    core = c_defines(GATEWAY / "gateway_core.h")
    assert core["GW_STATUS_PERIOD_MS"] == round(1000 * gf.STATUS_PERIOD_S)
    assert core["GW_STATUS_PERIOD_MS"] == gateway_sim_check.STATUS_PERIOD_MS


def test_c_crc_and_cobs_are_pymavlinks_and_the_cobs_packages_on_random_frames(lib):
    rng = np.random.default_rng(3)
    for _ in range(500):
        raw = rng.choice([0, 1, 0xFF, *range(256)], int(rng.integers(0, GW["GW_MAX_RAW"] + 1)))
        raw = raw.astype(np.uint8).tobytes()
        assert lib.gw_crc16(raw, len(raw), 0xFFFF) == x25crc(raw).crc
        out = ctypes.create_string_buffer(GW["GW_MAX_ENCODED"])
        n = lib.gw_cobs_encode(raw, len(raw), out)
        assert out.raw[:n] == cobs.encode(raw)


def test_c_and_python_encode_every_payload_to_the_same_bytes(lib):
    rng = np.random.default_rng(1)
    for seq in range(300):
        body = rng.choice([0, 1, 0xFF, 0x42], int(rng.integers(0, 61))).astype(np.uint8).tobytes()
        assert _c_encode(lib, FRAME_PAYLOAD, seq % 256, body) == encode_frame(
            FRAME_PAYLOAD, seq % 256, body
        )


def test_c_status_layout_is_the_python_layout(lib):
    py = GatewayStatus(
        flags=1, max_payload=32, queue_free_pct=64, link_quality=200, uptime_ms=123456789,
        rx_packets=1, tx_packets=2, retries=3, max_rt=4, fifo_drops=5, rx_overflows=6,
        host_bad_frames=7,
    )  # fmt: skip
    c = GwStatus(**{k: v for k, v in py.__dict__.items()})
    out = ctypes.create_string_buffer(36)
    lib.gw_status_pack(ctypes.byref(c), out)
    assert out.raw == py.pack()
    back = GwStatus()
    assert lib.gw_status_unpack(py.pack(), 36, ctypes.byref(back)) == 0
    assert back.uptime_ms == 123456789 and back.host_bad_frames == 7
    assert lib.gw_status_unpack(py.pack()[:35], 35, ctypes.byref(back)) == -1


def test_c_and_python_decoders_agree_on_any_stream_frame_for_frame_and_reason_for_reason(lib):
    rng = np.random.default_rng(2)
    for _ in range(40):
        wire = bytearray()
        for seq in range(60):
            r = rng.random()
            if r < 0.5:
                body = rng.integers(0, 256, int(rng.integers(1, 33))).astype(np.uint8).tobytes()
                wire += encode_frame(FRAME_PAYLOAD, seq, body)
            elif r < 0.6:
                wire += encode_frame(FRAME_STATUS, seq, GatewayStatus(retries=seq).pack())
            elif r < 0.7:
                wire += encode_frame(int(rng.integers(3, 256)), seq, b"x")  # unknown type
            elif r < 0.8:
                wire += encode_frame(FRAME_PAYLOAD, seq, bytes(int(rng.integers(33, 60))))
            else:
                junk = rng.integers(0, 256, int(rng.integers(1, 120))).astype(np.uint8)
                wire += junk.tobytes()
                if rng.random() < 0.5:
                    wire += b"\x00"
        c_frames, c_bad = _c_decode(lib, bytes(wire))
        py_frames, py_bad = _py_decode(bytes(wire))
        assert c_frames == py_frames
        assert c_bad == py_bad


def test_the_gateway_firmware_builds_a_hex_for_the_nano_and_fits(tmp_path):
    fw = tmp_path / "firmware"
    shutil.copytree(GATEWAY, fw / "gateway", ignore=shutil.ignore_patterns("build"))
    shutil.copytree(GATEWAY.parent / "avr" / "drivers", fw / "avr" / "drivers")
    out = subprocess.run(
        ["make", "-C", str(fw / "gateway"), "avr"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    flash = int(re.search(r"Program:\s+(\d+) bytes", out).group(1))
    ram = int(re.search(r"Data:\s+(\d+) bytes", out).group(1))
    assert flash < 32 * 1024 - 2048  # ATmega328P minus the bootloader
    assert ram < 1024  # half the Nano's 2 KB: the rest for the stack
    assert (fw / "gateway" / "build" / "gateway.hex").read_text().startswith(":")
