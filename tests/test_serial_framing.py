"""The USB radio gateway's serial framing (protocol.gateway_framing): COBS frames with a CRC,
carrying NRF24 payloads and the gateway's status, surviving any byte stream."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.codec import dialect
from protocol.gateway_framing import (
    MAX_PAYLOAD,
    OVERHEAD,
    STATUS_BODY_LEN,
    FrameDecoder,
    FrameEncoder,
    GatewayStatus,
    PayloadFrame,
    StatusFrame,
    cobs_decode,
    cobs_encode,
    crc16_mcrf4xx,
    encode_frame,
)


def _payloads(rng: np.random.Generator, n: int) -> list[bytes]:
    out = []
    for _ in range(n):
        size = int(rng.integers(1, MAX_PAYLOAD + 1))
        # plenty of zeros and 0xFF: the bytes COBS has to work for
        out.append(bytes(rng.choice([0, 0xFF, *range(1, 255)], size).astype(np.uint8)))
    return out


def _invariant(dec: FrameDecoder) -> None:
    s = dec.stats()
    assert s.bytes_in == s.frame_bytes + s.garbage_bytes + s.pending


def test_crc_is_mavlinks_x25_with_the_standard_check_value():
    assert crc16_mcrf4xx(b"123456789") == 0x6F91
    data = bytes(range(200))
    assert crc16_mcrf4xx(data) == dialect.x25crc(data).crc


def test_cobs_round_trips_and_leaves_no_zero_byte():
    rng = np.random.default_rng(1)
    for size in [0, 1, 2, 253, 254, 255, 300, *rng.integers(0, 400, 50)]:
        raw = bytes(rng.choice([0, 1, 0xFF], int(size)).astype(np.uint8))
        enc = cobs_encode(raw)
        assert 0 not in enc
        assert cobs_decode(enc) == raw


def test_cobs_decode_refuses_a_code_pointing_past_the_end():
    assert cobs_decode(b"\x05ab") is None
    assert cobs_decode(b"\x00") is None


def test_payload_frames_round_trip_whatever_the_read_sizes():
    rng = np.random.default_rng(2)
    payloads = _payloads(rng, 300)
    enc = FrameEncoder()
    wire = b"".join(enc.payload(p) for p in payloads)
    dec = FrameDecoder()
    got: list[bytes] = []
    cuts = np.sort(rng.choice(len(wire), 500, replace=False))
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        got += [f.data for f in dec.feed(wire[a:b]) if isinstance(f, PayloadFrame)]
    assert got == payloads
    s = dec.stats()
    assert s.bad_frames == 0 and s.seq_gaps == 0 and s.garbage_bytes == 0
    _invariant(dec)


def test_a_full_payload_costs_six_bytes_on_the_wire():
    frame = FrameEncoder().payload(bytes(range(1, 33)))
    assert len(frame) == MAX_PAYLOAD + OVERHEAD == 38
    assert frame.endswith(b"\x00") and 0 not in frame[:-1]


def test_status_round_trips_every_field():
    status = GatewayStatus(
        flags=0x01, max_payload=32, queue_free_pct=87, link_quality=201, uptime_ms=2**32 - 1,
        rx_packets=123456, tx_packets=654321, retries=77, max_rt=3, fifo_drops=9,
        rx_overflows=2, host_bad_frames=65535,
    )  # fmt: skip
    assert len(status.pack()) == STATUS_BODY_LEN == 36
    (frame,) = FrameDecoder().feed(FrameEncoder().status(status))
    assert isinstance(frame, StatusFrame)
    assert frame.status == status
    assert frame.status.radio_ok and frame.status.role == 0


def test_a_later_status_version_with_more_fields_still_reads():
    body = GatewayStatus(retries=5).pack()
    body = bytes([2]) + body[1:] + b"\x99" * 8
    (frame,) = FrameDecoder().feed(encode_frame(0x02, 0, body))
    assert isinstance(frame, StatusFrame) and frame.status.retries == 5


def test_chop_cuts_a_stream_into_payloads_of_the_announced_size():
    stream = bytes(range(100))
    frames = FrameDecoder().feed(FrameEncoder().chop(stream, 32))
    assert [len(f.data) for f in frames] == [32, 32, 32, 4]
    assert b"".join(f.data for f in frames) == stream
    frames = FrameDecoder().feed(FrameEncoder().chop(stream, 20))
    assert [len(f.data) for f in frames] == [20] * 5
    assert FrameEncoder().chop(b"") == b""


def test_one_corrupted_byte_loses_that_frame_alone_and_is_counted():
    enc = FrameEncoder()
    payloads = [bytes([i + 1] * 20) for i in range(10)]
    frames = [enc.payload(p) for p in payloads]
    bad = bytearray(frames[4])
    bad[7] ^= 0x5A
    frames[4] = bytes(bad)
    dec = FrameDecoder()
    got = [f.data for f in dec.feed(b"".join(frames))]
    assert got == payloads[:4] + payloads[5:]
    s = dec.stats()
    assert s.bad_crc + s.bad_cobs == 1
    assert s.seq_gaps == 1  # the receiver also knows a frame went missing
    _invariant(dec)


def test_garbage_between_frames_is_counted_and_dropped():
    rng = np.random.default_rng(3)
    enc = FrameEncoder()
    payloads = _payloads(rng, 50)
    wire = bytearray()
    for p in payloads:
        wire += rng.integers(0, 256, int(rng.integers(0, 60))).astype(np.uint8).tobytes()
        wire += b"\x00"  # the garbage ends on the line's delimiter; the frame comes whole
        wire += enc.payload(p)
    dec = FrameDecoder()
    got = [f.data for f in dec.feed(bytes(wire))]
    assert got == payloads
    s = dec.stats()
    assert s.bad_frames > 20
    assert s.garbage_bytes > 0
    _invariant(dec)


def test_a_run_without_delimiter_is_dropped_up_to_the_next_one():
    dec = FrameDecoder()
    good = FrameEncoder().payload(b"hello")
    got = dec.feed(b"\x01" * 1000 + b"\x00" + good)
    assert [f.data for f in got] == [b"hello"]
    assert dec.stats().too_long == 1
    _invariant(dec)


def test_payloads_of_zero_or_more_than_32_bytes_and_unknown_types_are_refused():
    dec = FrameDecoder()
    assert dec.feed(encode_frame(0x01, 0, b"")) == []
    assert dec.feed(encode_frame(0x01, 1, bytes(33))) == []
    assert dec.feed(encode_frame(0x7E, 2, b"x")) == []
    assert dec.feed(encode_frame(0x02, 3, bytes(10))) == []
    s = dec.stats()
    assert (s.bad_length, s.unknown_type) == (3, 1)


def test_sequence_gaps_count_the_frames_that_never_came_across_the_wrap():
    enc = FrameEncoder()
    frames = [enc.payload(b"x") for _ in range(600)]
    dec = FrameDecoder()
    kept = [f for i, f in enumerate(frames) if i % 100 != 50]
    dec.feed(b"".join(kept))
    assert dec.stats().seq_gaps == 6


def test_resync_after_a_reconnect_does_not_count_the_gateways_restart_as_loss():
    dec = FrameDecoder()
    enc = FrameEncoder()
    dec.feed(b"".join(enc.payload(b"a") for _ in range(10)) + b"\x03\x04")
    dec.resync()
    dec.feed(FrameEncoder().payload(b"b"))  # a rebooted gateway counts from 0 again
    s = dec.stats()
    assert s.seq_gaps == 0 and s.pending == 0
    _invariant(dec)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.binary(max_size=80), st.sampled_from([b"\x00", b"\x00\x00"]))))
def test_any_byte_stream_never_raises_and_every_byte_is_accounted_for(chunks):
    dec = FrameDecoder()
    for c in chunks:
        for f in dec.feed(c):
            assert isinstance(f, PayloadFrame | StatusFrame)
            if isinstance(f, PayloadFrame):
                assert 1 <= len(f.data) <= MAX_PAYLOAD
    _invariant(dec)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=MAX_PAYLOAD), st.integers(0, 37), st.integers(0, 255))
def test_a_payload_frame_with_any_one_byte_changed_is_never_delivered_altered(data, pos, value):
    frame = bytearray(FrameEncoder().payload(data))
    pos %= len(frame) - 1
    frame[pos] = value
    for f in FrameDecoder().feed(bytes(frame) + b"\x00"):
        assert f.data == data  # either the frame survives untouched or it is dropped
