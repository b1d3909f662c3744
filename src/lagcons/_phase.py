"""The phases of a command, for its stop message and for tests that interrupt it.

A command passes named phases (``"run.setup"``, ``"run.integrate"``,
``"run.write"``, ``"commit.swap"``, ...). :func:`enter` records the phase the
process is in, :func:`written` lists the output folders a command has already
moved into place (the CLI's stop message says which are complete and which are
untouched).

Tests make the phases observable through the environment variable
``LAGCONS_TEST_HOOK``: a comma-separated list of ``pause:PHASE[@N]:FLAGFILE``
(the N-th time PHASE is reached, default the first: create FLAGFILE, then wait
until it is removed, at most 60 s) and ``fail:PHASE[@N]`` or ``fail:PHASE:N``
(raise ``OSError(EIO)`` the N-th time). Arrivals are counted from the start of the
command, or from when the variable last changed. Without the variable
:func:`enter` only records.
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

__all__ = ["start", "enter", "current", "note_written", "written", "HOOK_VARIABLE"]

HOOK_VARIABLE = "LAGCONS_TEST_HOOK"

_current = "start"
_written: list[Path] = []
_reached: dict[str, int] = {}
_hooks_seen: list[str] = [""]


def start() -> None:
    """A new command begins: no phase, no output written, hook counts from zero."""
    global _current
    _current = "start"
    _written.clear()
    _reached.clear()


def enter(phase: str) -> None:
    """Record that the process reaches ``phase`` (and run a test hook set for it)."""
    global _current
    _current = phase
    hooks = os.environ.get(HOOK_VARIABLE)
    if not hooks:
        return
    if hooks != _hooks_seen[0]:
        _hooks_seen[0] = hooks
        _reached.clear()
    _reached[phase] = count = _reached.get(phase, 0) + 1
    for hook in hooks.split(","):
        action, _, rest = hook.partition(":")
        name, _, arg = rest.partition(":")
        name, _, nth = name.partition("@")
        if action == "fail" and arg:
            nth = arg
        if name != phase or count != (int(nth) if nth else 1):
            continue
        if action == "fail":
            raise OSError(errno.EIO, f"test hook: failure at {phase}")
        if action == "pause" and arg:
            flag = Path(arg)
            flag.write_text(f"{os.getpid()} {phase}\n", encoding="utf-8")
            deadline = time.monotonic() + 60.0
            while flag.exists() and time.monotonic() < deadline:
                time.sleep(0.01)


def current() -> str:
    """The last phase entered."""
    return _current


def note_written(folder: Path) -> None:
    """Record that the complete new output of ``folder`` is in place."""
    _written.append(folder)


def written() -> list[Path]:
    """The output folders moved into place so far by this process, in order."""
    return list(_written)
