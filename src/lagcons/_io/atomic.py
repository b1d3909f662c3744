"""Atomic files: a file path is written into a temporary file beside it, then renamed over it.

:func:`check_file_target` (what may be written over), :func:`atomic_write` and
:func:`atomic_write_text`; and the helpers every writer of :mod:`lagcons._io` shares:
the umask, the one-line :class:`~lagcons.errors.OutputError` of an ``OSError``,
parent folders, a file's SHA-256.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from ..errors import OutputError
from .signals import signals_held


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _os_error(exc: OSError, what: str, path: Path) -> OutputError:
    reason = exc.strerror or type(exc).__name__
    return OutputError(
        f"cannot {what} {str(path)!r} ({reason}); choose a writable location",
        value=str(path),
        valid="a writable path",
    )


def _first_non_folder_parent(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` that is not a folder, if any."""
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            return None if parent.is_dir() else parent
    return None  # pragma: no cover - '/' exists


def _make_parents(folder: Path) -> None:
    bad = _first_non_folder_parent(folder / "x")
    if bad is not None:
        raise OutputError(
            f"{str(bad)!r} is a file, not a folder: cannot write under it",
            value=str(folder),
            valid="a path whose parents are folders",
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError as exc:
        raise OutputError(
            f"{str(folder)!r} exists and is not a folder", value=str(folder), valid="a folder"
        ) from exc
    except OSError as exc:
        raise _os_error(exc, "create the folder", folder) from exc


def check_file_target(path: str | os.PathLike[str]) -> Path:
    """Validate ``path`` as a file to (over)write and return it absolute.

    Refused (:class:`~lagcons.errors.OutputError`): an existing directory, a
    symbolic link, anything but a regular file, or a path under a regular file.
    """
    p = Path(path).absolute()
    if p.is_symlink():
        raise OutputError(
            f"{str(p)!r} is a symbolic link: lagcons does not write over links",
            value=str(p),
            valid="a new file or an existing regular file",
        )
    if p.is_dir():
        raise OutputError(f"{str(p)!r} is a folder, not a file", value=str(p), valid="a file path")
    if p.exists() and not p.is_file():
        raise OutputError(
            f"{str(p)!r} is not a regular file", value=str(p), valid="a regular file path"
        )
    bad = _first_non_folder_parent(p)
    if bad is not None:
        raise OutputError(
            f"{str(bad)!r} is a file, not a folder: cannot write {p.name!r} under it",
            value=str(p),
            valid="a path whose parents are folders",
        )
    return p


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it over ``path``.

    The result is complete or absent; an existing file keeps its permissions, a
    new one gets the usual ``0666 & ~umask``. Errors (full disk, read-only
    folder, a folder at ``path``, ...) raise :class:`~lagcons.errors.OutputError`
    naming the path; the temporary file is removed.
    """
    p = check_file_target(path)
    _make_parents(p.parent)
    mode = stat.S_IMODE(p.stat().st_mode) if p.is_file() else 0o666 & ~_umask()
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".lagcons-tmp", dir=p.parent)
    except OSError as exc:
        raise _os_error(exc, "write in", p.parent) from exc
    try:
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
            with signals_held():
                os.replace(tmp, p)
        except OSError as exc:
            raise _os_error(exc, "write", p) from exc
    except BaseException:
        with signals_held(), contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write` of a UTF-8 text."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda f: f.write(data))


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
