"""One writer per folder: :class:`FolderLock`, an exclusive ``flock`` on ``.NAME.lagcons-lock``."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ..errors import OutputError
from .atomic import _os_error
from .fs import _same_inode_fd
from .signals import signals_held

_LOCK_SUFFIX = ".lagcons-lock"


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
