"""The scenario reader: value checks whose errors name the file and the key.

:class:`_Reader` is what every section of the parser (and :mod:`.network_keys`, through
its protocol) reads values with: tables with their allowed keys (the nearest valid key
suggested), numbers, angles written as expressions (``"-2*pi/3"``), integers, vectors,
matrices, choices and gains; each refusal is a :class:`~lagcons.errors.ScenarioError`.
"""

from __future__ import annotations

import ast
import difflib
import math
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from .._validation import plural
from ..errors import ScenarioError


class _Reader:
    """Validation helpers that raise ScenarioError naming the file and the key."""

    def __init__(self, file: str) -> None:
        self.file = file

    def error(
        self, message: str, key: str | None, value: Any = None, valid: Any = None
    ) -> NoReturn:
        raise ScenarioError(message, file=self.file, key=key, value=value, valid=valid)

    def table(self, value: Any, key: str, allowed: Sequence[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.error(f"{value!r} is not a table", key, value, "a TOML table")
        for k in value:
            if k not in allowed:
                near = difflib.get_close_matches(k, allowed, n=1, cutoff=0.5)
                hint = f"; did you mean '{near[0]}'?" if near else ""
                where = f"{key}.{k}" if key else k
                self.error(
                    f"unknown key '{k}'{hint} (valid keys: {', '.join(allowed)})",
                    where,
                    k,
                    list(allowed),
                )
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, str):
            try:
                return _angle_expression(value)
            except ValueError:
                self.error(
                    f"{value!r} is not a number nor an expression such as '-2*pi/3'",
                    key,
                    value,
                    "a number, or a string of numbers, pi, + - * / and parentheses",
                )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.error(f"{value!r} is not a number", key, value, "a number")
        x = float(value)
        if not math.isfinite(x):
            self.error(f"{value!r} is not finite", key, value, "a finite number")
        return x

    def positive(self, value: Any, key: str) -> float:
        x = self.number(value, key)
        if x <= 0:
            self.error(f"{value!r} is not > 0", key, value, "a number > 0")
        return x

    def integer(self, value: Any, key: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.error(f"{value!r} is not an integer >= {minimum}", key, value, f">= {minimum}")
        return int(value)

    def vector(self, value: Any, key: str, size: int | None = None) -> tuple[float, ...]:
        if not isinstance(value, list):
            self.error(f"{value!r} is not a list of numbers", key, value, "a list of numbers")
        out = tuple(self.number(x, f"{key}[{k}]") for k, x in enumerate(value))
        if size is not None and len(out) != size:
            self.error(f"{plural(len(out), 'number')} given", key, value, f"{size} numbers")
        return out

    def matrix(self, value: Any, key: str) -> list[list[float]]:
        if not isinstance(value, list) or not value:
            self.error(f"{value!r} is not a list of rows", key, value, "a list of rows")
        rows = [list(self.vector(r, f"{key}[{k}]")) for k, r in enumerate(value)]
        if len({len(r) for r in rows}) != 1:
            self.error("rows of different lengths", key, value, "rows of one length")
        return rows

    def choice(self, value: Any, key: str, valid: Sequence[str]) -> str:
        if value not in valid:
            near = difflib.get_close_matches(str(value), valid, n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            self.error(
                f"{value!r} is not one of {', '.join(map(repr, valid))}{hint}",
                key,
                value,
                list(valid),
            )
        return str(value)

    def gain(self, value: Any, key: str) -> Any:
        """A scalar, a matrix, or a list of scalars/matrices (one per robot)."""
        if isinstance(value, list) and value and isinstance(value[0], list):
            if value[0] and isinstance(value[0][0], list):
                return [np.array(self.matrix(g, f"{key}[{k}]")) for k, g in enumerate(value)]
            return np.array(self.matrix(value, key))
        if isinstance(value, list):
            return [self.positive(g, f"{key}[{k}]") for k, g in enumerate(value)]
        return self.positive(value, key)


_ALLOWED_NODES = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.USub,
    ast.UAdd,
    ast.Constant,
    ast.Name,
    ast.Load,
)


def _angle_expression(text: str) -> float:
    """Evaluate numbers, ``pi``, + - * / and parentheses (``"-2*pi/3"``); ValueError otherwise."""
    if len(text) > 200:  # an angle, not a program: also keeps ast and eval shallow
        raise ValueError(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError):
        raise ValueError(text) from None
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise ValueError(text)
        if isinstance(node, ast.Name) and node.id != "pi":
            raise ValueError(text)
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, (int, float))
        ):
            raise ValueError(text)
    try:
        value = float(eval(compile(tree, "<angle>", "eval"), {"__builtins__": {}}, {"pi": math.pi}))
    except ZeroDivisionError:
        raise ValueError(text) from None
    if not math.isfinite(value):
        raise ValueError(text)
    return value


def _positive_number(value: Any, file: str, key: str) -> float:
    return _Reader(file).positive(value, key)
