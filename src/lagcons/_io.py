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
  written into only when it is empty or carries a manifest. A file counts as
  lagcons's only when the manifest lists it, its name is one the writer writes,
  and its size and SHA-256 are those listed: only such files are replaced or
  removed. Anything else (a file the manifest does not list, or one changed
  since) is the user's: it is kept, and a write that would replace it is
  refused before it starts, naming it, unless ``force=True`` (``--force``),
  which replaces files of the output's names (never a folder) and keeps the
  rest. A folder without a manifest that holds anything is refused unless
  ``force``. An edited manifest that lists a user's file under a name lagcons
  writes, with that file's true hash, makes it lagcons's: the manifest is the
  record of what lagcons wrote.

**All at once or not at all.** The new output is written into a staging folder
beside the folder, ``.NAME.XXXXXXXX.lagcons-tmp``; the user's entries are
carried into it (hard links for files and links, a rename for subfolders),
never copied, replaced or removed; then one ``renameat2(RENAME_EXCHANGE)``
swaps the staging folder and the folder. Any observer sees either the old,
manifest-consistent folder or the complete new one. A failure before the swap
(a file that cannot be carried, an immutable file to replace, a full disk, a
refused check) undoes what was carried and leaves the folder untouched; after
the swap only the old lagcons files are removed. The folder is a new directory
afterwards: a shell whose working folder it was must ``cd`` into it again.

**One writer at a time.** A process writing a folder holds an exclusive lock
(``flock``) on ``.NAME.lagcons-lock`` beside it from the staging folder's
creation to the swap; another writer of the same folder is refused at once.

Signals: the operations that move files into place run with SIGINT, SIGTERM
and SIGHUP blocked (:func:`signals_held`), so an interrupted command leaves its
output complete or untouched, never half-moved.

Each staging folder records its owner (process, host, boot) and, once it starts
moving files, what it carried and what it wrote, in ``.lagcons-staging-owner``.
A process killed outright (SIGKILL, power loss) cannot clean up; the next write
to the same folder finds staging folders whose owner is provably gone (same
host, and a process that no longer exists or a machine rebooted since),
returns the user's entries they hold to the folder, and removes them. A staging
folder without a readable owner record is left alone. A folder a process is
itself staging into is written directly (no staging folder of a staging folder).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import re
import shutil
import signal
import stat
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from . import _phase
from .errors import OutputError

__all__ = [
    "MANIFEST",
    "FolderLock",
    "OutputFolder",
    "atomic_write",
    "atomic_write_text",
    "check_file_target",
    "private_folder",
    "remove_private_folder",
    "signals_deferred",
    "signals_held",
]

MANIFEST = ".lagcons-manifest.json"
"""The file that marks a folder as lagcons output and lists the files lagcons wrote there."""
_STAGING_SUFFIX = ".lagcons-tmp"
#: a staging folder's owner record is beside it: its name + this
_RECORD_SUFFIX = ".owner"
_LOCK_SUFFIX = ".lagcons-lock"
#: a staging folder's name: "." + the target's name + "." + mkdtemp's 8 characters + suffix
_STAGING_NAME = re.compile(r"^\.(?P<target>.+)\.[a-z0-9_]{8}\.lagcons-tmp$")

_MANIFEST_FORMAT = "lagcons-output"
_MANIFEST_VERSION = 1
_HELD = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


_deferring = [0]  # how many signals_deferred blocks are open
_deferred: list[int] = []


def deferring() -> bool:
    """Whether stop signals are to wait (a :func:`signals_deferred` block is open): a
    signal handler that finds this true calls :func:`defer` instead of acting."""
    return _deferring[0] > 0


