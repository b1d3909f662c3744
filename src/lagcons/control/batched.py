"""The fleet form of a consensus law: its methods take every robot at once, as (n, ...) arrays.

:class:`~lagcons.control.protocol.Controller` is the law robot by robot (the
definition, and the simplest way to write one); :class:`FleetController` is the same
law for the whole fleet, written with numpy on (n, m) arrays and the batched physics
of :class:`lagcons.Fleet`, so that a stage of the simulation costs a handful of Python
calls instead of n. The simulator runs either (``simulate(..., backend="numpy")`` for
this one); the shipped laws offer both and a compiled form, and the tests hold them
equal.

Shapes: q, v, e, tau (n, m) with m the fleet's (padded) dof; y (n, k); the state ``x``
is a dict of the parts declared by :meth:`FleetController.state_parts`: a part whose
size is the same r on every robot is an (n, r) array, one with sizes r_i differing
across robots (e.g. p_i parameters) is flat, robot by robot (offsets
``np.cumsum([0, r_0, r_1, ...])``; for p_i, ``fleet.theta_offsets``). ``control``
returns the rate of every part in the same shapes.

Writing one: subclass :class:`FleetController`, implement ``signal_size``,
``signal`` and ``control`` (and ``state_parts`` / ``initial_state`` when the law has
a state). Example (PD with gravity compensation, the README's)::

    class GravityPD(lagcons.FleetController):
        def signal_size(self, fleet):
            return fleet.m                      # y_i = q_i

        def signal(self, fleet, t, q, v, x):
            return q

        def control(self, fleet, t, q, v, x, e):
            return fleet.gravity(q) - 30.0 * v - 90.0 * e, {}
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet

__all__ = ["FleetController", "State", "FleetPart"]

#: The controller state of the fleet, by part: (n, r) arrays, or flat for ragged parts.
State = Mapping[str, np.ndarray]
#: A part of the state: its name and its size (one int for every robot, or one per robot).
FleetPart = tuple[str, "int | Sequence[int]"]


class FleetController(ABC):
    """A consensus law in fleet form (see the module docstring)."""

    #: Short name used in files, summaries and scenario files.
    kind: str = "custom"
    #: Whether the simulator may skip checking the shapes and finiteness of what the
    #: methods return (lagcons's own laws, tested; a user's law is checked every stage).
    trusted: bool = False

    # -- sizes -----------------------------------------------------------------------
    @abstractmethod
    def signal_size(self, fleet: Fleet) -> int:
        """k, the length of the signal y_i every robot sends."""

    def state_parts(self, fleet: Fleet) -> Sequence[FleetPart]:
        """The named parts of the state, in order, with their sizes (default: none)."""
        return []

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> State:
        """Every part at t = 0, from q0, v0 (n, m) (default: zeros)."""
        return {}

    # -- the law ---------------------------------------------------------------------
    @abstractmethod
    def signal(self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: State) -> np.ndarray:
        """y (n, k): what every robot sends at time t [s]."""

    @abstractmethod
    def control(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: State, e: np.ndarray
    ) -> tuple[np.ndarray, State]:
        """(tau (n, m) [N m], the rate of every state part) given the disagreement e (n, k)."""

    def signal_rate(
        self,
        fleet: Fleet,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: State,
        a: np.ndarray,
        x_dot: State,
    ) -> np.ndarray:
        """dy/dt (n, k) given a = v' and the state's rates (for the delay history).

        Default: a central difference of :meth:`signal` along (1, v, a, x'), accurate to
        ~1e-10 relative; laws whose signal is linear override it with the exact form.
        """
        scale = max(
            1.0,
            float(np.max(np.abs(v), initial=0.0)),
            float(np.max(np.abs(a), initial=0.0)),
            *(float(np.max(np.abs(r), initial=0.0)) for r in x_dot.values()),
        )
        h = 1e-6 / scale

        def moved(sign: float) -> np.ndarray:
            xs = {name: x[name] + sign * h * x_dot[name] for name in x}
            return self.signal(fleet, t + sign * h, q + sign * h * v, v + sign * h * a, xs)

        return (moved(1.0) - moved(-1.0)) / (2.0 * h)

    def outputs(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: State, e: np.ndarray
    ) -> Mapping[str, np.ndarray]:
        """Extra quantities to record at each sample, by name, each (n, ...) (default none)."""
        return {}

    # -- fleet-level hooks -------------------------------------------------------------
    def bind(self, fleet: Fleet) -> None:  # noqa: B027 (optional hook)
        """Check the law against a fleet before a run; raise ControllerError naming the value."""

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        """Each robot's largest velocity-feedback gain [N m s/rad] (the RK4 step check)."""
        return np.zeros(fleet.n)

    def lyapunov_terms(self, fleet: Fleet) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """(theta_i, Gamma_i^-1) per robot of an adaptive law's V_i, or None."""
        return None

    def to_dict(self) -> dict[str, Any]:
        """The law as JSON-able settings for a run's record."""
        return {"kind": self.kind}

    def backends(self) -> dict[str, Any]:
        """The closed loops this law offers, by backend (see :mod:`lagcons.loops.backends`):
        a law in fleet form runs in the numpy loop."""
        from ..loops.numpy_loop import numpy_backend

        return {"numpy": numpy_backend(lambda spec: self)}

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
