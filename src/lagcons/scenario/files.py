"""Reading a scenario or study file, names, and the shipped scenarios.

:func:`read_toml` refuses, before anything is parsed, what lagcons does not read: a
missing file or a folder, a file larger than :data:`MAX_FILE_BYTES`, text that is not
UTF-8 or not TOML, tables and arrays nested deeper than :data:`MAX_DEPTH`.
:func:`name_problem` and :func:`name_message` say why a scenario's or study's name
cannot be a folder's name (:data:`NAME_RULE`); :func:`scenarios_dir` and
:func:`shipped_scenario` find the files shipped with the package.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ..errors import ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "MAX_NAME_BYTES",
    "NAME_RULE",
    "name_problem",
    "name_message",
    "read_toml",
    "scenarios_dir",
    "shipped_scenario",
]

#: The largest scenario or study file [bytes] lagcons reads, and the deepest nesting of
#: its tables and arrays (a scenario needs 4).
MAX_FILE_BYTES = 16 * 2**20
MAX_DEPTH = 32
#: The longest name [bytes of UTF-8]: a folder's name, its staging folder's
#: (".NAME.XXXXXXXX.lagcons-tmp") within the usual 255-byte limit.
MAX_NAME_BYTES = 200
_RESERVED_NAMES = frozenset(
    [
        "CON",
        "PRN",
        "AUX",
        "NUL",
        *(f"COM{k}" for k in range(1, 10)),
        *(f"LPT{k}" for k in range(1, 10)),
    ]
)
#: what a scenario's or study's name may be (it becomes a folder's name)
NAME_RULE = (
    "a single folder name: not empty, no '/' or '\\', no control characters, not starting "
    f"with '.' or a space, not a reserved device name (CON, NUL, COM1, ...), at most "
    f"{MAX_NAME_BYTES} bytes"
)


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a scenario's or study's name (a folder's name), or None.

    A name is one path component: not empty, no separator, no control or
    bidirectional-format character, no leading '.' (hidden, and lagcons's own
    staging folders) or leading/trailing space, not a reserved device name, at most
    :data:`MAX_NAME_BYTES` bytes.
    """
    import unicodedata

    if not name.strip():
        return "is empty"
    if name in (".", ".."):
        return "is a path step, not a name"
    if "/" in name or "\\" in name:
        return "contains a path separator"
    bad = next((c for c in name if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Zl", "Zp")), None)
    if bad is not None:
        return f"contains the control or format character U+{ord(bad):04X}"
    if name.startswith("."):
        return "starts with '.'"
    if name != name.strip():
        return "starts or ends with a space"
    if name.split(".")[0].upper().rstrip() in _RESERVED_NAMES:
        return "is a reserved device name"
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        return f"is {len(name.encode('utf-8'))} bytes long"
    return None


def name_message(name: str, *, given: bool) -> str | None:
    """The error text for a bad name (:func:`name_problem`), or None for a good one;
    ``given``: the file sets ``name`` (else it is the file's stem)."""
    problem = name_problem(name)
    if problem is None:
        return None
    stem = "" if given else " (the file's name without .toml; give a name = key)"
    return f"{name!r} {problem}{stem}; a name is {NAME_RULE}"


def _depth_problem(document: Any) -> str | None:
    """'nested N levels deep' when ``document``'s tables and arrays nest deeper than
    MAX_DEPTH (walked without recursion), else None."""
    stack = [(document, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            return (
                f"its tables and arrays are nested more than {MAX_DEPTH} levels deep "
                "(a scenario needs 4)"
            )
        children = node.values() if isinstance(node, dict) else node
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return None


def read_toml(path: Path, reader: Any, what: str = "scenario file") -> tuple[str, dict[str, Any]]:
    """The text and document of a scenario or study file (``what``), refusing
    (``reader.error``) a missing file or a folder, a file larger than MAX_FILE_BYTES, not
    UTF-8, not TOML, or nested deeper than MAX_DEPTH."""
    file = str(path)
    if path.is_dir():
        inside = sorted(f.name for f in path.glob("*.toml"))
        hint = f"; it holds {', '.join(inside[:5])}" if inside else " (with no .toml file in it)"
        reader.error(f"is a directory, not a {what}{hint}", None, file, "a .toml file")
    if not path.is_file():
        reader.error(f"no such {what}", None, file, "an existing .toml file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            reader.error(
                f"is {size / 2**20:.1f} MiB, more than lagcons reads "
                f"({MAX_FILE_BYTES // 2**20} MiB)",
                None,
                file,
                f"a file of at most {MAX_FILE_BYTES // 2**20} MiB",
            )
        data = path.read_bytes()
    except OSError as exc:
        reader.error(f"cannot be read: {exc.strerror or exc}", None, file, "a readable file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        reader.error(
            f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            "TOML files are UTF-8",
            None,
            file,
            "a UTF-8 encoded TOML file",
        )
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        reader.error(f"not valid TOML: {exc}", None, None, "a TOML document")
    except RecursionError:
        doc = None
    deep = _depth_problem(doc) if doc is not None else "it is nested too deeply to read"
    if deep is not None:
        valid = f"tables and arrays at most {MAX_DEPTH} levels deep"
        reader.error(f"{deep}; lagcons reads {valid}", None, None, valid)
    assert doc is not None
    return text, doc


def scenarios_dir() -> Path:
    """The folder of the scenario files shipped with the package (``lagcons/scenario/shipped``)."""
    return Path(__file__).resolve().parent / "shipped"


def shipped_scenario(name: str) -> Path:
    """Path of a shipped scenario by stem (``"paper_switching"``, ``"paper_switching_delays"``)."""
    path = scenarios_dir() / f"{name}.toml"
    if not path.is_file():
        valid = sorted(p.stem for p in scenarios_dir().glob("*.toml"))
        raise ScenarioError(
            f"no shipped scenario named {name!r}; shipped: {', '.join(valid)}",
            value=name,
            valid=valid,
        )
    return path
