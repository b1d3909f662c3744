"""Staging folders and their owner records; the private folders of a process.

A staging folder, ``.NAME.XXXXXXXX.lagcons-tmp``, is where a write of the folder
NAME is put together; its owner record, beside it (its name + ``.owner``), names
the process, host and boot that made it and, once it starts moving files, what
it carried and what it wrote. Here: the names (:func:`_staging_of`,
:func:`_root_target`), the records (:func:`_read_record`, :func:`_write_record`,
:func:`_owner_gone`), whether a folder is this process's own staging folder, and
:func:`_clear`, which empties a staging folder (or the previous output a swap left
at its path) removing only what lagcons wrote. Also :func:`private_folder` and
:func:`remove_private_folder`: temporary folders of one process, removed by a later
one when their owner is provably gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .atomic import atomic_write_text
from .fs import _is_component, _same_inode, _signature
from .signals import signals_held

_STAGING_SUFFIX = ".lagcons-tmp"
#: a staging folder's owner record is beside it: its name + this
_RECORD_SUFFIX = ".owner"
#: a staging folder's name: "." + the target's name + "." + mkdtemp's 8 characters + suffix
_STAGING_NAME = re.compile(r"^\.(?P<target>.+)\.[a-z0-9_]{8}\.lagcons-tmp$")


def _boot_id() -> str:
    """This boot's id (Linux), or '' where there is none."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text(encoding="ascii").strip()
    except OSError:
        return ""


def _owner() -> dict[str, Any]:
    """The owner record of a staging folder made by this process."""
    import socket

    return {"pid": os.getpid(), "host": socket.gethostname(), "boot": _boot_id()}


def _owner_gone(owner: dict[str, Any]) -> bool:
    """Whether the process an owner record names is provably gone (same host only)."""
    import socket

    pid = owner.get("pid")
    if owner.get("host") != socket.gethostname() or not isinstance(pid, int) or pid <= 0:
        return False
    boot = _boot_id()
    if boot and owner.get("boot") and owner.get("boot") != boot:
        return True  # the machine rebooted since
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # it exists (another user's)
        return False
    return False


def _record_path(folder: Path) -> Path:
    """The owner record of a staging folder: beside it, so that it never moves with it."""
    return folder.parent / f"{folder.name}{_RECORD_SUFFIX}"


