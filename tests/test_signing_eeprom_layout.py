"""The EEPROM key store's layout has one definition per side and they agree: the constants of
firmware/avr/drivers/drv_sign_store.h are protocol.key_record's, the C record coders (built for
the host from drv_sign_store.c) make the bytes the Python ones make for random keys, sequence
numbers and timestamps, and the C boot scan reads the image keygen writes back to its key and
timestamp."""

from __future__ import annotations

import binascii
import ctypes
import os
from pathlib import Path

import numpy as np
import pytest

from firmware_tools.c_defines import c_defines
from protocol import key_record as kr
from protocol.signing import KEY_LEN

from .c_library import build_c_library

DRIVERS = Path(__file__).resolve().parent.parent / "firmware" / "avr" / "drivers"
HEADER = DRIVERS / "drv_sign_store.h"
READ_FN = ctypes.CFUNCTYPE(ctypes.c_uint8, ctypes.c_void_p, ctypes.c_uint16)


class SignStore(ctypes.Structure):
    """drv_sign_store.h's sign_store, as the host compiler lays it out."""

    _fields_ = [
        *((n, ctypes.c_uint8) for n in ("version", "key_state", "have_ts", "boot_seq")),
        ("boot_ts", ctypes.c_uint64),
        ("saved_ts", ctypes.c_uint64),
        ("saves", ctypes.c_uint16),
        *((n, ctypes.c_uint8) for n in ("next_seq", "pos", "pending", "was_armed")),
        ("pad", ctypes.c_uint8 * 2),
        ("last_save_us", ctypes.c_uint32),
        ("rec", ctypes.c_uint8 * 8),
    ]


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> ctypes.CDLL:
    out = tmp_path_factory.mktemp("sign_store") / "libsign_store.so"
    lib = build_c_library(out, DRIVERS / "drv_sign_store.c")
    lib.sign_store_crc16.restype = ctypes.c_uint16
    lib.sign_store_crc16.argtypes = [ctypes.c_char_p, ctypes.c_uint16]
    lib.sign_store_crc8.restype = ctypes.c_uint8
    lib.sign_store_crc8.argtypes = [ctypes.c_char_p, ctypes.c_uint8]
    lib.sign_store_key_record.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
    lib.sign_store_slot_record.argtypes = [ctypes.c_uint8, ctypes.c_uint64, ctypes.c_char_p]
    lib.sign_store_boot.argtypes = [
        ctypes.POINTER(SignStore), READ_FN, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_uint32,
    ]  # fmt: skip
    lib.sign_store_start_timestamp.restype = ctypes.c_uint64
    lib.sign_store_start_timestamp.argtypes = [ctypes.POINTER(SignStore)]
    return lib


def test_the_layout_constants_are_the_c_headers():
    c = c_defines(HEADER)
    assert c["SIGN_STORE_KEY_LEN"] == KEY_LEN
    assert c["SIGN_STORE_KEY_ADDR"] == kr.EEPROM_KEY_ADDR
    assert c["SIGN_STORE_KEY_RECORD_LEN"] == kr.EEPROM_KEY_RECORD_LEN
    assert c["SIGN_STORE_RING_ADDR"] == kr.EEPROM_RING_ADDR
    assert c["SIGN_STORE_SLOT_LEN"] == kr.EEPROM_SLOT_LEN
    assert c["SIGN_STORE_SLOTS"] == kr.EEPROM_SLOTS
    assert c["SIGN_STORE_END"] == kr.EEPROM_IMAGE_LEN
    assert c["SIGN_STORE_TS_MAX"] == kr.TIMESTAMP_MAX


def test_c_and_python_crcs_agree_on_random_data(lib):
    rng = np.random.default_rng(21)
    for _ in range(500):
        data = rng.integers(0, 256, int(rng.integers(0, 60))).astype(np.uint8).tobytes()
        assert lib.sign_store_crc16(data, len(data)) == kr.crc16_ccitt_false(data)
        assert kr.crc16_ccitt_false(data) == binascii.crc_hqx(data, 0xFFFF)
        assert lib.sign_store_crc8(data, len(data)) == kr.crc8(data)


def test_c_and_python_make_the_same_key_and_timestamp_records(lib):
    rng = np.random.default_rng(22)
    for _ in range(300):
        key = os.urandom(KEY_LEN)
        rec = ctypes.create_string_buffer(kr.EEPROM_KEY_RECORD_LEN)
        lib.sign_store_key_record(key, rec)
        assert rec.raw == kr.eeprom_key_record(key)
        seq, ts = int(rng.integers(0, 256)), int(rng.integers(0, kr.TIMESTAMP_MAX + 1))
        slot = ctypes.create_string_buffer(kr.EEPROM_SLOT_LEN)
        lib.sign_store_slot_record(seq, ts, slot)
        assert slot.raw == kr.eeprom_timestamp_record(seq, ts)


def test_the_c_boot_scan_reads_the_provisioned_image_back(lib):
    c = c_defines(HEADER)
    for _ in range(20):
        key, ts = os.urandom(KEY_LEN), int.from_bytes(os.urandom(6), "little")
        eeprom = kr.eeprom_image(key, ts) + b"\xff" * (kr.EEPROM_SIZE - kr.EEPROM_IMAGE_LEN)
        read = READ_FN(lambda _ctx, addr, eeprom=eeprom: eeprom[addr])
        store, got = SignStore(), ctypes.create_string_buffer(KEY_LEN)
        lib.sign_store_boot(ctypes.byref(store), read, None, got, 0)
        assert store.key_state == c["SIGN_KEY_OK"] and got.raw == key
        assert (store.have_ts, store.boot_seq, store.boot_ts) == (1, 0, ts)
        assert lib.sign_store_start_timestamp(ctypes.byref(store)) == (
            ts + c["SIGN_STORE_BOOT_AHEAD"]
        )
