"""What every closed loop of a law in fleet form shares: the law, the fleet, the layout,
the stage's torques and signals, the initial state, and the law's step-size stiffness and
Lyapunov terms. :class:`~lagcons.loops.numpy_loop.NumpyLoop` and
:class:`~lagcons.loops.compiled.CompiledLoop` differ only in how a stage is evaluated."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import real_array
from ..errors import ControllerError
from .protocol import LoopSpec, StateLayout

if TYPE_CHECKING:  # pragma: no cover
    from ..control.batched import FleetController

__all__ = ["FormLoop", "fleet_layout", "initial_state"]


def fleet_layout(law: FleetController, fleet: Any) -> StateLayout:
    """The state layout of a law in fleet form on a fleet, its declared parts checked."""
    parts = []
    flat = []
    for entry in law.state_parts(fleet):
        if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], str)):
            raise ControllerError(
                f"{type(law).__name__}.state_parts gave {entry!r}; expected (name, size) with "
                "size an int or one int per robot",
                value=entry,
                valid="(str, int | list[int])",
            )
        name, size = entry
        sizes: list[Any] = [size] * fleet.n if np.ndim(size) == 0 else list(size)  # type: ignore[arg-type]
        if np.ndim(size) != 0:
            flat.append(name)
        if len(sizes) != fleet.n or any(int(r) != r or r < 0 for r in sizes):
            raise ControllerError(
                f"{type(law).__name__}.state_parts: part {name!r} has sizes {sizes}; expected "
                f"one int >= 0, or {fleet.n} of them (one per robot)",
                value=sizes,
                valid=f"{fleet.n} sizes >= 0",
            )
        parts.append((name, [int(r) for r in sizes]))
    names = [p[0] for p in parts]
    if len(set(names)) != len(names):
        raise ControllerError(
            f"{type(law).__name__}.state_parts repeats a name: {names}",
            value=names,
            valid="distinct part names",
        )
    return StateLayout(fleet.n, fleet.m, parts, flat)


def initial_state(
    law: FleetController,
    layout: StateLayout,
    fleet: Any,
    q0: np.ndarray,
    v0: np.ndarray,
    overrides: Mapping[str, Any],
) -> np.ndarray:
    """The flat state at t = 0: q0, v0 (n, m), the law's initial parts, then ``overrides``
    ({part: array}, each of the part's shape) in their place."""
    x = np.zeros(layout.size)
    layout.q(x)[...] = q0
    layout.v(x)[...] = v0
    given = dict(law.initial_state(fleet, q0.copy(), v0.copy()))
    unknown = sorted(set(given) - set(layout.names))
    if unknown:
        raise ControllerError(
            f"{type(law).__name__}.initial_state gives parts {unknown} that "
            f"state_parts does not declare ({list(layout.names)})",
            value=unknown,
            valid=list(layout.names),
        )
    for name in layout.names:
        if name in overrides:
            given[name] = overrides[name]
        if name in given:
            target = layout.part(x, name)
            target[...] = real_array(
                given[name],
                f"the initial {name}",
                shape=target.shape,
                hint=f" (state part {name!r} of {type(law).__name__})",
            )
    return x


class FormLoop:
    """The shared part of a closed loop of ``law`` (fleet form) on ``spec`` (see the module)."""

    def __init__(self, spec: LoopSpec, law: FleetController, k: int) -> None:
        self.spec = spec
        self.law = law
        self.fleet = spec.fleet
        self.layout = fleet_layout(law, self.fleet)
        self.size = self.layout.size
        self.k = k
        self._tau = np.zeros((self.fleet.n, self.fleet.m))
        self._y = np.zeros((self.fleet.n, k))

    @property
    def tau(self) -> np.ndarray:
        """The last stage's torques (n, m) [N m] (without the external torque)."""
        return self._tau

    @property
    def y(self) -> np.ndarray:
        """The last stage's signals (n, k)."""
        return self._y

    def stiffness(self) -> np.ndarray:
        """Each robot's largest velocity gain [N m s/rad] (the law's ``stiffness``)."""
        return np.asarray(self.law.stiffness(self.fleet), dtype=float).reshape(self.fleet.n)

    def lyapunov_terms(self) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """The law's (theta_i, Gamma_i^-1), or None."""
        return self.law.lyapunov_terms(self.fleet)

    def initial_state(
        self, q0: np.ndarray, v0: np.ndarray, overrides: Mapping[str, Any]
    ) -> np.ndarray:
        """The flat state at t = 0 (:func:`initial_state`)."""
        return initial_state(self.law, self.layout, self.fleet, q0, v0, overrides)

    def signal_of(self, x: np.ndarray) -> np.ndarray:
        """Every robot's signal (n, k) at state x, time 0, checked."""
        lay = self.layout
        y = self.law.signal(self.fleet, 0.0, lay.q(x), lay.v(x), lay.parts_of(x))
        return real_array(
            y,
            f"{type(self.law).__name__}.signal",
            shape=(self.fleet.n, self.k),
            hint=" (one row per robot)",
        )
