"""Stop signals while files move into place: deferred to the end of a block, or held.

:func:`signals_deferred` makes SIGINT, SIGTERM and SIGHUP wait through the
``lagcons`` command's handlers (which consult :func:`deferring` and call
:func:`defer`); :func:`signals_held` also blocks them in the calling thread, for
code without those handlers. Every operation of :mod:`lagcons._io` that moves or
removes files runs in one of them.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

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
