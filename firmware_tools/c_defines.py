"""The integer constants a C header defines, read as the compiler would see them: ``#define NAME
VALUE`` where VALUE is an integer literal (with its u / l suffixes), a macro defined above it,
or an arithmetic expression of those; and the enumerators of its plain ``enum { ... }`` lists.
The tests use it to check that C and Python agree on one definition (tests/test_hil_can_dbc.py,
tests/test_signing_eeprom_layout.py, tests/test_serial_gateway_c.py).

Function-like macros, strings and anything that is not integer arithmetic are left out.
"""

from __future__ import annotations

import ast
import operator
import re
from collections.abc import Callable
from pathlib import Path

_DEFINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+([A-Za-z_]\w*)[ \t]+(.+?)[ \t]*$", re.M)
_ENUM = re.compile(r"\benum\b[^{;]*\{([^}]*)\}", re.S)
_SUFFIX = re.compile(r"\b(0[xX][0-9A-Fa-f]+|\d+)[uUlL]+\b")
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_CAST = re.compile(r"\(\s*u?int\d+_t\s*\)")
_BINARY: dict[type, Callable[[int, int], int]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.LShift: operator.lshift,
    ast.RShift: operator.rshift,
    ast.BitOr: operator.or_,
    ast.BitAnd: operator.and_,
    ast.BitXor: operator.xor,
}
_UNARY: dict[type, Callable[[int], int]] = {
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
    ast.Invert: operator.invert,
}


def _evaluate(expr: str, known: dict[str, int]) -> int | None:
    """``expr`` (C integer arithmetic over literals and ``known`` names) as an int, or None when
    it is anything else. C's integer division truncates toward zero; these headers only divide
    non-negative values, where that is Python's floor division."""
    text = _CAST.sub("", _SUFFIX.sub(r"\1", expr)).replace("/", "//")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        return None

    def value(node: ast.AST) -> int:
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            return node.value
        if isinstance(node, ast.Name) and node.id in known:
            return known[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](value(node.left), value(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](value(node.operand))
        raise ValueError(ast.dump(node))

    try:
        return value(tree.body)
    except ValueError:
        return None


def c_defines(header: Path) -> dict[str, int]:
    """Every integer object-like macro of ``header`` by name, in the order defined (see the
    module docstring), then the enumerators of its plain enums (counted from 0, or from an
    explicit integer value)."""
    text = _COMMENT.sub(" ", header.read_text())
    text = re.sub(r"\\\n", " ", text)  # continued lines
    out: dict[str, int] = {}
    for name, expr in _DEFINE.findall(text):
        v = _evaluate(expr, out)
        if v is not None:
            out[name] = v
    for body in _ENUM.findall(text):
        nxt = 0
        for item in (i.strip() for i in body.split(",")):
            if not item:
                continue
            name, _, expr = (p.strip() for p in item.partition("="))
            if expr:
                v = _evaluate(expr, out)
                if v is None:
                    break
                nxt = v
            out[name] = nxt
            nxt += 1
    return out
