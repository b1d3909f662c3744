"""The "compiled" entry of a law that runs on numpy only: a builder that says so in one line.

``backend="auto"`` then falls back to the law's numpy form; ``backend="compiled"`` is one
line naming what is missing. The per-step cost of each such law against the compiled
paper's law is measured by ``benchmarks/leaders_task_space.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..backends import BackendUnavailable
from ..protocol import ClosedLoop, LoopSpec

__all__ = ["numpy_only"]


def numpy_only(law: Any) -> Callable[[LoopSpec], ClosedLoop]:
    """A backend-table builder for "compiled" that raises BackendUnavailable naming the law."""
    name = type(law).__name__

    def build(spec: LoopSpec) -> ClosedLoop:
        raise BackendUnavailable(
            f"the compiled kernel has no C++ form of {name} yet (it runs on numpy: "
            "backend='numpy' or 'auto')"
        )

    return build
