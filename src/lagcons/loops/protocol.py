"""The closed loop as the simulator sees it: the state layout, the protocol, the run's spec.

A closed loop is the fleet's plant, its controllers and the network between them, as
one flat state x and its time derivative x' = f(t, x) for a given active graph. The
state is

    x = [q (n m), v (n m), controller state, part by part]

with q and v padded to m = the fleet's largest dof (:mod:`lagcons.fleet`), and each
part of the controller state (``("z", ...)``, ``("theta_hat", ...)``) holding robot
0's entries, then robot 1's, ... (:class:`StateLayout`).

Every path that runs a law implements :class:`ClosedLoop`: the per-robot form of any
:class:`~lagcons.control.protocol.Controller`, the numpy form of a
:class:`~lagcons.control.batched.FleetController`, and the compiled kernel. The
simulator (:mod:`lagcons.sim.integrator`) uses nothing else; which path runs comes from
the controller's backend table (:mod:`lagcons.loops.backends`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet
    from ..network.graph import Digraph

__all__ = ["ClosedLoop", "LoopSpec", "StateLayout", "ExternalTorque", "InitialHistory"]

#: ``f(t, i, q_i, v_i) -> (m_i,)``: a torque added to robot i's plant [N m].
ExternalTorque = Callable[[float, int, np.ndarray, np.ndarray], Any]
#: ``phi(t) -> (n, k)``: the signal before t = 0, for delayed runs.
InitialHistory = Callable[[float], np.ndarray]


class StateLayout:
    """Where q, v and each controller-state part sit in the flat state of n robots.

    Parameters
    ----------
    n, m:
        Robots, and the (padded) joint count of q and v.
    parts:
        ``(name, sizes)`` per part, ``sizes`` one int per robot.
    flat:
        The parts handed out flat, robot by robot (declared with one size per robot,
        e.g. theta_hat with p_i parameters); the others (declared with one size r for
        every robot) as (n, r).
    """

    def __init__(
        self,
        n: int,
        m: int,
        parts: Sequence[tuple[str, Sequence[int]]],
        flat: Sequence[str] = (),
    ) -> None:
        self.n, self.m = int(n), int(m)
        self.flat = frozenset(flat)
        nm = self.n * self.m
        self.parts: tuple[tuple[str, tuple[int, ...]], ...] = tuple(
            (str(name), tuple(int(r) for r in sizes)) for name, sizes in parts
        )
        self.slices: dict[str, slice] = {}
        self.offsets: dict[str, np.ndarray] = {}
        start = 2 * nm
        for name, sizes in self.parts:
            offsets = np.concatenate([[0], np.cumsum(sizes, dtype=np.intp)]).astype(np.intp)
            self.offsets[name] = offsets
            self.slices[name] = slice(start, start + int(offsets[-1]))
            start += int(offsets[-1])
        self.size = start
        self.n_state = start - 2 * nm
        # per robot, the positions of its entries in the controller block, part by part
        index: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        base = 0
        for name, _ in self.parts:
            off = self.offsets[name]
            for i in range(self.n):
                index[i].append(base + np.arange(off[i], off[i + 1]))
            base += int(off[-1])
        self.robot_index = tuple(
            np.concatenate(ix).astype(np.intp) if ix else np.zeros(0, np.intp) for ix in index
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StateLayout) and (self.n, self.m, self.parts) == (
            other.n,
            other.m,
            other.parts,
        )

    def __hash__(self) -> int:
        return hash((self.n, self.m, self.parts))

    def __repr__(self) -> str:
        return f"StateLayout(n={self.n}, m={self.m}, parts={self.parts})"

    @property
    def names(self) -> tuple[str, ...]:
        """The parts' names, in order."""
        return tuple(name for name, _ in self.parts)

    def q(self, x: np.ndarray) -> np.ndarray:
        """q (n, m), a view into x."""
        return x[: self.n * self.m].reshape(self.n, self.m)

    def v(self, x: np.ndarray) -> np.ndarray:
        """v (n, m), a view into x."""
        nm = self.n * self.m
        return x[nm : 2 * nm].reshape(self.n, self.m)

    def part(self, x: np.ndarray, name: str) -> np.ndarray:
        """Part ``name`` of x, a view: flat (robot by robot) for a part in :attr:`flat`,
        else (n, r)."""
        flat = x[self.slices[name]]
        if name in self.flat:
            return flat
        sizes = dict(self.parts)[name]
        return flat.reshape(self.n, sizes[0] if sizes else 0)

    def parts_of(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every part of x by name (views, as :meth:`part`)."""
        return {name: self.part(x, name) for name, _ in self.parts}

    def controller_block(self, x: np.ndarray) -> np.ndarray:
        """The controllers' states, part by part, a view into x."""
        return x[2 * self.n * self.m :]

    def robot_state(self, x: np.ndarray, i: int) -> np.ndarray:
        """Robot i's (q_i, v_i, x_i), concatenated (a copy)."""
        return np.concatenate(
            [self.q(x)[i], self.v(x)[i], self.controller_block(x)[self.robot_index[i]]]
        )

    def as_tuple(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The parts in the form :class:`~lagcons.sim.trajectory.Trajectory` records."""
        return self.parts


@dataclass(frozen=True)
class LoopSpec:
    """What a closed loop is built from (a backend table's builders receive it).

    ``fleet`` the robots; ``graphs`` the topology's graphs (indexed as it does);
    ``delays`` (n, n) constant T_ij [s] (the models' upper bounds when they vary) or
    None; ``varying_delays`` the per-edge models when some vary in time
    (:class:`~lagcons.network.delay_models.EdgeDelays`), else None; ``messages`` the
    message plan of sampled communication (None: continuous); ``events`` the run's sorted
    events (messages, controller samples; :mod:`lagcons.loops.messages`);
    ``control_period`` the sampled-data controller's period h [s] (None: continuous);
    ``t_final`` the horizon [s]; ``external_torque`` and ``initial_history`` (see
    :func:`lagcons.simulate`); ``threads`` the compiled kernel's (None: the cores).
    ``leaders`` the leader vertices (:class:`lagcons.Leader`, vertices n, n + 1, ... of
    every graph and of ``delays``, which are then (n + L, n + L)).
    """

    fleet: Fleet
    graphs: tuple[Digraph, ...]
    delays: np.ndarray | None = None
    external_torque: ExternalTorque | None = None
    initial_history: InitialHistory | None = None
    threads: int | None = None
    varying_delays: Any = None
    messages: Any = None
    events: Any = None
    control_period: float | None = None
    t_final: float = 0.0
    leaders: tuple[Any, ...] = ()


@runtime_checkable
class ClosedLoop(Protocol):
    """One path of a law on a fleet and a network: what the integrator uses.

    A stage is one evaluation of :meth:`derivative`; after it, :attr:`tau` and :attr:`y`
    hold that stage's torques (n, m) and signals (n, k) (overwritten by the next), and
    :meth:`outputs` the controller's recorded quantities.
    """

    #: Which backend this is: "compiled", "numpy" or "per_robot".
    backend: str
    #: Threads the loop runs on.
    threads: int
    fleet: Fleet
    layout: StateLayout
    #: Signal size k.
    k: int
    #: The delay history (``start(y0)``, ``count``, ``nbytes``), or None without delays.
    history: Any
    #: Whether :meth:`run_steps` is offered (a compiled loop runs whole steps itself).
    runs_steps: bool

    @property
    def tau(self) -> np.ndarray:
        """The last stage's control torques (n, m) [N m] (without external torque)."""
        ...

    @property
    def y(self) -> np.ndarray:
        """The last stage's signals (n, k)."""
        ...

    def initial_state(
        self, q0: np.ndarray, v0: np.ndarray, overrides: Mapping[str, Any]
    ) -> np.ndarray:
        """The flat state at t = 0; ``overrides`` replaces state parts by name."""
        ...

    def signal_of(self, x: np.ndarray) -> np.ndarray:
        """Every robot's signal (n, k) at state x (t = 0)."""
        ...

    def derivative(
        self, t: float, x: np.ndarray, graph: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph`` active (into ``out`` when given)."""
        ...

    def step(
        self, t: float, x: np.ndarray, h: float, graph: int, k1: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """One classical RK4 step of length h from (t, x), k1 = f(t, x) given, into out."""
        ...

    def start_network(self, y0: np.ndarray) -> None:
        """At t = 0, before the first stage: the delay history's default past y(0) and what
        every receiver of a sampled network holds first."""
        ...

    def handle_events(self, t: float, x: np.ndarray, graph: int, lo: int, hi: int) -> None:
        """The run's events lo .. hi - 1 (``spec.events``), all at time t [s], at state x
        with graph ``graph`` active (messages sent and delivered, controller samples)."""
        ...

    def push_history(
        self, t: float, x: np.ndarray, k1: np.ndarray, left: np.ndarray | None
    ) -> None:
        """The delay history's sample at step boundary t: y(t) and its one-sided rates,
        after ``derivative(t, x)`` gave k1 (and ``left``, the old graph's at a switch)."""
        ...

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The controller's recorded outputs at x (after :meth:`derivative` of x)."""
        ...

    def stiffness(self) -> np.ndarray:
        """Each robot's largest velocity-feedback gain [N m s/rad] (the step-size check)."""
        ...

    def lyapunov_terms(self) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """(theta_i, Gamma_i^-1) of an adaptive law's V_i, or None."""
        ...

    def run_steps(
        self,
        x: np.ndarray,
        schedule: Any,
        recorder: Any,
    ) -> int:
        """Run the steps of ``schedule`` in place on x (recording into ``recorder``);
        returns how many it ran (only when :attr:`runs_steps`)."""
        ...
