"""The backend table: which closed loops a law offers, and the choice among them.

Every law answers ``law.backends()``: an ordered ``{name: builder}`` of the paths it
offers, filled by the law itself, each ``builder(spec) -> ClosedLoop`` for a
:class:`~lagcons.loops.protocol.LoopSpec`. The names:

* ``"compiled"``: the law in lagcons's C++ kernel (whole RK4 steps in C++);
* ``"numpy"``: the law's fleet form (:class:`~lagcons.control.batched.FleetController`)
  in the numpy loop, physics by :class:`lagcons.Fleet`;
* ``"per_robot"``: the law's per-robot methods (:mod:`lagcons.loops.per_robot`).

A builder that cannot run a given spec (the kernel is not built; a feature the path
does not run) raises :class:`BackendUnavailable` with one line saying what is missing.
:func:`build_loop` with ``backend="auto"`` takes the first offered path, in the order
above, that builds (a kernel that is not built is said once, as a
``CompiledKernelUnavailable`` warning); a named backend is that path or an error.
The simulator knows laws only through this table and :class:`ClosedLoop`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..errors import InvalidArgumentError
from .protocol import ClosedLoop, LoopSpec

__all__ = ["BACKENDS", "BackendUnavailable", "build_loop", "offered", "LoopBuilder"]

#: The backends, in the order ``"auto"`` tries them.
BACKENDS = ("compiled", "numpy", "per_robot")
#: A backend table's entry: builds the closed loop of a law for a run.
LoopBuilder = Callable[[LoopSpec], ClosedLoop]


class BackendUnavailable(Exception):
    """A backend cannot run this law or this run; ``reason`` says what is missing.

    ``kernel_missing`` is True when the reason is that the compiled kernel is not built.
    """

    def __init__(self, reason: str, *, kernel_missing: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.kernel_missing = kernel_missing


def offered(law: Any) -> Mapping[str, LoopBuilder]:
    """The law's backend table, checked: known names only."""
    table = law.backends()
    unknown = [name for name in table if name not in BACKENDS]
    if unknown:
        raise InvalidArgumentError(
            f"{type(law).__name__}.backends() names {unknown}; backends are {list(BACKENDS)}",
            value=unknown,
            valid=list(BACKENDS),
        )
    return table


def build_loop(law: Any, spec: LoopSpec, backend: str = "auto") -> ClosedLoop:
    """The closed loop of ``law`` on ``spec`` on the backend asked for (see the module)."""
    choices = ("auto", *BACKENDS)
    if backend not in choices:
        raise InvalidArgumentError(
            f"backend={backend!r} is not one of {', '.join(map(repr, choices))}",
            value=backend,
            valid=choices,
        )
    table = offered(law)
    name = type(law).__name__
    law.check_network(spec)  # the law's assumptions on the graphs, delays and leaders
    if backend != "auto":
        builder = table.get(backend)
        if builder is None:
            has = ", ".join(repr(b) for b in table) or "none"
            raise InvalidArgumentError(
                f"backend={backend!r}: {name} offers no {backend} form (it offers {has})",
                value=backend,
                valid=list(table),
            )
        try:
            return builder(spec)
        except BackendUnavailable as exc:
            raise InvalidArgumentError(
                f"backend={backend!r} cannot run this simulation: {exc.reason}",
                value=backend,
                valid=[b for b in table if b != backend] or list(table),
            ) from exc
    kernel_missing = False
    reasons = []
    for candidate in BACKENDS:
        builder = table.get(candidate)
        if builder is None:
            continue
        try:
            loop = builder(spec)
        except BackendUnavailable as exc:
            kernel_missing = kernel_missing or exc.kernel_missing
            reasons.append(f"{candidate}: {exc.reason}")
            continue
        if kernel_missing:
            from .. import kernel

            kernel.warn_fallback()
        return loop
    raise InvalidArgumentError(
        f"{name} has no backend that can run this simulation ({'; '.join(reasons) or 'none'})",
        value=list(table),
        valid=list(BACKENDS),
    )
