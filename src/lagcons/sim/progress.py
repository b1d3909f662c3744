"""The run's progress: a one-line bar on a terminal, a bar in a Jupyter cell, a user's
callback, or nothing.

``progress=None`` (the default of :func:`lagcons.simulate`) shows a bar where someone
watches: on stderr when it is a terminal, in the cell's output in a Jupyter kernel
(an HTML ``<progress>`` bar updated in place through IPython's display handles: no
widget library needed), and nothing otherwise (a script whose output goes to a file,
a study's worker)."""

from __future__ import annotations

import sys
import time as _time
from collections.abc import Callable

from ..errors import InvalidArgumentError

__all__ = ["Progress", "ProgressBar", "NotebookProgress", "progress_callback", "in_notebook"]

#: ``None`` (a bar on stderr when it is a terminal), True, False, or ``f(t, t_final)``.
Progress = bool | None | Callable[[float, float], None]


def _fraction(t: float, t_final: float) -> float:
    return min(t / t_final, 1.0) if t_final > 0 else 1.0


def _status(t: float, t_final: float, elapsed: float) -> str:
    """``t = 1.250 / 20.000 s  elapsed 0.1 s  eta 1.5 s``, the text beside either bar."""
    frac = _fraction(t, t_final)
    eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
    return f"t = {t:7.3f} / {t_final:.3f} s  elapsed {elapsed:6.1f} s  eta {eta:6.1f} s"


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
        frac = _fraction(t, t_final)
        width = 30
        filled = int(round(width * frac))
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * frac:5.1f}%  "
            + _status(t, t_final, now - self.start)
        )
        if t >= t_final:
            sys.stderr.write("\n")
        sys.stderr.flush()


class NotebookProgress:
    """A progress bar in a Jupyter cell's output, updated in place at most 5 times a second.

    An HTML ``<progress>`` element and the same text as :class:`ProgressBar`, shown with
    ``IPython.display.display(..., display_id=True)`` and updated through that handle.
    """

    def __init__(self, t_final: float) -> None:
        from IPython.display import HTML, display

        self._html = HTML
        self.t_final = t_final
        self.last = 0.0
        self.start = _time.perf_counter()
        self.handle = display(HTML(self.render(0.0, t_final)), display_id=True)

    def render(self, t: float, t_final: float) -> str:
        """The bar's HTML at simulated time t [s]."""
        import html

        frac = _fraction(t, t_final)
        text = html.escape(" ".join(_status(t, t_final, _time.perf_counter() - self.start).split()))
        return (
            f'<div class="lagcons-progress" style="font-family: monospace">'
            f'<progress value="{frac:.4f}" max="1" style="width: 40%"></progress> '
            f"{100 * frac:5.1f}% &nbsp; {text}</div>"
        )

    def __call__(self, t: float, t_final: float) -> None:
        now = _time.perf_counter()
        if now - self.last < 0.2 and t < t_final:
            return
        self.last = now
        if self.handle is not None:
            self.handle.update(self._html(self.render(t, t_final)))


def in_notebook() -> bool:
    """Whether this process is a Jupyter kernel (IPython's ZMQ shell) whose cells show output."""
    if "ipykernel" not in sys.modules:
        return False
    try:
        from IPython import get_ipython
    except ImportError:  # pragma: no cover - ipykernel depends on IPython
        return False
    shell = get_ipython()
    return shell is not None and getattr(shell, "kernel", None) is not None


def progress_callback(progress: Progress, t_final: float) -> Callable[[float, float], None] | None:
    """The callback ``progress`` asks for (None: no progress at all).

    ``None`` is True on a terminal or in a Jupyter kernel, else False; True is a bar,
    in the cell in a Jupyter kernel (:class:`NotebookProgress`), else on stderr.
    """
    notebook = in_notebook()
    if progress is None:
        progress = notebook or sys.stderr.isatty()
    if progress is True:
        return NotebookProgress(t_final) if notebook else ProgressBar(t_final)
    if progress is False:
        return None
    if callable(progress):
        return progress
    raise InvalidArgumentError(
        f"progress must be None, True, False or a callable(t, t_final), got {progress!r}",
        value=progress,
        valid="None, True, False, or callable",
    )
