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

    # -- leaders (optional; lagcons.network.leader) --------------------------------------
    #: How many derivatives of a leader's motion must be continuous for this law (its
    #: signal reads q_0, q_0'; the delay history and reference accelerations the rate).
    leader_smoothness: int = 2
    #: Whether the law runs fleets whose robots differ in dof (task-space laws).
    mixed_dof: bool = False
    #: Where the law seeks agreement: ``"joint"`` (joint positions, rad) or ``"task"`` (a
    #: frame's position in the world, m).
    space: str = "joint"

    def leader_size(self, fleet: Fleet) -> int:
        """d, the coordinates of a leader's motion this law reads (default: the joints, m)."""
        return int(fleet.m)

    def leader_signal(
        self, fleet: Fleet, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """y_0 (k,), what a leader at (q0, q0', q0'') (d,) sends at time t [s].

        Default, for joint-space laws: what a robot of the fleet would send if it moved
        as the leader, with the controller state it would start from there (a law whose
        signal depends on its state or on per-robot offsets overrides it).
        """
        Q, V, x0 = self._as_robots(fleet, q0, v0)
        return np.asarray(self.signal(fleet, t, Q, V, x0), dtype=float)[0]

    def leader_signal_rate(
        self, fleet: Fleet, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """dy_0/dt (k,) along the leader's motion (the delay history keeps it). Default:
        :meth:`signal_rate` of a robot moving as the leader, its state held."""
        Q, V, x0 = self._as_robots(fleet, q0, v0)
        A = np.broadcast_to(a0, Q.shape).copy()
        held = {name: np.zeros_like(part) for name, part in x0.items()}
        return np.asarray(self.signal_rate(fleet, t, Q, V, x0, A, held), dtype=float)[0]

    def _as_robots(
        self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Every robot at the leader's (q0, v0), with the state a robot starts from there."""
        from ..loops.base import fleet_layout, initial_state

        Q = np.broadcast_to(q0, (fleet.n, fleet.m)).copy()
        V = np.broadcast_to(v0, (fleet.n, fleet.m)).copy()
        layout = fleet_layout(self, fleet)
        x = initial_state(self, layout, fleet, Q, V, {})
        return Q, V, {name: part.copy() for name, part in layout.parts_of(x).items()}

    def check_network(self, spec: Any) -> None:  # noqa: B027 (optional hook)
        """Check the law's assumptions on the run's network (``spec``: a
        :class:`~lagcons.loops.protocol.LoopSpec`) before it starts: raise ControllerError
        where a run is impossible, warn (AssumptionWarning) where its guarantee is void."""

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
