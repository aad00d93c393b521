"""A Zenoh router for benches across hosts, with login and access control.

Every bench process (twin, bridge, ground station, viewers) is a ``--mode client`` of one
router and logs in with a user name and password (Zenoh's usrpwd authentication, checked by
the router against its users file: one ``name:password`` line each). A session without valid
credentials is refused at once. The router's access control (a Zenoh ``access_control``
section, config/zenoh/acl.json5 by default) then decides, per user, which messages it may
send and receive on which keys; the shipped ACL denies by default and lets only the user
``gcs`` put on ``spherebench/*/gcs/tx``.

The router runs inside a Python process (``zenoh.open`` with ``mode: "router"``): the
``zenohd`` binary is not needed.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bus.session import (
    LEASE_MS,
    ROUTER_DEFAULT_LISTEN,
    check_endpoint,
    check_user,
    zenoh_error_line,
)

DEFAULT_ACL = Path(__file__).resolve().parents[1] / "config" / "zenoh" / "acl.json5"
"""The access-control file ``spherebench router`` uses unless told otherwise."""

_USERS_LINE = re.compile(r"^([^:\s]+):(.+)$")


class RouterError(ValueError):
    """A router that cannot be configured or opened (bad ACL or users file, port in use);
    one line naming the problem and the fix."""


@dataclass(frozen=True)
class RouterOptions:
    """What ``spherebench router`` was asked for: the endpoints it listens on (Zenoh endpoint
    strings), its access-control file (JSON5, an ``access_control`` section) and its users
    file (``name:password`` lines)."""

    listen: tuple[str, ...] = (ROUTER_DEFAULT_LISTEN,)
    acl: Path = DEFAULT_ACL
    users: Path | None = None


def parse_users(text: str, source: str = "users file") -> list[str]:
    """The user names in a users file's ``text`` (one ``name:password`` line each, as the
    router's usrpwd dictionary wants them); RouterError naming the first bad line."""
    names: list[str] = []
    lines = text.splitlines()
    if not lines:
        raise RouterError(f"{source} is empty: write one name:password line per user")
    for i, line in enumerate(lines, 1):
        m = _USERS_LINE.match(line)
        if m is None:
            raise RouterError(
                f"{source} line {i}: expected name:password (no blank lines, no comments)"
            )
        name = m.group(1)
        try:
            check_user(name)
        except ValueError as exc:
            raise RouterError(f"{source} line {i}: {exc}") from None
        if name in names:
            raise RouterError(f"{source} line {i}: user {name!r} is listed twice")
        names.append(name)
    return names


def acl_usernames(acl: dict[str, Any]) -> set[str]:
    """Every user name the ``access_control`` section ``acl`` gives rights to."""
    return {u for subject in acl.get("subjects") or () for u in subject.get("usernames") or ()}


def check_acl(acl: dict[str, Any], source: str = "ACL file") -> dict[str, Any]:
    """``acl`` if it is an enabled ``access_control`` section that denies by default, else
    RouterError: a router that lets through what no rule names would let anyone publish on
    gcs/tx."""
    if not acl.get("enabled"):
        raise RouterError(f"{source}: access_control is not enabled: set enabled: true")
    if acl.get("default_permission") != "deny":
        raise RouterError(
            f'{source}: default_permission must be "deny" (got '
            f"{acl.get('default_permission')!r}): only what a rule names may pass"
        )
    return acl


def router_config(
    listen: Iterable[str], acl: dict[str, Any], users_file: str | Path
) -> dict[str, Any]:
    """The router's Zenoh configuration (as a JSON object) for ``listen`` endpoints, the
    ``access_control`` section ``acl`` and the usrpwd ``users_file``: router mode, those
    endpoints only, no scouting, LEASE_MS lease."""
    eps = [check_endpoint(e) for e in listen]
    if not eps:
        raise RouterError("the router needs at least one --listen EP")
    return {
        "mode": "router",
        "listen": {"endpoints": eps},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {"tx": {"lease": LEASE_MS, "keep_alive": 4}},
            "auth": {"usrpwd": {"dictionary_file": str(users_file)}},
        },
        "access_control": acl,
    }


def load_acl(path: str | Path) -> dict[str, Any]:
    """The ``access_control`` section of the JSON5 file ``path`` (parsed by Zenoh itself,
    so its own checks of rule fields apply), checked by check_acl; RouterError, one line."""
    import zenoh

    p = Path(path)
    if not p.is_file():
        raise RouterError(f"ACL file {p} not found: give --acl FILE.json5 (see config/zenoh/)")
    try:
        acl = json.loads(zenoh.Config.from_file(str(p)).get_json("access_control"))
    except zenoh.ZError as exc:
        raise RouterError(f"ACL file {p}: {zenoh_error_line(exc)}") from None
    return check_acl(acl, f"ACL file {p}")


def load_users(path: str | Path | None) -> list[str]:
    """The user names in the users file ``path`` (parse_users); RouterError, one line."""
    if path is None:
        raise RouterError("the router needs --users FILE: one name:password line per user")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RouterError(f"users file {p} not found: one name:password line per user") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or type(exc).__name__
        raise RouterError(f"cannot read users file {p}: {reason}") from None
    return parse_users(text, f"users file {p}")


@dataclass
class OpenRouter:
    """An open router session, what it was configured with, and the ACL's users the users
    file does not list (they cannot log in)."""

    session: Any
    options: RouterOptions
    users: list[str]
    missing_users: list[str]

    def describe(self) -> str:
        """One line for the user: the router's id, endpoints, ACL and users."""
        line = (
            f"zenoh router {self.session.zid()} listening on {', '.join(self.options.listen)}; "
            f"access control {self.options.acl}; users {', '.join(self.users)}"
        )
        if self.missing_users:
            line += f"; the ACL names users without a password: {', '.join(self.missing_users)}"
        return line

    def close(self) -> None:
        """Close the router session (its clients see it go)."""
        self.session.close()


def open_router(options: RouterOptions) -> OpenRouter:
    """Check the ACL and users files and open the router; RouterError (one line) for a bad
    file, a bad endpoint or a port in use."""
    import zenoh

    acl = load_acl(options.acl)
    users = load_users(options.users)
    try:
        cfg = router_config(options.listen, acl, Path(options.users).resolve())  # type: ignore[arg-type]
    except ValueError as exc:
        raise RouterError(str(exc)) from None
    try:
        session = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
    except zenoh.ZError as exc:
        raise RouterError(f"cannot open the router: {zenoh_error_line(exc)}") from None
    missing = sorted(acl_usernames(acl) - set(users))
    return OpenRouter(session, options, users, missing)


__all__ = [
    "DEFAULT_ACL",
    "OpenRouter",
    "RouterError",
    "RouterOptions",
    "acl_usernames",
    "check_acl",
    "load_acl",
    "load_users",
    "open_router",
    "parse_users",
    "router_config",
]
