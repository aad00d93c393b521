"""A scenario as JSON-able data and back: what a mission log's sidecar and the twin's
``twin/scenario`` queryable carry, so a logged mission can be re-flown exactly."""

from __future__ import annotations

import dataclasses
import hashlib
import typing
from pathlib import Path
from typing import Any

from protocol.mission_log import MissionLogError
from sim.scenario import Scenario


def scenario_record(scenario: Scenario, toml_path: Path | None = None) -> dict[str, Any]:
    """A ``Scenario`` as JSON-able data: its name and every field (so the twin can
    be rebuilt exactly, overrides included), plus the TOML file's path, text and sha256 when
    the caller knows it."""
    rec: dict[str, Any] = {"name": scenario.name, "fields": dataclasses.asdict(scenario)}
    if toml_path is not None:
        text = Path(toml_path).read_text(encoding="utf-8")
        rec["toml"] = {
            "path": str(toml_path),
            "sha256": hashlib.sha256(text.encode()).hexdigest(),
            "text": text,
        }
    return rec


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ValueError(f"{where} is not a table")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where} has unknown field {unknown[0]!r} (a newer spherebench?)")
    kw = {}
    for name, value in data.items():
        t = hints[name]
        kw[name] = (
            _build(t, value, f"{where}.{name}") if dataclasses.is_dataclass(t) else _tuples(value)
        )
    return cls(**kw)


def scenario_from_record(rec: dict[str, Any], src: str) -> Scenario:
    """The ``Scenario`` a ``scenario_record`` describes (MissionLogError naming ``src`` when it
    does not describe one)."""
    try:
        if not isinstance(rec, dict) or "fields" not in rec:
            raise ValueError("scenario has no 'fields'")
        return _build(Scenario, rec["fields"], "scenario")
    except (ValueError, TypeError) as exc:
        raise MissionLogError(f"{src}: bad scenario in the sidecar: {exc}") from None


# --- reading ------------------------------------------------------------------------------
