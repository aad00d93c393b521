"""What a scenario field accepts, declared on the field: the scalar types and ``Rule`` markers
``sim.scenario_model`` puts in its ``Annotated`` field types, and the pydantic adapter that
validates a ``Scenario`` with them (every field's error in one pass).

Nothing here imports pydantic until a scenario is validated: ``spherebench --help`` imports the
model but never validates one.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Annotated, Any

if TYPE_CHECKING:
    from pydantic import TypeAdapter

    from sim.scenario_model import Scenario

RULE_ERROR = "scenario_rule"
"""pydantic's error type for a value a ``Rule`` refuses; the error's message is the Rule's."""
CHECK_VALUES = "check_values"
"""Validation context key: ``{CHECK_VALUES: False}`` skips every Rule (types are still checked),
to build a scenario from values already reported."""

PYDANTIC_CONFIG = {"extra": "forbid", "allow_inf_nan": False}
"""Every scenario dataclass's ``__pydantic_config__``: an unknown key, NaN or inf is an error."""


class _Strict:
    """Marker: a scalar taken only as itself (no "1.5" for a number, no 1 for true, no 3.0 for
    an integer; an integer is still a number)."""

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        schema = handler(source)
        schema["strict"] = True
        return schema


_STRICT = _Strict()
Number = Annotated[float, _STRICT]
Integer = Annotated[int, _STRICT]
Flag = Annotated[bool, _STRICT]
Text = Annotated[str, _STRICT]
Rows3 = tuple[tuple[Number, Number, Number], ...]
"""A timed table of ``[t, a, b]`` rows."""
Rows2 = tuple[tuple[Number, Number], ...]
"""A table of ``[t_from, t_to]`` rows."""


class Rule:
    """A check of one field's value, run by pydantic once the value has its type:
    ``problem(value)`` is None for a good value, else the error's words, in which ``{v}`` is
    the validated value and ``{given}`` the value as given."""

    def __init__(self, problem: Callable[[Any], str | None]) -> None:
        self.problem = problem

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import PydanticCustomError, core_schema

        def check(given: Any, validate: Callable[[Any], Any], info: Any) -> Any:
            value = validate(given)
            if (info.context or {}).get(CHECK_VALUES, True):
                says = self.problem(value)
                if says is not None:
                    text = says.format(v=value, given=given)
                    raise PydanticCustomError(RULE_ERROR, "{says}", {"says": text})
            return value

        return core_schema.with_info_wrap_validator_function(check, handler(source))


def rule(test: Callable[[Any], bool], says: str) -> Rule:
    """A Rule that refuses a value ``test`` is false for, with the words ``says``."""
    return Rule(lambda v: None if test(v) else says)


def within(lo: float, hi: float, unit: str = "", *, above: bool = False, note: str = "") -> Rule:
    """``lo <= value <= hi`` (``lo < value`` when ``above``), in ``unit``; ``note`` follows the
    range in the error."""
    span = f"{lo:g}..{hi:g}" + (f" {unit}" if unit else "") + note

    def test(v: float) -> bool:
        return (lo < v if above else lo <= v) and v <= hi

    return rule(test, f"must be within {span}, got {{v}}")


def one_of(choices: Iterable[str] | Callable[[], Iterable[str]], *, quoted: bool = False) -> Rule:
    """One of ``choices`` (or of what the callable returns, asked when a value is checked);
    ``quoted``: the error quotes them."""

    def problem(v: str) -> str | None:
        names = tuple(choices() if callable(choices) else choices)
        if v in names:
            return None
        return f"must be one of {', '.join(map(repr, names) if quoted else names)}, got {{v!r}}"

    return Rule(problem)


def timed_rows(row_ok: Callable[[tuple[float, ...]], bool] | None = None, says: str = "") -> Rule:
    """A timed table: the first row at t >= 0, times increasing strictly, and (with ``row_ok``)
    every row passing ``row_ok``, else the error ``says``."""

    def problem(rows: tuple[tuple[float, ...], ...]) -> str | None:
        times = [r[0] for r in rows]
        if times and times[0] < 0:
            return "must start at t >= 0"
        if not all(b > a for a, b in itertools.pairwise(times)):
            return "times must increase strictly"
        if row_ok is not None and not all(map(row_ok, rows)):
            return says
        return None

    return Rule(problem)


@functools.cache
def scenario_adapter() -> TypeAdapter[Scenario]:
    """The pydantic adapter that validates a ``Scenario`` (from its fields as plain data: tables
    as dicts, tables of rows as lists or tuples), every field's rules included."""
    from pydantic import TypeAdapter

    from sim.scenario_model import Scenario

    return TypeAdapter(Scenario)
