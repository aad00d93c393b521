"""A scenario as JSON-able data and back: what a mission log's sidecar and the twin's
``twin/scenario`` queryable carry, so a logged mission can be re-flown exactly."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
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


def _what_is_wrong(err: Mapping[str, Any]) -> str:
    """One pydantic error of a record's fields as a line naming the field."""
    loc = tuple(str(part) for part in err["loc"])
    where = ".".join(("scenario", *loc))
    if err["type"] == "unexpected_keyword_argument":
        owner = ".".join(("scenario", *loc[:-1]))
        return f"{owner} has unknown field {loc[-1]!r} (a newer spherebench?)"
    if err["type"] in ("dataclass_type", "dataclass_exact_type"):
        return f"{where} is not a table"
    return f"{where}: {err['msg']}"


def scenario_from_record(rec: dict[str, Any], src: str) -> Scenario:
    """The ``Scenario`` a ``scenario_record`` describes (MissionLogError naming ``src`` when it
    does not describe one: an unknown field, a wrong type or a value the scenario file would
    refuse)."""
    from pydantic import ValidationError

    from sim.scenario_fields import scenario_adapter

    if not isinstance(rec, dict) or "fields" not in rec:
        raise MissionLogError(f"{src}: bad scenario in the sidecar: scenario has no 'fields'")
    try:
        return scenario_adapter().validate_python(rec["fields"])
    except ValidationError as exc:
        first = _what_is_wrong(exc.errors()[0])
        raise MissionLogError(f"{src}: bad scenario in the sidecar: {first}") from None
