"""The ``lagcons`` command's stop signals while Python is still importing lagcons.

Importing the package takes about a second (numpy, scipy, Pinocchio) before
:func:`lagcons.cli.main` runs and installs its handlers; until then a SIGTERM or
SIGHUP would kill the process without a word, and a Ctrl-C print a traceback of
the import it broke. Imported first by ``lagcons/__init__.py``, this module (the
standard library only) records those signals instead, and only when the process
is the command itself (the ``lagcons`` script, or ``python -m lagcons.cli``);
``main`` then reports them in its one line and runs nothing. A program that
imports lagcons keeps its own signal handling.
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType

#: the stop signals received during the imports, in order
received: list[int] = []


def _record(signum: int, frame: FrameType | None) -> None:
    received.append(signum)


def is_the_command() -> bool:
    """Whether this process is the ``lagcons`` command (not a program importing lagcons)."""
    argv = getattr(sys, "orig_argv", sys.argv)
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    return script == "lagcons" or list(argv[1:3]) == ["-m", "lagcons.cli"]


if is_the_command():
    for _sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        try:
            signal.signal(_sig, _record)
        except (ValueError, OSError):  # pragma: no cover - not the main thread
            pass
