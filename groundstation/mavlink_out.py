"""``--mavlink-out udpout:HOST:PORT``: the rover's standard MAVLink to an outside GCS.

QGroundControl, MAVProxy or any pymavlink client listening on HOST:PORT (``udpin``) sees the
rover: every downlink frame whose message is in MAVLink's common.xml (HEARTBEAT, SYS_STATUS,
BATTERY_STATUS, ATTITUDE, RADIO_STATUS, COMMAND_ACK, PARAM_VALUE, ...) is sent unchanged, one
frame per UDP datagram, with the rover's own system id and sequence numbers; the SB_* messages
of the spherebench dialect, which such a GCS cannot check (unknown CRC-extra), are skipped.
Optionally a LOCAL_POSITION_NED from the ground station's dead-reckoned position is added,
from its own component id so it does not disturb the rover's sequence numbers.

The output is one way: nothing the outside GCS sends is read, so it can watch the rover but
never command it. Send errors (no listener yet, network down) are counted, never raised.
"""

from __future__ import annotations

import argparse
import re
import socket
from functools import lru_cache

from protocol.codec import ROVER_SYSTEM_ID, dialect

_ENDPOINT = re.compile(r"udpout:([A-Za-z0-9.\-]+):(\d{1,5})")
POSITION_COMPONENT_ID = dialect.MAV_COMP_ID_ONBOARD_COMPUTER
"""Component id of the ground's LOCAL_POSITION_NED (not the autopilot's: its own sequence)."""


class MavlinkOutError(ValueError):
    """A bad ``--mavlink-out`` value or a socket that cannot be opened (one line)."""


def parse_mavlink_out(text: str) -> tuple[str, int]:
    """``udpout:HOST:PORT`` -> (host, port); MavlinkOutError for anything else."""
    m = _ENDPOINT.fullmatch(text)
    port = int(m.group(2)) if m else 0
    if m is None or not 1 <= port <= 65535:
        raise MavlinkOutError(
            f"--mavlink-out {text!r}: give udpout:HOST:PORT (e.g. udpout:127.0.0.1:14550, "
            "the port QGroundControl listens on), port 1..65535"
        )
    return m.group(1), port


@lru_cache(maxsize=1)
def standard_ids() -> frozenset[int]:
    """Message ids an outside GCS with common.xml can check: in pymavlink's common dialect with
    the same CRC-extra as in ours."""
    from pymavlink.dialects.v20 import common

    return frozenset(
        mid
        for mid, cls in dialect.mavlink_map.items()
        if mid in common.mavlink_map and common.mavlink_map[mid].crc_extra == cls.crc_extra
    )


def frame_msgid(frame: bytes) -> int | None:
    """The message id of a whole MAVLink v2 (0xFD) or v1 (0xFE) frame, None if it is neither."""
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return None


def is_standard(frame: bytes) -> bool:
    """True when ``frame`` carries a common.xml message (pure)."""
    mid = frame_msgid(frame)
    return mid is not None and mid in standard_ids()


class MavlinkOut:
    """A UDP socket sending the rover's standard frames to ``udpout:HOST:PORT``.

    ``forward(frame)`` for each downlink frame (others are skipped and counted);
    ``send_local_position(...)`` for the ground's position estimate; ``close()`` at the end
    (also as a context manager). MavlinkOutError (one line) for a bad endpoint string or a
    host that does not resolve.
    """

    def __init__(self, endpoint: str, system_id: int = ROVER_SYSTEM_ID) -> None:
        self.endpoint = endpoint
        host, port = parse_mavlink_out(endpoint)
        try:
            info = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise MavlinkOutError(
                f"--mavlink-out {endpoint!r}: host {host!r} does not resolve ({exc.strerror}); "
                "give an IPv4 address or a known host name"
            ) from None
        self.address = info[0][4]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self._mav = dialect.MAVLink(None, srcSystem=system_id, srcComponent=POSITION_COMPONENT_ID)
        self.frames_sent = 0
        self.frames_skipped = 0
        self.send_errors = 0
        self.bytes_sent = 0

    def _send(self, data: bytes) -> bool:
        try:
            self.sock.sendto(data, self.address)
        except OSError:  # no route, buffer full, refused: the outside GCS is optional
            self.send_errors += 1
            return False
        self.frames_sent += 1
        self.bytes_sent += len(data)
        return True

    def forward(self, frame: bytes) -> bool:
        """Send ``frame`` (one whole downlink frame) if it is a standard message; True if sent."""
        if not is_standard(frame):
            self.frames_skipped += 1
            return False
        return self._send(bytes(frame))

    def send_local_position(
        self,
        time_boot_ms: int,
        x_m: float,
        y_m: float,
        z_m: float = 0.0,
        vx_mps: float = 0.0,
        vy_mps: float = 0.0,
        vz_mps: float = 0.0,
    ) -> bool:
        """LOCAL_POSITION_NED (m, m/s; x north, y east, z down) at the rover's ``time_boot_ms``;
        True if sent."""
        msg = dialect.MAVLink_local_position_ned_message(
            int(time_boot_ms) & 0xFFFFFFFF, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps
        )
        return self._send(bytes(msg.pack(self._mav)))

    def stats(self) -> dict[str, int | str]:
        """Frames sent, skipped (dialect-only) and failed, bytes sent."""
        return {
            "endpoint": self.endpoint,
            "frames_sent": self.frames_sent,
            "frames_skipped": self.frames_skipped,
            "send_errors": self.send_errors,
            "bytes_sent": self.bytes_sent,
        }

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def __enter__(self) -> MavlinkOut:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_mavlink_out_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--mavlink-out udpout:HOST:PORT`` to a subcommand's parser."""
    parser.add_argument(
        "--mavlink-out",
        metavar="udpout:HOST:PORT",
        help="also send the rover's standard MAVLink there (QGroundControl, MAVProxy)",
    )


def open_mavlink_out(value: str | None) -> MavlinkOut | None:
    """The MavlinkOut of a ``--mavlink-out`` value, None when not given."""
    return None if value is None else MavlinkOut(value)
