"""Output folders: :class:`OutputFolder`, the folder rule of :mod:`lagcons._io`.

What an existing folder holds and which of its files are lagcons's (its manifest,
:data:`MANIFEST`), the refusals made before a write starts, and the commit: the
user's entries carried into the staging folder, the manifest written, one exchange
of the two folders, the previous output cleared.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import _phase
from ..errors import OutputError
from . import fs
from .atomic import (
    _digest,
    _first_non_folder_parent,
    _make_parents,
    _os_error,
    _umask,
    atomic_write_text,
)
from .fs import _fs_flag, _fsync_folder, _is_component, _is_cwd, _signature
from .lock import FolderLock
from .signals import signals_held
from .staging import (
    _RECORD_SUFFIX,
    _STAGING_SUFFIX,
    _clear,
    _is_own_staging,
    _owner,
    _owner_gone,
    _read_record,
    _record_path,
    _root_target,
    _write_record,
)

MANIFEST = ".lagcons-manifest.json"
"""The file that marks a folder as lagcons output and lists the files lagcons wrote there."""
_MANIFEST_FORMAT = "lagcons-output"
_MANIFEST_VERSION = 1


def _listing(names: Iterable[str], limit: int = 4) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


@dataclass
class _Survey:
    """What an existing output folder holds, as a write of ``names`` sees it."""

    entries: dict[str, os.stat_result] = field(default_factory=dict)
    has_manifest: bool = False
    #: listed in the manifest, a name the writer writes, unchanged: lagcons's
    owned: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: listed, a name the writer writes, but changed since (the user's now)
    changed: list[str] = field(default_factory=list)
    #: the folder's device (a subfolder on another one is a mount point)
    device: int = 0


class OutputFolder:
    """A folder lagcons writes its files into, following the folder rule of this module.

    Parameters
    ----------
    path:
        The folder (created when missing, parents included).
    force:
        Write into a folder lagcons did not write, replacing files of the output's
        names; nothing else is touched.
    names:
        The names of the files this write will write (``lagcons run``: its outputs).
        They are checked at construction, before a long computation: a file of one
        of these names that lagcons did not write is refused there, not after the run.
    known:
        Every name an output of this kind may hold (``lagcons run``: its outputs with
        and without ``--html``; default ``names``). Only manifest entries of these
        names, and of the files being written, count as lagcons's.
    hint:
        How the caller can choose another folder, for the refusal message
        (e.g. ``"--out NEW"``); ``force_hint`` likewise for ``force``.

    The checks run at construction and again under the folder's lock when files are
    moved into place (:meth:`commit`). :attr:`warnings` collects what a caller
    should tell the user after a commit that succeeded (a previous output that could
    not be removed in full).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        force: bool = False,
        names: Iterable[str] | None = None,
        known: Iterable[str] | None = None,
        hint: str = "another folder",
        force_hint: str = "force=True",
    ) -> None:
        self.path = Path(path).absolute()
        self.force = bool(force)
        self.names = None if names is None else frozenset(names)
        self.known = self.names if known is None else frozenset(known) | (self.names or set())
        self.warnings: list[str] = []
        self._hint = hint
        self._force_hint = force_hint
        self._lock = FolderLock(self.path, hint=hint)
        self._record: dict[str, Any] = {}
        # a folder this process is staging into is written directly
        self._direct = _is_own_staging(self.path)
        if not self._direct:
            self._check_path()
            if self.path.is_dir():
                self._plan(self._survey(self.known), self.names or frozenset(), True)

    # -- what is there ---------------------------------------------------------
    def _refuse(self, text: str, valid: str) -> OutputError:
        return OutputError(text, value=str(self.path), valid=valid)

    def _check_path(self) -> None:
        p = self.path
        if p.is_symlink():
            raise self._refuse(
                f"{str(p)!r} is a symbolic link: lagcons writes only into real folders; "
                f"choose {self._hint}",
                "a new or lagcons-written folder",
            )
        if p.exists() and not p.is_dir():
            raise self._refuse(
                f"{str(p)!r} is a file, not a folder; choose {self._hint}",
                "a new or lagcons-written folder",
            )
        bad = _first_non_folder_parent(p)
        if bad is not None:
            raise self._refuse(
                f"{str(bad)!r} is a file, not a folder: cannot make {str(p)!r} under it",
                "a path whose parents are folders",
            )

    def _read_manifest(self) -> dict[str, dict[str, Any]] | None:
        """The files of the folder's manifest, or None when it has none (or not ours)."""
        mpath = self.path / MANIFEST
        if not mpath.is_file() or mpath.is_symlink():
            return None
        try:
            doc = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):
            return None
        if not isinstance(doc, dict) or doc.get("format") != _MANIFEST_FORMAT:
            return None
        files = doc.get("files")
        if not isinstance(files, dict):
            return None
        return {
            str(k): v for k, v in files.items() if isinstance(v, dict) and _is_component(str(k))
        }

    def _survey(self, trusted: frozenset[str] | None) -> _Survey:
        """The folder's entries and which of them are lagcons's (manifest entries whose
        name is in ``trusted``, or any name when None, and whose file is unchanged)."""
        survey = _Survey()
        try:
            with os.scandir(self.path) as it:
                survey.entries = {e.name: e.stat(follow_symlinks=False) for e in it}
        except OSError as exc:
            raise _os_error(exc, "read the folder", self.path) from exc
        manifest = self._read_manifest()
        survey.has_manifest = manifest is not None
        for name, info in (manifest or {}).items():
            st = survey.entries.get(name)
            if st is None or name == MANIFEST or (trusted is not None and name not in trusted):
                continue
            same = (
                stat.S_ISREG(st.st_mode)
                and st.st_size == info.get("size")
                and _digest(self.path / name) == info.get("sha256")
            )
            if same:
                survey.owned[name] = info
            else:
                survey.changed.append(name)
        survey.device = os.lstat(self.path).st_dev
        return survey

    def _plan(self, survey: _Survey, names: frozenset[str], replace_all: bool) -> dict[str, str]:
        """What a write of ``names`` does to each entry: ``{name: "drop" | "carry"}``.

        Refuses (OutputError) before anything changes: a folder of someone else's
        files (no manifest) without ``force``; a name to write held by a file lagcons
        did not write (or changed since) without ``force``, or by a folder; a file to
        replace or remove that is immutable or append-only.
        """
        entries = survey.entries
        in_the_way = sorted(n for n in names if n in entries and n not in survey.owned)
        folders = [
            n for n in (*in_the_way, MANIFEST) if n in entries and stat.S_ISDIR(entries[n].st_mode)
        ]
        if folders:
            raise self._refuse(
                f"{str(self.path / folders[0])!r} is a folder where lagcons writes the file "
                f"{folders[0]!r}; move it away or choose {self._hint}",
                "no folder of an output's name",
            )
        others = sorted(entries)
        if not survey.has_manifest and others and not self.force:
            raise self._refuse(
                f"{str(self.path)!r} exists and holds files lagcons did not write "
                f"({_listing(others)}); choose {self._hint}, or pass "
                f"{self._force_hint} to add lagcons's files beside them",
                "a new folder, an empty one, or one written by lagcons",
            )
        changed = [n for n in in_the_way if n in survey.changed]
        if changed and not self.force:
            raise self._refuse(
                f"{str(self.path)!r} holds lagcons files changed since lagcons wrote them "
                f"({_listing(changed)}); choose {self._hint}, or pass {self._force_hint} to "
                "replace them",
                "unchanged lagcons files",
            )
        if in_the_way and not self.force:
            raise self._refuse(
                f"{str(self.path)!r} holds {_listing(in_the_way)}, which lagcons did not write "
                f"(not in the folder's manifest) and would replace; move "
                f"{'it' if len(in_the_way) == 1 else 'them'} away, choose {self._hint}, or "
                f"pass {self._force_hint} to replace {'it' if len(in_the_way) == 1 else 'them'}",
                "no file of an output's name that lagcons did not write",
            )
        plan: dict[str, str] = {}
        for name in entries:
            mine = name in survey.owned and (replace_all or name in names)
            plan[name] = "drop" if mine or name == MANIFEST or name in in_the_way else "carry"
        dropped = sorted(n for n, what in plan.items() if what == "drop")
        for name in (".", *dropped):
            flag = _fs_flag(self.path / name)
            if flag is not None and (name != "." or dropped):
                where = self.path if name == "." else self.path / name
                raise self._refuse(
                    f"{str(where)!r} is {flag}: lagcons cannot replace or remove "
                    f"{'files in it' if name == '.' else 'it'} (nothing was changed); clear "
                    f"the flag or choose {self._hint}",
                    "files lagcons may replace",
                )
        return plan

    # -- writing ---------------------------------------------------------------
    def staging(self) -> Path:
        """Claim the folder (:class:`FolderLock`) and make a new, empty staging folder
        beside it to write the files into; stale staging folders of this folder go
        first. A folder this process is itself staging into is its own staging folder."""
        if self._direct:
            return self.path
        _make_parents(self.path.parent)
        self._lock.acquire()
        try:
            self.remove_stale_staging()
            tmp = Path(
                tempfile.mkdtemp(
                    prefix=f".{self.path.name}.", suffix=_STAGING_SUFFIX, dir=self.path.parent
                )
            )
            self._record = {
                **_owner(),
                "target": self.path.name,
                "phase": "writing",
                "ino": os.lstat(tmp).st_ino,
            }
            _write_record(tmp, self._record)
        except OSError as exc:
            self._lock.release()
            raise _os_error(exc, "create a folder in", self.path.parent) from exc
        except BaseException:
            self._lock.release()
            raise
        return tmp

    def remove_stale_staging(self) -> list[Path]:
        """Clear the staging folders of this folder (nested ones too) left by processes
        that died without cleaning up (their owner record names this host and a process
        that no longer runs, or an earlier boot): the user's entries they hold go back
        into the folder, then lagcons's files, the folders and their records go.
        Returns the folders removed; anything not provably lagcons's is kept."""
        removed: list[Path] = []
        try:
            names = os.listdir(self.path.parent)
        except OSError:
            return removed
        folders = {n.removesuffix(_RECORD_SUFFIX) for n in names}
        for name in sorted(n for n in folders if _root_target(n) == self.path.name):
            q = self.path.parent / name
            record = _read_record(q)
            if q.is_symlink() or record is None or not _owner_gone(record):
                continue  # not provably lagcons's, or its owner still runs
            with signals_held():
                left = _clear(q, record, q.parent / record["target"])
            if not left and not q.exists():
                removed.append(q)
        return removed

    def discard(self, staging: Path) -> None:
        """Remove a staging folder made by :meth:`staging` and give the claim up."""
        if self._direct or staging == self.path:
            return
        try:
            with signals_held():
                _clear(staging, self._record or {}, self.path)
        finally:
            self._lock.release()

    def commit(self, staging: Path, *, replace_all: bool = True) -> list[str]:
        """Put the files of ``staging`` in place of the folder's, at once; return their names.

        With ``replace_all``, lagcons's files of an earlier output that are not among
        the new ones go (the folder then holds exactly this output, plus the user's
        entries); otherwise they are kept (adding files to a folder). The user's
        entries are carried into the new folder. ``staging`` is gone afterwards, and
        the folder's claim is given up.
        """
        if self._direct:
            return sorted(f.name for f in staging.iterdir())
        try:
            return self._commit(staging, replace_all)
        finally:
            self._lock.release()

    def _commit(self, staging: Path, replace_all: bool) -> list[str]:
        mode = 0o666 & ~_umask()
        names = sorted(f.name for f in staging.iterdir() if f.name != MANIFEST)
        entries: dict[str, dict[str, Any]] = {}
        swapped = False
        try:
            _phase.enter("commit.hash")
            for name in names:
                f = staging / name
                os.chmod(f, mode)
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
                entries[name] = {"size": f.stat().st_size, "sha256": _digest(f)}
            with signals_held():
                _phase.enter("commit.check")
                self._check_path()
                exists = self.path.is_dir()
                trusted = (self.known or frozenset()) | set(names)
                survey = self._survey(trusted) if exists else _Survey()
                plan = self._plan(survey, frozenset(names), replace_all) if exists else {}
                if not replace_all:
                    kept = {n: survey.owned[n] for n in survey.owned if plan.get(n) == "carry"}
                    entries = {**kept, **entries}
                self._link(staging, survey, plan, names)
                _phase.enter("commit.manifest")
                doc = {
                    "format": _MANIFEST_FORMAT,
                    "version": _MANIFEST_VERSION,
                    "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    "files": entries,
                }
                atomic_write_text(staging / MANIFEST, json.dumps(doc, indent=2) + "\n")
                os.chmod(staging / MANIFEST, mode)
                old_mode = stat.S_IMODE(os.stat(self.path).st_mode) if exists else None
                os.chmod(staging, old_mode if old_mode is not None else 0o777 & ~_umask())
                cwd_inside = _is_cwd(self.path)
                _phase.enter("commit.swap")
                if exists:
                    self._swap(staging)
                else:
                    os.rename(staging, self.path)
                swapped = True
                failed = self._move_in(staging) if exists else None
                if failed is not None:
                    swapped = False  # swapped back
                    raise failed
                _phase.note_written(self.path)
                if cwd_inside:
                    os.chdir(self.path)
                _phase.enter("commit.clean")
                left = _clear(staging, self._record, self.path) if exists else []
                if not exists:
                    _record_path(staging).unlink(missing_ok=True)
                if left:
                    self.warnings.append(
                        f"the new output is complete in {str(self.path)!r}; the previous "
                        f"output's {_listing(left)} could not be removed from {str(staging)!r}"
                    )
                _fsync_folder(self.path.parent)
        except OSError as exc:
            if swapped:  # the new output is in place; only the clean-up failed: once more
                left = []
                with contextlib.suppress(OSError):
                    left = _clear(staging, self._record, self.path)  # the user's entries go in
                if staging.exists():
                    self.warnings.append(
                        f"the new output is complete in {str(self.path)!r}, but the previous "
                        f"one could not be removed in full ({exc.strerror or exc}): "
                        f"{_listing(left) or 'its files'} left in {str(staging)!r}"
                    )
                return names
            left = self._undo(staging)
            raise OutputError(
                f"cannot write into {str(self.path)!r} ({exc.strerror or exc}); "
                + (
                    "the folder is untouched"
                    if not left
                    else f"the folder is untouched, but {str(staging)!r} is left"
                ),
                value=str(self.path),
                valid="a writable folder with free space",
            ) from exc
        except BaseException:
            if not swapped:
                self._undo(staging)
            raise
        return names

    def _link(self, staging: Path, survey: _Survey, plan: dict[str, str], names: list[str]) -> None:
        """Hard-link the user's files into ``staging`` and note, in the owner record, the
        entries to move after the swap (folders, and files that cannot be linked)."""
        linked: list[str] = []
        moved: list[str] = []
        for name in sorted(n for n, what in plan.items() if what == "carry"):
            _phase.enter("commit.carry")
            src, st = self.path / name, survey.entries[name]
            if stat.S_ISDIR(st.st_mode):
                if st.st_dev != survey.device:
                    raise OSError(
                        errno.EXDEV, f"{name!r} is a mount point; lagcons cannot carry it"
                    )
                flag = _fs_flag(src)
                if flag is not None:
                    raise OSError(
                        errno.EPERM, f"the folder {name!r} is {flag}; lagcons cannot carry it"
                    )
                moved.append(name)
                continue
            try:
                os.link(src, staging / name, follow_symlinks=False)
                linked.append(name)
            except OSError as exc:
                flag = _fs_flag(src)
                if flag is not None or exc.errno != errno.EPERM:
                    why = flag or exc.strerror
                    raise OSError(
                        exc.errno, f"cannot carry {name!r} into the new output ({why})"
                    ) from exc
                moved.append(name)  # another user's file under protected_hardlinks: a rename
        drop = {n: _signature(survey.entries[n]) for n, what in plan.items() if what == "drop"}
        self._record = {
            **self._record,
            "phase": "commit",
            "outputs": [*names, MANIFEST],
            "linked": linked,
            "moved": moved,
            "drop": drop,
        }
        _write_record(staging, self._record)

    def _swap(self, staging: Path) -> None:
        """Exchange ``staging`` and the folder: the previous output is then at ``staging``.

        Where the file system cannot exchange (EINVAL, ENOSYS), three renames, the first
        journalled so that a process killed among them is undone or completed by the
        next writer: the folder onto a new empty folder, ``staging`` onto the folder's
        name, the previous output onto ``staging``'s name.
        """
        try:
            fs._exchange(staging, self.path)  # looked up in fs: a test replaces it there
            return
        except OSError as exc:
            if exc.errno not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
                raise
        import secrets

        old = self.path.parent / f".{self.path.name}.{secrets.token_hex(4)}{_STAGING_SUFFIX}"
        self._record["old"] = old.name
        _write_record(staging, self._record)
        os.mkdir(old, 0o700)
        os.rename(self.path, old)  # onto the empty folder
        try:
            os.rename(staging, self.path)
        except OSError:
            os.rename(old, self.path)
            raise
        os.rename(old, staging)
        del self._record["old"]
        _write_record(staging, self._record)

    def _move_in(self, previous: Path) -> OSError | None:
        """Move the user's folders (and unlinkable files) from the previous output into
        the new one. If one cannot move: move the others back, swap back (the folder is
        then as it was) and return the error."""
        moved: list[str] = []
        try:
            for name in self._record.get("moved", []):
                _phase.enter("commit.move")
                os.rename(previous / name, self.path / name)
                moved.append(name)
        except OSError as exc:
            for name in reversed(moved):
                os.rename(self.path / name, previous / name)
            self._swap(previous)
            return exc
        return None

    def _undo(self, staging: Path) -> list[str]:
        """Remove the staging folder (before the swap); the names it had to leave."""
        with signals_held():
            return _clear(staging, self._record, self.path)

    def write_files(self, writers: dict[str, Callable[[Path], Any]]) -> list[Path]:
        """Write files into the folder (adding to what is there): ``{name: write(path)}``.

        Each ``write`` gets a path inside a staging folder; the files then move
        into place together (:meth:`commit` without ``replace_all``).
        """
        staging = self.staging()
        try:
            for name, write in writers.items():
                write(staging / name)
            self.commit(staging, replace_all=False)
        except BaseException:
            self.discard(staging)
            raise
        return [self.path / n for n in writers]
