"""A shipped law's backend table, made in one place: compiled, numpy, per-robot.

:func:`law_table` builds the three entries from the law's fleet form and, when it has
one, its C++ form. A law that runs on numpy only gets a "compiled" entry that says so in
one line (:func:`numpy_only`): ``backend="auto"`` then falls back to the law's numpy
form, and ``backend="compiled"`` is one line naming what is missing. The per-step cost of
each such law against the compiled paper's law is measured by
``benchmarks/leaders_task_space.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from ...control.batched import FleetController
from ..backends import BackendUnavailable, LoopBuilder
from ..protocol import ClosedLoop, LoopSpec

__all__ = ["law_table", "numpy_only"]


def law_table(
    law: Any,
    form: Callable[[Any, Any], FleetController],
    native_law: Callable[[Any, Any], Any] | None = None,
    output_names: Sequence[str] = (),
) -> dict[str, LoopBuilder]:
    """The backend table of a shipped law: "compiled" (``native_law(fleet_model,
    fleet_form)``, its C++ form recording ``output_names``; without one, :func:`numpy_only`),
    "numpy" (its fleet form ``form(law, fleet)``) and "per_robot" (the law's own methods)."""
    from ..compiled import compiled_backend
    from ..numpy_loop import numpy_backend
    from ..per_robot import per_robot_backend

    def fleet_form(spec: LoopSpec) -> FleetController:
        return form(law, spec.fleet)

    compiled = (
        numpy_only(law)
        if native_law is None
        else compiled_backend(fleet_form, native_law, output_names)
    )
    return {
        "compiled": compiled,
        "numpy": numpy_backend(fleet_form),
        "per_robot": per_robot_backend(law),
    }


def numpy_only(law: Any) -> Callable[[LoopSpec], ClosedLoop]:
    """A backend-table builder for "compiled" that raises BackendUnavailable naming the law."""
    name = type(law).__name__

    def build(spec: LoopSpec) -> ClosedLoop:
        raise BackendUnavailable(
            f"the compiled kernel has no C++ form of {name} yet (it runs on numpy: "
            "backend='numpy' or 'auto')"
        )

    return build
