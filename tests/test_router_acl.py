"""``spherebench router`` with login and access control: the twin and the bridge as processes,
clients of a router process; the ground station and a stranger as client sessions here.

Only the ground station's user may put on gcs/tx: the stranger (valid login, user
``observer``) sends arm commands on gcs/tx and straight on twin/up, sniffs gcs/tx and tries to
switch the bridge's endpoint; none of it reaches the bench, while the ground station arms the
rover. Sessions without valid credentials are refused. The same is checked on loopback and
across network namespaces joined by veth pairs (router, rover bench and ground station on
three "hosts").
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from bridge.router import (
    DEFAULT_ACL,
    OpenRouter,
    RouterError,
    RouterOptions,
    acl_usernames,
    check_acl,
    load_acl,
    open_router,
    parse_users,
    router_config,
)
from bus.session import (
    ROUTER_DEFAULT_CONNECT,
    SessionError,
    ZenohOptions,
    check_options,
    free_loopback_ports,
    open_session,
    read_password_file,
)
from spherebench.cli import main

from .processes import first_line, spawn
from .zenoh_helpers import Gcs, ep, wait_for

ROVER = "acl1"
PASSWORDS = {"gcs": "gcs-secret", "bridge": "bridge-secret", "twin": "twin-secret",
             "observer": "observer-secret"}  # fmt: skip


@pytest.fixture
def creds(tmp_path: Path) -> Path:
    """A users file and one password file per user in ``tmp_path``."""
    (tmp_path / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in PASSWORDS.items()))
    for u, p in PASSWORDS.items():
        (tmp_path / f"{u}.pw").write_text(p + "\n")
    return tmp_path


def client(router_ep: str, user: str | None, password: str | None):
    """A client session of the router at ``router_ep`` logged in as ``user``."""
    return open_session(ZenohOptions(connect=(router_ep,), mode="client", user=user,
                                     password=password))  # fmt: skip


class CountingGcs(Gcs):
    """Gcs that counts the MAVLink frames it puts on gcs/tx."""

    sent_frames = 0

    def send(self, *msgs) -> bytes:
        self.sent_frames += len(msgs)
        return super().send(*msgs)


class Bench:
    """Router, twin and bridge processes (optionally inside network namespaces)."""

    def __init__(self, creds: Path) -> None:
        self.creds = creds
        self.procs: list[subprocess.Popen] = []
        self.router: OpenRouter | None = None

    def spawn(self, netns: str | None, *args: str) -> subprocess.Popen:
        """A ``spherebench ARGS...`` process (inside ``netns`` when given), stopped by stop()."""
        p = spawn(*args, netns=netns)
        self.procs.append(p)
        return p

    def login(self, user: str) -> tuple[str, ...]:
        return (
            "--mode",
            "client",
            "--user",
            user,
            "--password-file",
            str(self.creds / f"{user}.pw"),
        )

    def start(
        self, listen: list[str], bench_ep: str, router_ns: str | None = None,
        bench_ns: str | None = None,
    ) -> None:  # fmt: skip
        """The router listening on ``listen`` (in this process unless ``router_ns`` names a
        network namespace for its process); twin and bridge processes connecting to
        ``bench_ep``."""
        users = self.creds / "users.txt"
        if router_ns is None:
            self.router = open_router(RouterOptions(tuple(listen), DEFAULT_ACL, users))
        else:
            listen_args = [a for e in listen for a in ("--listen", e)]
            router = self.spawn(router_ns, "router", *listen_args, "--users", str(users))
            line = first_line(router)
            assert "zenoh router" in line and "users gcs, bridge, twin, observer" in line, (
                line, router.stderr.read() if router.poll() is not None else "",
            )  # fmt: skip
        twin = self.spawn(bench_ns, "twin", "--rover", ROVER, "--rate", "5", "--connect",
                          bench_ep, *self.login("twin"))  # fmt: skip
        bridge = self.spawn(bench_ns, "bridge", "--rover", ROVER, "--endpoint", "twin",
                            "--connect", bench_ep, *self.login("bridge"))  # fmt: skip
        for p, what in ((twin, "as user twin"), (bridge, "as user bridge")):
            line = first_line(p)
            assert "client mode" in line and what in line, line

    def stop(self) -> list[tuple[int, str]]:
        """SIGTERM every process, last started first; (exit code, stderr) of each."""
        out = []
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                _, err = p.communicate(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                _, err = p.communicate()
            out.append((p.returncode, err))
        self.procs = []
        if self.router is not None:
            self.router.close()
            self.router = None
        return out


@pytest.fixture
def bench(creds: Path) -> Iterator[Bench]:
    b = Bench(creds)
    yield b
    b.stop()


def check_only_the_ground_station_commands(gcs_router_ep: str) -> None:
    """The allow/deny checks, with the bench up behind the router at ``gcs_router_ep``."""
    gs = client(gcs_router_ep, "gcs", PASSWORDS["gcs"])
    st = client(gcs_router_ep, "observer", PASSWORDS["observer"])
    sn = client(gcs_router_ep, "observer", PASSWORDS["observer"])  # its own session: no local echo
    try:
        gcs, stranger = CountingGcs(gs, ROVER), CountingGcs(st, ROVER)
        sniffed: list[bytes] = []
        sniffer = sn.declare_subscriber(
            gcs.keys.gcs_tx, lambda s: sniffed.append(s.payload.to_bytes())
        )
        twin_up = st.declare_publisher(gcs.keys.twin_up)
        assert wait_for(lambda: gcs.query()[1].get("peer_alive"), 10.0), "no bridge with a twin"
        # the stranger is logged in and may watch: the rover's telemetry reaches it
        assert wait_for(lambda: stranger.counts()["HEARTBEAT"] >= 1, 10.0), "stranger sees nothing"

        # the stranger arms on gcs/tx and straight on the twin's radio, and switches the bridge
        for _ in range(20):
            raw = stranger.send(stranger.heartbeat(), stranger.arm_msg())
            twin_up.put(raw)
            time.sleep(0.05)
        assert stranger.query("twin:elsewhere", timeout_s=1.0) == ("none", {})
        # a reply to a query sent after the puts: the router has handled them all
        assert list(st.get(gcs.keys.twin_scenario, timeout=5.0)), "twin/scenario not answered"
        t_status = time.monotonic()
        kind, status = gcs.query()
        assert kind == "ok"
        assert (status["up"]["frames"], status["up"]["bytes_in"]) == (0, 0), status["up"]
        assert (status["endpoint"], status["switches"]) == ("twin", 0), status
        assert gcs.acks() == [] and stranger.acks() == [], "a stranger's command was answered"

        # the ground station's commands do get through, each of its frames counted once
        assert gcs.arm() is not None, "no COMMAND_ACK for the ground station's arm"
        sent = gcs.sent_frames
        found = gcs.wait_status(lambda s: s["up"]["frames"] >= sent, 5.0, after_s=t_status)
        assert found is not None, "the bridge did not count the ground station's frames"
        assert found[1]["up"]["frames"] == sent, (found[1]["up"], sent)
        assert sniffed == [], "the stranger read the ground station's commands"
        gcs.close()
        stranger.close()
        sniffer.undeclare()
        twin_up.undeclare()
    finally:
        for session in (gs, st, sn):
            session.close()


def check_logins_refused(router_ep: str) -> None:
    """No credentials, a wrong password, an unknown user: the session is refused."""
    for user, password in ((None, None), ("gcs", "guess"), ("mallory", "x")):
        with pytest.raises(SessionError, match="Unable to connect"):
            client(router_ep, user, password).close()


@pytest.mark.live
def test_only_the_ground_station_commands_the_bench_through_the_router(bench: Bench) -> None:
    (port,) = free_loopback_ports(1)
    bench.start([ep(port)], ep(port))
    check_only_the_ground_station_commands(ep(port))
    check_logins_refused(ep(port))
    for rc, err in bench.stop():
        assert rc == 0 and "Traceback" not in err, (rc, err)


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(
            f"ip {' '.join(args)} failed: {r.stderr.strip()} (this test needs root with "
            "CAP_NET_ADMIN and CAP_SYS_ADMIN for ip netns; docs/bridge.md: Across hosts)"
        )


@pytest.mark.live
def test_the_acl_holds_across_network_namespaces(bench: Bench) -> None:
    """Router "host" (netns), rover bench "host" (netns) and this process as the ground
    station's host, joined by two veth pairs: the bench reaches the router over one link, the
    ground station and the stranger over the other."""
    tag = f"{os.getpid() % 100000}"
    rtr, rover = f"sbr{tag}", f"sbb{tag}"
    n = os.getpid() % 250 + 1
    rtr_bench, bench_ip = f"10.200.{n}.1", f"10.200.{n}.2"
    rtr_gcs, gcs_ip = f"10.201.{n}.1", f"10.201.{n}.2"
    try:
        _ip("netns", "add", rtr)
        _ip("netns", "add", rover)
        _ip("link", "add", f"sbrb{tag}", "type", "veth", "peer", "name", f"sbbr{tag}")
        _ip("link", "set", f"sbrb{tag}", "netns", rtr)
        _ip("link", "set", f"sbbr{tag}", "netns", rover)
        _ip("link", "add", f"sbrg{tag}", "type", "veth", "peer", "name", f"sbgr{tag}")
        _ip("link", "set", f"sbrg{tag}", "netns", rtr)
        for ns, dev, addr in ((rtr, f"sbrb{tag}", rtr_bench), (rover, f"sbbr{tag}", bench_ip),
                              (rtr, f"sbrg{tag}", rtr_gcs)):  # fmt: skip
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        _ip("addr", "add", f"{gcs_ip}/24", "dev", f"sbgr{tag}")
        _ip("link", "set", f"sbgr{tag}", "up")

        port = 7449
        on_bench_link, on_gcs_link = f"tcp/{rtr_bench}:{port}", f"tcp/{rtr_gcs}:{port}"
        bench.start([on_bench_link, on_gcs_link], on_bench_link, router_ns=rtr, bench_ns=rover)
        check_only_the_ground_station_commands(on_gcs_link)
        check_logins_refused(on_gcs_link)
        for rc, err in bench.stop():
            assert rc == 0 and "Traceback" not in err, (rc, err)
    finally:
        bench.stop()
        for ns in (rtr, rover):  # the veth pairs go with their namespaces
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


# --- the files and options, without a network ---------------------------------------------


def test_the_shipped_acl_lets_only_gcs_put_on_gcs_tx() -> None:
    acl = load_acl(DEFAULT_ACL)
    assert acl["default_permission"] == "deny"
    assert acl_usernames(acl) == {"gcs", "bridge", "twin", "observer"}
    subjects = {s["id"]: set(s["usernames"]) for s in acl["subjects"]}
    rules = {r["id"]: r for r in acl["rules"]}
    putters = set()
    for policy in acl["policies"]:
        for rid in policy["rules"]:
            r = rules[rid]
            if "put" in r["messages"] and "ingress" in r["flows"] and r["permission"] == "allow":
                if any(k in ("spherebench/*/gcs/tx", "spherebench/**") for k in r["key_exprs"]):
                    putters |= {u for sid in policy["subjects"] for u in subjects[sid]}
    assert putters == {"gcs"}


def test_router_config_is_a_router_on_exactly_the_endpoints_with_login(tmp_path: Path) -> None:
    acl = load_acl(DEFAULT_ACL)
    cfg = router_config(["tcp/10.0.0.1:7449"], acl, tmp_path / "u.txt")
    assert cfg["mode"] == "router" and cfg["listen"]["endpoints"] == ["tcp/10.0.0.1:7449"]
    assert cfg["scouting"]["multicast"]["enabled"] is False
    assert cfg["transport"]["auth"]["usrpwd"] == {"dictionary_file": str(tmp_path / "u.txt")}
    assert cfg["access_control"] is acl
    with pytest.raises(ValueError, match="bad Zenoh endpoint"):
        router_config(["10.0.0.1:7449"], acl, "u.txt")


@pytest.mark.parametrize(
    ("acl", "needle"),
    [({"enabled": False}, "not enabled"),
     ({"enabled": True, "default_permission": "allow"}, 'must be "deny"')],
)  # fmt: skip
def test_an_acl_that_would_let_strangers_through_is_refused(acl: dict, needle: str) -> None:
    with pytest.raises(RouterError, match=needle):
        check_acl(acl)


@pytest.mark.parametrize(
    ("text", "needle"),
    [("", "empty"), ("gcs:pw\n\nbridge:pw\n", "line 2"), ("gcs\n", "line 1"),
     ("gcs:a\ngcs:b\n", "listed twice"), ("g/cs:pw\n", "bad user name")],
)  # fmt: skip
def test_a_bad_users_file_names_the_line(text: str, needle: str) -> None:
    with pytest.raises(RouterError, match=needle):
        parse_users(text)


def test_users_file_names_in_order() -> None:
    assert parse_users("gcs:a:b\nobserver:x y\n") == ["gcs", "observer"]


def test_password_file_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "ok").write_text("s3cret\n")
    assert read_password_file(tmp_path / "ok") == "s3cret"
    (tmp_path / "two").write_text("a\nb\n")
    for path, needle in ((tmp_path / "none", "not found"), (tmp_path / "two", "2 lines")):
        with pytest.raises(ValueError, match=needle):
            read_password_file(path)


@pytest.mark.parametrize(
    ("options", "needle"),
    [(ZenohOptions(listen=("tcp/127.0.0.1:1",), connect=("tcp/127.0.0.1:2",), mode="client"),
      "--listen does not go with --mode client"),
     (ZenohOptions(mode="client"), "needs --connect"),
     (ZenohOptions(connect=("tcp/127.0.0.1:2",), user="gcs"), "go together"),
     (ZenohOptions(mode="router"), "bad Zenoh mode")],
)  # fmt: skip
def test_inconsistent_session_options_are_one_line(options: ZenohOptions, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        check_options(options)


def test_the_password_never_shows(tmp_path: Path) -> None:
    o = ZenohOptions(connect=(ROUTER_DEFAULT_CONNECT,), mode="client", user="gcs", password="pw1")
    assert "pw1" not in repr(o) and "pw1" not in o.describe() and "as user gcs" in o.describe()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [(["router", "--users", "{d}/missing.txt"], "users file {d}/missing.txt not found"),
     (["router"], "needs --users FILE"),
     (["router", "--users", "{d}/users.txt", "--acl", "{d}/none.json5"], "ACL file"),
     (["twin", "--rover", "r", "--mode", "client", "--user", "twin", "--password-file",
       "{d}/missing.pw"], "password file {d}/missing.pw not found"),
     (["bridge", "--rover", "r", "--endpoint", "twin", "--mode", "client", "--listen",
       "tcp/127.0.0.1:1"], "--listen does not go with --mode client"),
     (["gcs", "--rover", "r", "--script", "{d}/x.toml", "--user", "gcs"], "go together")],
)  # fmt: skip
def test_bad_router_and_credential_arguments_are_one_line_and_exit_2(
    creds: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    rc = main([a.format(d=creds) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and needle.format(d=creds) in err, err


@pytest.mark.live
def test_the_router_refuses_a_port_in_use(creds: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc = main(["router", "--listen", ep(port), "--users", str(creds / "users.txt")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "in use" in err and ep(port) in err, err


@pytest.mark.live
def test_the_router_names_its_users_never_their_passwords_and_stops_on_sigint(
    creds: Path,
) -> None:
    (port,) = free_loopback_ports(1)
    p = spawn("router", "--listen", ep(port), "--users", str(creds / "users.txt"))
    try:
        line = first_line(p)
    finally:
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)  # a liveness bound on a shared machine, not a timing
    assert p.returncode == 0 and "stopped" in out, (out, err)
    assert "users gcs, bridge, twin, observer" in line, line
    assert not any(pw in line + out + err for pw in PASSWORDS.values()), line