def _read_record(folder: Path) -> dict[str, Any] | None:
    """The owner record of a staging folder, or None when it has none or one that is not
    lagcons's (unreadable, or naming anything but entries of the folder and its target)."""
    try:
        record = json.loads(_record_path(folder).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(record, dict) or not _is_component(str(record.get("target", ""))):
        return None
    names = [*record.get("linked", []), *record.get("moved", []), *record.get("outputs", [])]
    drop = record.get("drop", {})
    old = record.get("old")
    if (
        not all(isinstance(n, str) and _is_component(n) for n in [*names, *drop])
        or not isinstance(drop, dict)
        or (old is not None and _staging_of(str(old)) != record["target"])
    ):
        return None
    return record


def _write_record(folder: Path, record: dict[str, Any]) -> None:
    atomic_write_text(_record_path(folder), json.dumps(record) + "\n")


def _staging_of(name: str) -> str | None:
    """The folder a staging folder's name is for (one level), or None if not one."""
    m = _STAGING_NAME.match(name)
    return None if m is None else m.group("target")


def _root_target(name: str) -> str | None:
    """The folder a staging folder's name is for, through any nesting; None if not one."""
    inner = _staging_of(name)
    return None if inner is None else _root_target(inner) or inner


def _is_own_staging(path: Path) -> bool:
    """Whether ``path`` is a staging folder made by this very process."""
    if _STAGING_NAME.match(path.name) is None or not path.is_dir() or path.is_symlink():
        return False
    record = _read_record(path)
    mine = _owner()
    return record is not None and all(record.get(k) == mine[k] for k in ("pid", "host"))


def _move_back(folder: Path, names: Iterable[str], target: Path) -> list[str]:
    """Rename each of ``names`` that is in ``folder`` into ``target`` (where the name is
    free); return those that could not be."""
    left = []
    for name in names:
        src = folder / name
        if not os.path.lexists(src):
            continue
        try:
            if os.path.lexists(target / name):
                raise FileExistsError(name)
            os.rename(src, target / name)
        except OSError:
            left.append(name)
    return left


def _clear(folder: Path, record: dict[str, Any], target: Path) -> list[str]:
    """Empty and remove a staging folder, or the previous output the swap left at its
    path, removing only what lagcons wrote; return the names it had to leave.

    The record says which it is: the staging folder keeps the inode it was made with.
    From the staging folder the hard links of the user's files go when ``target``
    still holds the same files, and lagcons's new files go. From the previous output,
    the user's entries still there (a process killed while moving them) move into
    ``target``, the user's files go when ``target`` holds the same file (hard links),
    and lagcons's old files go when unchanged since they were checked. A record made
    before any commit (only new lagcons files inside) lets the whole folder go. The
    record goes with the folder.
    """
    old = folder.parent / str(record.get("old")) if record.get("old") else None
    if old is not None and old.is_dir() and not old.is_symlink():  # a swap of two renames
        with contextlib.suppress(OSError):
            if not target.exists():  # killed between them: the previous output goes back
                os.rename(old, target)
            elif os.path.lexists(folder):  # before them: the empty folder made for them
                os.rmdir(old)
            else:  # after them: the previous output, to be cleared from here
                os.rename(old, folder)
    try:
        here = os.lstat(folder)
    except FileNotFoundError:
        _record_path(folder).unlink(missing_ok=True)
        return []
    if record.get("phase") != "commit":
        shutil.rmtree(folder, ignore_errors=True)
        left = sorted(os.listdir(folder)) if folder.exists() else []
    else:
        staging = here.st_ino == record.get("ino")
        left = [] if staging else _move_back(folder, record.get("moved", []), target)
        drop = record.get("drop", {})
        for entry in sorted(os.listdir(folder)):
            path = folder / entry
            try:
                if entry in left:
                    continue
                if entry in record.get("linked", []) and _same_inode(path, target / entry):
                    os.unlink(path)
                elif staging and entry in record.get("outputs", []):
                    os.unlink(path)
                elif not staging and _signature(os.lstat(path)) == drop.get(entry):
                    os.unlink(path)
                else:
                    left.append(entry)
            except OSError:
                left.append(entry)
        if not left:
            with contextlib.suppress(OSError):
                os.rmdir(folder)
    if not folder.exists():
        _record_path(folder).unlink(missing_ok=True)
    return left


_PRIVATE_RECORD = ".lagcons-owner"


def private_folder(prefix: str) -> Path:
    """A new folder of this process's own (mode 0700) in the system's temporary folder,
    ``PREFIX-XXXXXXXX``, holding an owner record; the folders of the same prefix whose
    owner is provably gone (a process killed outright) are removed first."""
    parent = Path(tempfile.gettempdir())
    for q in parent.glob(f"{prefix}-*"):
        try:
            owner = json.loads((q / _PRIVATE_RECORD).read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):
            continue  # not provably lagcons's
        if isinstance(owner, dict) and not q.is_symlink() and _owner_gone(owner):
            shutil.rmtree(q, ignore_errors=True)
    folder = Path(tempfile.mkdtemp(prefix=f"{prefix}-", dir=parent))
    (folder / _PRIVATE_RECORD).write_text(json.dumps(_owner()) + "\n", encoding="utf-8")
    return folder


def remove_private_folder(folder: Path) -> None:
    """Remove a folder made by :func:`private_folder` and everything in it."""
    with signals_held():
        shutil.rmtree(folder, ignore_errors=True)
