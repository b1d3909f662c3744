"""File-system primitives of the output folders: names, flags, inodes, the atomic exchange.

Whether a name is one entry of a folder, a file's ``chattr`` flag, the
``renameat2(RENAME_EXCHANGE)`` swap of two folders (:func:`_exchange`; callers look
it up here, as ``fs._exchange``, so that a test can replace it), a folder's fsync,
what identifies one version of a file, inode comparisons, the working folder.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import stat
from pathlib import Path


def _is_component(name: str) -> bool:
    """Whether ``name`` is one entry of a folder (not empty, '.', '..', nor with a '/')."""
    return name not in ("", ".", "..") and "/" not in name and "\0" not in name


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


def _same_inode_fd(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _is_cwd(folder: Path) -> bool:
    """Whether ``folder`` is this process's working folder."""
    try:
        return os.path.samefile(os.getcwd(), folder)
    except OSError:
        return False
