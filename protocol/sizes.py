"""On-the-wire size of every message the bench uses, for docs/protocol.md.

`python -m protocol.sizes` prints docs/protocol.md's table (a test keeps the two equal). Sizes come
from the generated code; "typical" is the frame length of the golden vector named in the table
(tests/data/mavlink_vectors.json), i.e. with the values the bench really sends, after zero
truncation.
"""

from __future__ import annotations

import inspect

from protocol.codec import FRAME_OVERHEAD, Message
from protocol.vectors import make_vectors, message_class

NRF24_PAYLOAD = 32
"""Bytes in one NRF24L01 packet (the radio's maximum static payload)."""

# (message, direction, the golden vector whose frame is typical)
BENCH_MESSAGES: list[tuple[str, str, str]] = [
    ("HEARTBEAT", "both", "rover_armed"),
    ("MANUAL_CONTROL", "up", "trunc_full_forward"),
    ("COMMAND_LONG", "up", "trunc_arm"),
    ("COMMAND_ACK", "down", "trunc_arm_accepted"),
    ("SYS_STATUS", "down", "trunc_typical"),
    ("BATTERY_STATUS", "down", "trunc_8s_pack"),
    ("ATTITUDE", "down", "turning"),
    ("RADIO_STATUS", "down", "trunc_quiet_channel"),
    ("PARAM_VALUE", "down", "current_limit"),
    ("PARAM_SET", "up", "current_limit"),
    ("PARAM_REQUEST_LIST", "up", "rover"),
    ("PARAM_REQUEST_READ", "up", "trunc_by_name"),
    ("SB_IMU_PENDULUM", "down", "at_rest"),
    ("SB_IMU_DIFFERENTIAL", "down", "at_rest"),
    ("SB_ENCODERS", "down", "rolling"),
    ("SB_MOTORS", "down", "armed_unmeasured_currents"),
    ("SB_PENDULUM", "down", "rolling"),
    ("SB_CONTROL", "down", "saturated"),
]

_TYPE_BYTES = {
    "char": 1,
    "uint8_t": 1,
    "int8_t": 1,
    "uint16_t": 2,
    "int16_t": 2,
    "uint32_t": 4,
    "int32_t": 4,
    "float": 4,
    "uint64_t": 8,
    "int64_t": 8,
    "double": 8,
}


def base_payload_len(cls: type[Message]) -> int:
    """Payload bytes without the MAVLink 2 extension fields (those a v1 frame would carry)."""
    params = inspect.signature(cls.__init__).parameters
    total = 0
    for field, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        if params[field].default is inspect.Parameter.empty:
            array_len = cls.array_lengths[cls.ordered_fieldnames.index(field)]
            total += _TYPE_BYTES[ftype] * max(1, array_len)
    return total


def _packets(frame_len: int) -> int:
    return -(-frame_len // NRF24_PAYLOAD)


def _fit(worst: int, typical: int) -> str:
    if worst <= NRF24_PAYLOAD:
        return "yes"
    if typical <= NRF24_PAYLOAD:
        return f"typical yes; worst {_packets(worst)} packets"
    if _packets(typical) == _packets(worst):
        return f"no: {_packets(worst)} packets"
    return f"no: {_packets(typical)} packets, worst {_packets(worst)}"


def table() -> str:
    """The markdown table of docs/protocol.md."""
    frames = {(v["message"], v["label"]): len(v["hex"]) // 2 for v in make_vectors()}
    lines = [
        "| message | id | CRC-extra | way | payload B: base / with extensions | "
        "worst frame B | typical frame B (vector) | in one 32 B NRF24 packet |",
        "| --- | ---: | ---: | --- | ---: | ---: | --- | --- |",
    ]
    for name, way, label in BENCH_MESSAGES:
        cls = message_class(name)
        base, full = base_payload_len(cls), cls.unpacker.size
        worst, typical = FRAME_OVERHEAD + full, frames[(name, label)]
        payload = f"{base}" if base == full else f"{base} / {full}"
        lines.append(
            f"| {name} | {cls.id} | {cls.crc_extra} | {way} | {payload} | "
            f"{worst} | {typical} (`{label}`) | {_fit(worst, typical)} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(), end="")
