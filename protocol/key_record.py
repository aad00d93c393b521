"""The rover's EEPROM layout of its MAVLink signing key and signing timestamp (docs/signing.md "Key
provisioning"), the Python side of firmware/avr/drivers/drv_sign_store.h: the key record, the
timestamp ring's records, the image a freshly provisioned rover starts from, and that image as
Intel HEX for avrdude. Pure: bytes in, bytes out.

Layout (byte offsets; multi-byte values little endian):

- 0: the key record, 38 bytes: magic "SBK1", the 32-byte key, CRC-16/CCITT-FALSE (poly 0x1021,
  init 0xFFFF, no reflection, no final xor) over magic + key;
- 64: the timestamp ring, 128 slots of 8 bytes: timestamp (6, 10 us units since 2015-01-01
  UTC), CRC-8 (poly 0x07, init 0) over seq then the timestamp, seq; the record with sequence
  number s lives in slot s mod 128;
- 1088: end (the rest of the 4 KB EEPROM is not used).

tests/test_signing_eeprom_layout.py checks these constants and records against the C
definitions.
"""

from __future__ import annotations

import binascii
import io

from intelhex import IntelHex

from protocol.signing import KEY_LEN, check_key

EEPROM_MAGIC = b"SBK1"
"""The key record's first 4 bytes (drv_sign_store.h)."""
EEPROM_KEY_ADDR = 0
"""EEPROM offset of the key record (SIGN_STORE_KEY_ADDR)."""
EEPROM_KEY_RECORD_LEN = len(EEPROM_MAGIC) + KEY_LEN + 2
"""Key record: magic (4), key (32), CRC-16/CCITT-FALSE over both, little endian (2): 38."""
EEPROM_RING_ADDR = 64
"""EEPROM offset of the timestamp ring."""
EEPROM_SLOT_LEN = 8
"""A timestamp record: timestamp (6, little endian), CRC-8 over seq + timestamp, seq."""
EEPROM_SLOTS = 128
"""Slots in the ring (the record with sequence number s lives in slot s mod 128)."""
EEPROM_IMAGE_LEN = EEPROM_RING_ADDR + EEPROM_SLOTS * EEPROM_SLOT_LEN
"""Bytes of the image keygen writes (1088): key record, gap, the whole ring."""
EEPROM_SIZE = 4096
"""The ATmega2560's EEPROM, bytes."""
TIMESTAMP_MAX = (1 << 48) - 1
"""The largest signing timestamp a ring record holds (48 bits, 10 us units)."""


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of ``data``:
    binascii's CRC-CCITT from 0xFFFF (check value 0x29B1 for b"123456789")."""
    return binascii.crc_hqx(data, 0xFFFF)


def crc8(data: bytes) -> int:
    """CRC-8 (poly 0x07, init 0, no reflection, no final xor) of ``data`` (check value 0xF4 for
    b"123456789")."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07 if crc & 0x80 else crc << 1) & 0xFF
    return crc


def eeprom_key_record(key: bytes) -> bytes:
    """The 38-byte key record of ``key`` (EEPROM offset 0). Raises SigningKeyError for a key
    that is not 32 bytes or all zero."""
    body = EEPROM_MAGIC + check_key(key)
    return body + crc16_ccitt_false(body).to_bytes(2, "little")


def eeprom_timestamp_record(seq: int, timestamp: int) -> bytes:
    """The 8-byte ring record of sequence number ``seq`` (0..255) and ``timestamp`` (10 µs
    units since 2015-01-01 UTC, 48 bits), in the order the firmware writes it."""
    if not 0 <= seq <= 255:
        raise ValueError(f"timestamp record sequence number out of 0..255: {seq}")
    if not 0 <= timestamp <= TIMESTAMP_MAX:
        raise ValueError(f"signing timestamp out of 48 bits: {timestamp}")
    ts = timestamp.to_bytes(6, "little")
    return ts + bytes((crc8(bytes((seq,)) + ts), seq))


def eeprom_image(key: bytes, timestamp: int) -> bytes:
    """The EEPROM's first EEPROM_IMAGE_LEN bytes for a freshly provisioned rover: the key
    record, erased gap, and a ring holding one record (seq 0, ``timestamp``) with every other
    slot erased (0xFF), so no record of an earlier key's ring can outrank it."""
    image = bytearray(b"\xff" * EEPROM_IMAGE_LEN)
    image[EEPROM_KEY_ADDR : EEPROM_KEY_ADDR + EEPROM_KEY_RECORD_LEN] = eeprom_key_record(key)
    image[EEPROM_RING_ADDR : EEPROM_RING_ADDR + EEPROM_SLOT_LEN] = eeprom_timestamp_record(
        0, timestamp
    )
    return bytes(image)


def intel_hex(data: bytes, base: int = 0, width: int = 16) -> str:
    """``data`` at address ``base`` as Intel HEX text (the intelhex package's writer): data
    records of ``width`` bytes, then the end-of-file record. Addresses below 64 KB only (no
    extended address records): ValueError otherwise."""
    if base < 0 or base + len(data) > 0x10000:
        raise ValueError("Intel HEX without extended records: the data must fit below 64 KB")
    ih = IntelHex()
    ih.frombytes(data, offset=base)
    out = io.StringIO()
    ih.write_hex_file(out, write_start_addr=False, byte_count=width)
    return out.getvalue()
