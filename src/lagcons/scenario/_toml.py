"""TOML text for scenario records: values changed in place (comments kept), or a document written.

:func:`edited` returns a TOML text equal to a document with some values changed:
the original text with each changed value's token replaced where that is
unambiguous (the user's comments and layout stay), else :func:`dumps` of the
changed document. Either way the result is parsed back and compared with the
intended document before it is returned.
"""

from __future__ import annotations

import copy
import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = ["dumps", "edited", "literal"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else _string(key)


def _string(text: str) -> str:
    # JSON's escapes are TOML's; DEL must be escaped in TOML and JSON leaves it
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def literal(value: Any) -> str:
    """``value`` as an inline TOML value (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {literal(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(literal(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _emit(table: Mapping[str, Any], prefix: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)}
    for k, v in scalars.items():
        lines.append(f"{_key(k)} = {literal(v)}")
    for k, v in table.items():
        name = f"{prefix}{_key(k)}"
        if isinstance(v, dict):
            lines.extend(["", f"[{name}]"])
            _emit(v, f"{name}.", lines)
        elif _is_table_array(v):
            for item in v:
                lines.extend(["", f"[[{name}]]"])
                _emit(item, f"{name}.", lines)


def dumps(document: Mapping[str, Any]) -> str:
    """A TOML text of ``document`` (scalars first, then tables and arrays of tables)."""
    lines: list[str] = []
    _emit(document, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _set(document: dict[str, Any], path: Sequence[str | int], value: Any) -> None:
    node: Any = document
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value


def _get(document: Mapping[str, Any], path: Sequence[str | int]) -> Any:
    node: Any = document
    for part in path:
        node = node[part]
    return node


def _in_place(text: str, document: Mapping[str, Any], path: Sequence[str | int], value: Any) -> str:
    """``text`` with the token of every ``key = token`` assignment of the key that holds the
    old value replaced (:func:`edited` then checks that only the intended one changed)."""
    key = path[-1]
    if not isinstance(key, str):
        return text
    old = _get(document, path)
    names = "|".join(re.escape(k) for k in {key, _string(key), f"'{key}'"})
    pattern = re.compile(
        rf"(?m)((?:^|[{{,])[ \t]*(?:{names})[ \t]*=[ \t]*)([^,}}#\n]+?)([ \t]*(?:[,}}#]|$))"
    )
    hits = []
    for m in pattern.finditer(text):
        try:
            if tomllib.loads(f"x = {m.group(2)}")["x"] == old:
                hits.append(m)
        except tomllib.TOMLDecodeError:
            continue
    for m in reversed(hits):
        text = text[: m.start(2)] + literal(value) + text[m.end(2) :]
    return text


def edited(text: str, changes: Mapping[tuple[str | int, ...], Any]) -> tuple[str, bool]:
    """A TOML text equal to ``text``'s document with ``changes`` (key path -> value) set.

    Returns ``(text, kept)``: ``kept`` is True when the original text was edited in
    place (comments and layout kept), False when the document had to be written
    anew (:func:`dumps`). The result is checked to parse to the intended document.
    """
    document = tomllib.loads(text)
    intended = copy.deepcopy(document)
    for path, value in changes.items():
        _set(intended, path, value)
    out = text
    for path, value in changes.items():
        out = _in_place(out, document, path, value)
    try:
        if tomllib.loads(out) == intended:
            return out, True
    except tomllib.TOMLDecodeError:
        pass
    out = dumps(intended)
    if tomllib.loads(out) != intended:  # pragma: no cover - a bug in dumps
        raise ValueError("cannot write the scenario as TOML")
    return out, False
