"""Zenoh for spherebench: the key names of one rover and the session every process opens.

Keys of rover ``R`` (docs/bridge.md, "The keys"):

    spherebench/R/gcs/tx           MAVLink frames from the ground station (whole frames per
                                   sample), ground station -> bridge
    spherebench/R/gcs/rx           MAVLink frames to the ground station, bridge -> ground station
    spherebench/R/bridge/status    the bridge's status, JSON, at 1 Hz and on change
    spherebench/R/bridge/endpoint  queryable: a get reports the endpoint, a get with a payload
                                   (an endpoint string) switches to it
    spherebench/R/twin/up          bytes the ground radio sends, bridge -> twin
    spherebench/R/twin/down        bytes the rover's radio sends, twin -> bridge
    spherebench/R/twin/alive       liveliness token held by the twin process
    spherebench/R/twin/scenario    queryable: the twin's scenario and seed (JSON), so a ground
                                   station's log can be re-simulated (spherebench resim)
    spherebench/R/twin/truth       the twin's ground truth (JSON, 25 Hz of simulated time):
                                   what no real rover can send, for scoring estimators live

Sessions are peers with explicit endpoints and multicast scouting off (unless asked for): on a
bench, who talks to whom is written on the command line, never discovered by chance. Across
hosts, every process is instead a client of a router (bridge.router) and logs in with a user
name and password (Zenoh's usrpwd authentication); the router's access control decides what
each user may publish and subscribe to.
"""

from __future__ import annotations

import json
import re
import socket
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PREFIX = "spherebench"

LEASE_MS = 1000
"""Zenoh link lease (ms): a peer that stops answering (host gone, process hung) is declared
dead, and its liveliness tokens dropped, after this long; a process that exits closes its
sockets and is seen at once. Keep-alives go at a quarter of it."""
CONNECT_RETRY_MS = (100, 500)
"""First and longest wait (ms) between attempts to reach a --connect endpoint that is not up,
so a peer that comes back is joined again within about half a second."""

TWIN_DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
"""Where ``spherebench twin`` listens unless told otherwise."""
BRIDGE_DEFAULT_LISTEN = "tcp/127.0.0.1:7448"
"""Where ``spherebench bridge`` listens for ground stations unless told otherwise."""
ROUTER_DEFAULT_LISTEN = "tcp/0.0.0.0:7449"
"""Where ``spherebench router`` listens unless told otherwise (every interface: it joins hosts)."""
ROUTER_DEFAULT_CONNECT = "tcp/127.0.0.1:7449"
"""What a ``--mode client`` process connects to unless told otherwise."""
MODES = ("peer", "client")
"""Session modes a bench process may take: a peer (loopback benches), or a client of a router."""

_ROVER_RE = re.compile(r"^[A-Za-z0-9_-]+$")
_USER_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")
_RUST_WHERE = re.compile(r" at /\S+?\.rs:\d+\.?")


class SessionError(RuntimeError):
    """A Zenoh session that cannot be opened (bad endpoint, port in use); one line."""


def check_rover(rover: str) -> str:
    """``rover`` if it is a valid rover name (letters, digits, '_', '-'), else ValueError."""
    if not isinstance(rover, str) or not _ROVER_RE.match(rover):
        raise ValueError(f"bad rover name {rover!r}: use letters, digits, '_' or '-'")
    return rover


@dataclass(frozen=True)
class Keys:
    """The Zenoh keys of one rover (see the module docstring)."""

    rover: str

    def __post_init__(self) -> None:
        check_rover(self.rover)

    def _k(self, tail: str) -> str:
        return f"{PREFIX}/{self.rover}/{tail}"

    @property
    def gcs_tx(self) -> str:
        """Frames from the ground station."""
        return self._k("gcs/tx")

    @property
    def gcs_rx(self) -> str:
        """Frames to the ground station."""
        return self._k("gcs/rx")

    @property
    def status(self) -> str:
        """The bridge's JSON status."""
        return self._k("bridge/status")

    @property
    def endpoint(self) -> str:
        """The bridge's endpoint queryable."""
        return self._k("bridge/endpoint")

    @property
    def twin_up(self) -> str:
        """Bytes to the twin's radio."""
        return self._k("twin/up")

    @property
    def twin_down(self) -> str:
        """Bytes from the twin's radio."""
        return self._k("twin/down")

    @property
    def twin_scenario(self) -> str:
        """The twin's scenario queryable."""
        return self._k("twin/scenario")

    @property
    def twin_truth(self) -> str:
        """The twin's ground truth (bus.truth.truth_json)."""
        return self._k("twin/truth")

    @property
    def twin_alive(self) -> str:
        """The twin process's liveliness token."""
        return self._k("twin/alive")


