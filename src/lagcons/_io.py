"""Writing files without losing anyone's: atomic files, and output folders lagcons owns.

Two rules, used by every function and command that writes:

* **A file path** (``Trajectory.save(path)``, ``export_html(..., path)``) is
  written atomically: into a temporary file beside it, flushed, then renamed
  over it, so the file is complete or untouched. The path may name a new file
  or an existing regular file (which is replaced, as ``open(path, "w")``
  would); a directory, a symbolic link, or a path under a regular file is
  refused. Missing parent folders are created.
* **A folder** (``lagcons run --out DIR``, ``save_run_figures(traj, DIR)``)
  is written with a manifest, ``.lagcons-manifest.json``, that lists the files
  lagcons wrote there with their sizes and SHA-256. An existing folder is
  written into only when it is empty or carries a manifest; then only the files
  the manifest lists (and that are unchanged since) are replaced or removed.
  A folder holding anything else is refused, naming what is in the way, unless
  ``force=True`` (``--force``), which writes lagcons's files beside the others
  and replaces only files of the same names. Nothing lagcons did not write is
  ever deleted or renamed.

Signals: the few operations that move finished files into place run with
SIGINT, SIGTERM and SIGHUP blocked (:func:`signals_held`), so an interrupted
command leaves its output complete or untouched, never half-moved.

A folder's files are written into a staging folder beside it,
``.NAME.XXXXXXXX.lagcons-tmp``, which records its owner (process, host, boot) in
``.lagcons-staging-owner``. A process killed outright (SIGKILL, power loss) cannot
remove its staging folder; the next write to the same folder removes those whose
owner is provably gone (same host, and a process that no longer exists or a
machine rebooted since). A staging folder without a readable owner record is left
alone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from glob import escape as glob_escape
from pathlib import Path
from typing import IO, Any

from .errors import OutputError

__all__ = [
    "MANIFEST",
    "OutputFolder",
    "atomic_write",
    "atomic_write_text",
    "check_file_target",
    "signals_held",
]

MANIFEST = ".lagcons-manifest.json"
#: The owner record of a staging folder (never moved into the output).
STAGING_OWNER = ".lagcons-staging-owner"
_STAGING_SUFFIX = ".lagcons-tmp"
"""The file that marks a folder as lagcons output and lists the files lagcons wrote there."""

_MANIFEST_FORMAT = "lagcons-output"
_MANIFEST_VERSION = 1
_HELD = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Block SIGINT, SIGTERM and SIGHUP for the block (main thread); delivered after it."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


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


def _listing(names: list[str], limit: int = 4) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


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


class OutputFolder:
    """A folder lagcons writes its files into, following the folder rule of this module.

    Parameters
    ----------
    path:
        The folder (created when missing, parents included).
    force:
        Write into a folder lagcons did not write (files of the same names are
        replaced, nothing else is touched).
    hint:
        How the caller can choose another folder, for the refusal message
        (e.g. ``"--out NEW"``); ``force_hint`` likewise for ``force``.

    The checks run at construction (before a long computation) and again when
    files are moved into place.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        force: bool = False,
        hint: str = "another folder",
        force_hint: str = "force=True",
    ) -> None:
        self.path = Path(path).absolute()
        self.force = bool(force)
        self._hint = hint
        self._force_hint = force_hint
        self._check()

    # -- what is there ---------------------------------------------------------
    def _read_manifest(self) -> dict[str, dict[str, Any]] | None:
        """The files of the folder's manifest, or None when it has none (or not ours)."""
        mpath = self.path / MANIFEST
        if not mpath.is_file() or mpath.is_symlink():
            return None
        try:
            doc = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(doc, dict) or doc.get("format") != _MANIFEST_FORMAT:
            return None
        files = doc.get("files")
        if not isinstance(files, dict):
            return None
        return {str(k): v for k, v in files.items() if isinstance(v, dict) and "/" not in str(k)}

    def _owned_unchanged(self, manifest: dict[str, dict[str, Any]]) -> tuple[set[str], list[str]]:
        """(listed files present and unchanged, listed files changed since lagcons wrote them)."""
        same: set[str] = set()
        changed: list[str] = []
        for name, info in manifest.items():
            f = self.path / name
            if not f.exists() and not f.is_symlink():
                continue
            ok = (
                f.is_file()
                and not f.is_symlink()
                and f.stat().st_size == info.get("size")
                and _digest(f) == info.get("sha256")
            )
            (same.add(name) if ok else changed.append(name))
        return same, changed

    def _check(self) -> None:
        p = self.path
        if p.is_symlink():
            raise OutputError(
                f"{str(p)!r} is a symbolic link: lagcons writes only into real folders; "
                f"choose {self._hint}",
                value=str(p),
                valid="a new or lagcons-written folder",
            )
        if p.exists() and not p.is_dir():
            raise OutputError(
                f"{str(p)!r} is a file, not a folder; choose {self._hint}",
                value=str(p),
                valid="a new or lagcons-written folder",
            )
        bad = _first_non_folder_parent(p)
        if bad is not None:
            raise OutputError(
                f"{str(bad)!r} is a file, not a folder: cannot make {str(p)!r} under it",
                value=str(p),
                valid="a path whose parents are folders",
            )
        if not p.is_dir() or self.force:
            return
        try:
            present = sorted(q.name for q in p.iterdir())
        except OSError as exc:
            raise _os_error(exc, "read the folder", p) from exc
        manifest = self._read_manifest()
        if manifest is None:
            if present:
                raise OutputError(
                    f"{str(p)!r} exists and holds files lagcons did not write "
                    f"({_listing(present)}); choose {self._hint}, or pass "
                    f"{self._force_hint} to add lagcons's files beside them",
                    value=str(p),
                    valid="a new folder, an empty one, or one written by lagcons",
                )
            return
        _, changed = self._owned_unchanged(manifest)
        if changed:
            raise OutputError(
                f"{str(p)!r} holds lagcons files changed since lagcons wrote them "
                f"({_listing(sorted(changed))}); choose {self._hint}, or pass "
                f"{self._force_hint} to replace them",
                value=str(p),
                valid="unchanged lagcons files",
            )

    # -- writing ---------------------------------------------------------------
    def staging(self) -> Path:
        """A new temporary folder beside :attr:`path` to write the files into (it holds
        only its owner record); stale staging folders of this folder go first."""
        _make_parents(self.path.parent)
        self.remove_stale_staging()
        try:
            tmp = Path(
                tempfile.mkdtemp(
                    prefix=f".{self.path.name}.", suffix=_STAGING_SUFFIX, dir=self.path.parent
                )
            )
            (tmp / STAGING_OWNER).write_text(json.dumps(_owner()) + "\n", encoding="utf-8")
        except OSError as exc:
            raise _os_error(exc, "create a folder in", self.path.parent) from exc
        return tmp

    def remove_stale_staging(self) -> list[Path]:
        """Remove the staging folders of this folder left by processes that died without
        cleaning up (their owner record names this host and a process that no longer
        runs, or an earlier boot); returns what was removed. Anything else is kept."""
        removed: list[Path] = []
        pattern = f".{glob_escape(self.path.name)}.*{_STAGING_SUFFIX}"
        try:
            candidates = list(self.path.parent.glob(pattern))
        except OSError:
            return removed
        for q in candidates:
            if q.is_symlink() or not q.is_dir():
                continue
            try:
                owner = json.loads((q / STAGING_OWNER).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue  # not provably lagcons's
            if isinstance(owner, dict) and _owner_gone(owner):
                with signals_held():
                    shutil.rmtree(q, ignore_errors=True)
                removed.append(q)
        return removed

    @staticmethod
    def discard(staging: Path) -> None:
        """Remove a staging folder (made by :meth:`staging`) and everything in it."""
        with signals_held():
            shutil.rmtree(staging, ignore_errors=True)

    def commit(self, staging: Path, *, replace_all: bool = True) -> list[str]:
        """Move every file of ``staging`` into the folder; return their names.

        With ``replace_all``, the files of an earlier lagcons output that are not
        among the new ones are removed (the folder then holds exactly this
        output, plus anything lagcons did not write); otherwise they are kept
        (adding files to a folder). ``staging`` is removed.
        """
        mode = 0o666 & ~_umask()
        (staging / STAGING_OWNER).unlink(missing_ok=True)
        names = sorted(f.name for f in staging.iterdir() if f.name != MANIFEST)
        entries: dict[str, dict[str, Any]] = {}
        for name in names:
            f = staging / name
            os.chmod(f, mode)
            entries[name] = {"size": f.stat().st_size, "sha256": _digest(f)}
        try:
            with signals_held():
                self._check()
                old = (self._read_manifest() or {}) if self.path.is_dir() else {}
                owned, _ = self._owned_unchanged(old) if old else (set(), [])
                if not replace_all:
                    entries = {**{k: old[k] for k in owned}, **entries}
                doc = {
                    "format": _MANIFEST_FORMAT,
                    "version": _MANIFEST_VERSION,
                    "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    "files": entries,
                }
                manifest_text = json.dumps(doc, indent=2) + "\n"
                if not self.path.exists():
                    (staging / MANIFEST).write_text(manifest_text, encoding="utf-8")
                    os.chmod(staging / MANIFEST, mode)
                    os.chmod(staging, 0o777 & ~_umask())
                    os.rename(staging, self.path)
                    return names
                for name in names:
                    os.replace(staging / name, self.path / name)
                if replace_all:
                    for name in owned - set(names):
                        (self.path / name).unlink()
                atomic_write_text(self.path / MANIFEST, manifest_text)
        except OSError as exc:
            raise _os_error(exc, "write into", self.path) from exc
        finally:
            if staging.exists():
                self.discard(staging)
        return names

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