def defer(signum: int) -> None:
    """Keep ``signum`` for the end of the open :func:`signals_deferred` block."""
    _deferred.append(signum)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Stop signals wait until the end of the block, then the first is raised again.

    It works through the handlers (the ``lagcons`` command's consult :func:`deferring`),
    whichever thread the kernel delivers a signal to, and leaves the signal mask alone:
    processes started in the block (a Dask cluster's workers) inherit nothing.
    """
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
        if not _deferring[0] and _deferred:
            signum = _deferred[0]
            _deferred.clear()
            signal.raise_signal(signum)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the end of the block: deferred
    (:func:`signals_deferred`) and, for code without lagcons's handlers, blocked in the
    calling thread; delivered after it."""
    with signals_deferred():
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


def _listing(names: Iterable[str], limit: int = 4) -> str:
    names = list(names)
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


# -- file-system primitives -------------------------------------------------------------------

#: ioctl FS_IOC_GETFLAGS and the flags that forbid unlinking or renaming an entry
_FS_IOC_GETFLAGS = 0x80086601
_FS_FLAGS = {0x10: "immutable (chattr +i)", 0x20: "append-only (chattr +a)"}


def _fs_flag(path: Path) -> str | None:
    """'immutable (chattr +i)' / 'append-only (chattr +a)' when ``path`` (a regular file or a
    folder) carries that flag, else None (also where the flags cannot be read)."""
    import fcntl

    try:
        st = os.lstat(path)
        if not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
            return None
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        flags = int.from_bytes(fcntl.ioctl(fd, _FS_IOC_GETFLAGS, bytes(8))[:4], "little")
    except OSError:
        return None
    finally:
        os.close(fd)
    return next((text for bit, text in _FS_FLAGS.items() if flags & bit), None)


_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> None:
    """Swap the two paths atomically (``renameat2(RENAME_EXCHANGE)``); OSError when the
    system or file system cannot (EINVAL, ENOSYS) or for any other failure."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:  # pragma: no cover - glibc < 2.28 or not Linux
        raise OSError(errno.ENOSYS, "renameat2 is not available")
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), str(b))


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _signature(st: os.stat_result) -> list[int]:
    """What identifies one version of a file: inode, size, modification time [ns]."""
    return [st.st_ino, st.st_size, st.st_mtime_ns]


def _same_inode(a: Path, b: Path) -> bool:
    try:
        sa, sb = os.lstat(a), os.lstat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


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


class FolderLock:
    """An exclusive claim on writing a folder: ``flock`` on ``.NAME.lagcons-lock`` beside it.

    :meth:`acquire` refuses at once (:class:`~lagcons.errors.OutputError`, naming
    the process that holds it) when another process holds the claim; :meth:`release`
    removes the lock file. The operating system drops the claim of a process that dies,
    so a killed writer never blocks the next one.
    """

    def __init__(self, folder: Path, *, hint: str = "another folder") -> None:
        self.folder = folder
        self.path = folder.parent / f".{folder.name}{_LOCK_SUFFIX}"
        self._hint = hint
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        import fcntl

        if self._fd is not None:
            return self
        flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
        while True:
            try:
                fd = os.open(self.path, flags, 0o644)
            except OSError as exc:
                raise _os_error(exc, "create the lock file", self.path) from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
                os.close(fd)
                who = f"process {holder}" if holder.isdigit() else "another process"
                raise OutputError(
                    f"{str(self.folder)!r} is being written by another lagcons {who} "
                    f"(it holds {self.path.name}); wait for it to finish or choose {self._hint}",
                    value=str(self.folder),
                    valid="a folder no other lagcons process is writing",
                ) from None
            except OSError as exc:
                os.close(fd)
                raise _os_error(exc, "lock", self.path) from exc
            # the last holder may have removed the file between our open and our flock
            if _same_inode_fd(fd, self.path):
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Give the claim up and remove the lock file (idempotent)."""
        if self._fd is None:
            return
        with signals_held():
            with contextlib.suppress(OSError):
                if _same_inode_fd(self._fd, self.path):
                    os.unlink(self.path)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _same_inode_fd(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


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
            _exchange(staging, self.path)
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


def _is_component(name: str) -> bool:
    """Whether ``name`` is one entry of a folder (not empty, '.', '..', nor with a '/')."""
    return name not in ("", ".", "..") and "/" not in name and "\0" not in name


def _is_cwd(folder: Path) -> bool:
    """Whether ``folder`` is this process's working folder."""
    try:
        return os.path.samefile(os.getcwd(), folder)
    except OSError:
        return False