@dataclass(frozen=True)
class ZenohOptions:
    """Where a process's Zenoh session listens and what it connects to (Zenoh endpoint
    strings such as ``tcp/127.0.0.1:7447``), and whether it scouts by UDP multicast.

    ``mode``: "peer" (the default) or "client" (of a router: connects only, never listens).
    ``user`` / ``password``: usrpwd credentials presented to the router (both or neither)."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    mode: str = "peer"
    user: str | None = None
    password: str | None = field(default=None, repr=False)

    def describe(self) -> str:
        """One line for the user: what the session listens on and connects to."""
        listen = ", ".join(self.listen) or "nothing"
        connect = ", ".join(self.connect) or "nothing"
        scouting = "on" if self.multicast_scouting else "off"
        line = f"listening on {listen}; connecting to {connect}; multicast scouting {scouting}"
        if self.mode != "peer":
            line = f"{self.mode} mode, {line}"
        if self.user is not None:
            line += f"; as user {self.user}"
        return line


def check_options(options: ZenohOptions) -> ZenohOptions:
    """``options`` if they are consistent, else ValueError with one line naming the fix."""
    if options.mode not in MODES:
        raise ValueError(f"bad Zenoh mode {options.mode!r}: use one of {', '.join(MODES)}")
    for e in (*options.listen, *options.connect):
        check_endpoint(e)
    if options.mode == "client":
        if options.listen:
            raise ValueError(
                "--listen does not go with --mode client: a client only connects (to the router)"
            )
        if not options.connect:
            raise ValueError("--mode client needs --connect EP: the router's endpoint")
    if (options.user is None) != (options.password is None):
        raise ValueError("--user and --password-file go together: give both or neither")
    if options.user is not None:
        check_user(options.user)
    return options


def check_user(user: str) -> str:
    """``user`` if it is a valid user name (letters, digits, '_', '-', '.'), else ValueError."""
    if not isinstance(user, str) or not _USER_RE.match(user):
        raise ValueError(f"bad user name {user!r}: use letters, digits, '_', '-' or '.'")
    return user


def read_password_file(path: str | Path) -> str:
    """The password in ``path``: its one line, without the line end; ValueError (one line)
    when the file is missing, unreadable, empty or has more than one line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(
            f"password file {p} not found: write the user's password into it, one line"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or type(exc).__name__
        raise ValueError(f"cannot read password file {p}: {reason}") from None
    lines = text.splitlines()
    if len(lines) != 1 or not lines[0]:
        raise ValueError(
            f"password file {p}: expected the password on one line, found {len(lines)} lines"
            + ("" if lines else " (empty file)")
        )
    return lines[0]


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it looks like a Zenoh endpoint (``proto/address``), else ValueError."""
    if not isinstance(endpoint, str) or not _ENDPOINT_RE.match(endpoint):
        raise ValueError(
            f"bad Zenoh endpoint {endpoint!r}: expected PROTO/ADDRESS, e.g. tcp/127.0.0.1:7447"
        )
    return endpoint


def zenoh_config(options: ZenohOptions) -> Any:
    """The ``zenoh.Config`` for ``options``: their mode (peer unless asked), exactly the
    endpoints given, multicast scouting as asked, LEASE_MS lease, CONNECT_RETRY_MS retries,
    and the usrpwd credentials when given."""
    import zenoh

    check_options(options)
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(options.mode))
    c.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
    c.insert_json5("scouting/multicast/enabled", json.dumps(options.multicast_scouting))
    c.insert_json5("scouting/delay", "0")  # do not wait at open for peers that may never come
    c.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    c.insert_json5("transport/link/tx/keep_alive", "4")
    first, longest = CONNECT_RETRY_MS
    retry = {"period_init_ms": first, "period_max_ms": longest, "period_increase_factor": 2}
    c.insert_json5("connect/retry", json.dumps(retry))
    if options.user is not None:
        usrpwd = {"user": options.user, "password": options.password}
        c.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    return c


def zenoh_error_line(exc: BaseException) -> str:
    """A Zenoh error as one line for the user, without the Rust source locations."""
    text = _RUST_WHERE.sub("", str(exc)).replace("\n", " ").strip()
    m = re.search(r'msg: "([^"]*)"', text)  # JSON5 config errors wrap the message
    return m.group(1) if m else text


def open_session(options: ZenohOptions) -> Any:
    """Open a ``zenoh.Session`` for ``options``; raises SessionError with one line (a bad
    endpoint, a port already in use)."""
    import zenoh

    try:
        return zenoh.open(zenoh_config(options))
    except ValueError as exc:
        raise SessionError(str(exc)) from None
    except zenoh.ZError as exc:
        line = zenoh_error_line(exc)
        if options.mode == "client" and line.startswith("Unable to connect"):
            # a router that is down and one that refused the credentials look the same here
            line += " (is the router running there, and does it know this --user and password?)"
        raise SessionError(f"cannot open the Zenoh session: {line}") from None


def undeclare_all(entities: Iterable[Any]) -> None:
    """Undeclare Zenoh entities (publishers, subscribers, queryables, liveliness tokens) in
    the order given, ignoring those whose session is already closed."""
    for entity in entities:
        try:
            entity.undeclare()
        except Exception:  # the session may be closed already
            pass


def free_loopback_ports(n: int) -> list[int]:
    """``n`` distinct TCP ports free on 127.0.0.1 right now (for tests and benchmarks)."""
    socks = []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports
