"""The run's progress: a one-line bar on a terminal, a user's callback, or nothing."""

from __future__ import annotations

import sys
import time as _time
from collections.abc import Callable

from ..errors import InvalidArgumentError

__all__ = ["Progress", "ProgressBar", "progress_callback"]

#: ``None`` (a bar on stderr when it is a terminal), True, False, or ``f(t, t_final)``.
Progress = bool | None | Callable[[float, float], None]


class ProgressBar:
    """A one-line progress bar on stderr, redrawn at most 10 times a second."""

    def __init__(self, t_final: float) -> None:
        self.t_final = t_final
        self.last = 0.0
        self.start = _time.perf_counter()

    def __call__(self, t: float, t_final: float) -> None:
        now = _time.perf_counter()
        if now - self.last < 0.1 and t < t_final:
            return
        self.last = now
        frac = min(t / t_final, 1.0) if t_final > 0 else 1.0
        width = 30
        filled = int(round(width * frac))
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * frac:5.1f}%  "
            f"t = {t:7.3f} / {t_final:.3f} s  elapsed {elapsed:6.1f} s  eta {eta:6.1f} s"
        )
        if t >= t_final:
            sys.stderr.write("\n")
        sys.stderr.flush()


def progress_callback(progress: Progress, t_final: float) -> Callable[[float, float], None] | None:
    """The callback ``progress`` asks for (None: no progress at all)."""
    if progress is None:
        progress = sys.stderr.isatty()
    if progress is True:
        return ProgressBar(t_final)
    if progress is False:
        return None
    if callable(progress):
        return progress
    raise InvalidArgumentError(
        f"progress must be None, True, False or a callable(t, t_final), got {progress!r}",
        value=progress,
        valid="None, True, False, or callable",
    )
