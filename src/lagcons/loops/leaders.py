"""Leader vertices in the numpy loop: their signals as extra source rows of the network.

With L leaders (:mod:`lagcons.network.leader`) the graphs and the delays have n + L
vertices, the leaders last. :class:`LeaderLoop` is the numpy loop
(:class:`~lagcons.loops.numpy_loop.NumpyLoop`) whose network reads, at every stage,

    sources = [y_0 .. y_{n-1}  (the robots' signals);  y_{0,1} .. y_{0,L}  (the leaders')]

where a leader's signal is the law applied to its prescribed motion
(``law.leader_signal(fleet, t, q_0, q_0', q_0'')``). The coupling
(:class:`~lagcons.loops.coupling.Coupling` on n + L vertices) computes e for every
vertex and hands out the robots' n rows (a leader's row has no edge: it listens to
nobody); the delay history (:class:`~lagcons.loops.history.SignalHistory`, n + L rows)
keeps the leaders' signals and their rates (``law.leader_signal_rate``) beside the
robots', so a delayed leader is read exactly like a delayed robot. Before t = 0 a
leader's history is its signal at t = 0 (as a robot's is y(0) by default).

The law's output ``"leader"`` (n, d) records the leader's coordinates q_0(t) on every
robot's row (the target of robot i is q_0(t) plus its formation offset).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import plural
from ..errors import ControllerError, InvalidArgumentError
from .coupling import Coupling
from .history import SignalHistory, initial_value
from .numpy_loop import NumpyLoop
from .protocol import LoopSpec

if TYPE_CHECKING:  # pragma: no cover
    from ..control.batched import FleetController
    from ..fleet import Fleet

__all__ = ["LeaderLoop", "LeaderSignals", "numpy_loop", "robots_only"]


def numpy_loop(spec: LoopSpec, law: FleetController, backend: str = "numpy") -> NumpyLoop:
    """The numpy loop of ``law`` on ``spec``: a :class:`LeaderLoop` when the run has leaders."""
    if spec.leaders:
        return LeaderLoop(spec, law, backend)
    return NumpyLoop(spec, law, backend)


def robots_only(spec: LoopSpec) -> LoopSpec:
    """``spec`` without its leaders and network: the robots' subgraphs (n vertices), no
    delays (the :class:`LeaderLoop` builds the network of n + L vertices itself)."""
    from ..network.graph import Digraph

    n = spec.fleet.n
    graphs = tuple(Digraph(np.asarray(g.adjacency)[:n, :n]) for g in spec.graphs)
    return dataclasses.replace(
        spec, graphs=graphs, delays=None, varying_delays=None, messages=None, leaders=()
    )


class LeaderSignals:
    """The leaders' motions and what the law makes of them at time t, cached by t.

    Checks each leader against the law: its motion has the coordinates the law reads
    (``law.leader_size``) and is smooth enough (``law.leader_smoothness`` continuous
    derivatives); one line naming the leader, the law and both values otherwise.
    """

    def __init__(self, law: FleetController, fleet: Fleet, leaders: Sequence[Any], k: int) -> None:
        self.law, self.fleet, self.leaders, self.k = law, fleet, tuple(leaders), k
        # the law's own name (a shipped law's fleet form keeps it as .law, a per-robot
        # law adapted as .controller)
        name = type(getattr(law, "law", getattr(law, "controller", law))).__name__
        size = int(law.leader_size(fleet))
        need = int(getattr(law, "leader_smoothness", 2))
        for leader in self.leaders:
            motion = leader.motion
            if motion.dim != size:
                raise ControllerError(
                    f"leader {leader.name!r} moves {plural(motion.dim, 'coordinate')} but "
                    f"{name} reads {size}: "
                    + ("the joint positions [rad]" if law.space == "joint" else "a position [m]"),
                    value=motion.dim,
                    valid=size,
                )
            smooth = motion.continuous_derivatives
            if smooth < need:
                shown = "all" if smooth == math.inf else int(smooth)
                raise ControllerError(
                    f"leader {leader.name!r} ({motion.describe()}) has {shown} continuous "
                    f"derivatives; {name} needs {need} (its signal reads q_0' and the delay "
                    "history and reference accelerations its rate): not smooth enough",
                    value=smooth,
                    valid=f">= {need} continuous derivatives (Sine, SmoothStep, Spline, ...)",
                )
        self._trusted = bool(getattr(law, "trusted", False))
        self._t: float | None = None
        self._state: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._y = np.zeros((len(self.leaders), k))
        self._rate_t: float | None = None
        self._rate = np.zeros((len(self.leaders), k))

    def _motions(self, t: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        if t != self._t:
            self._state = [leader.motion.at(t) for leader in self.leaders]
            for row, (q0, v0, a0) in zip(self._y, self._state):
                row[...] = self._checked(
                    self.law.leader_signal(self.fleet, t, q0, v0, a0), "leader_signal"
                )
            self._t = t
        return self._state

    def _checked(self, value: Any, what: str) -> np.ndarray:
        if self._trusted and type(value) is np.ndarray:  # lagcons's own laws, tested
            return value
        arr = np.asarray(value, dtype=float)
        if arr.shape != (self.k,) or not np.isfinite(arr).all():
            raise ControllerError(
                f"{type(self.law).__name__}.{what} gave shape {arr.shape} "
                f"(finite: {bool(np.isfinite(arr).all())}); expected a finite (k,) = "
                f"({self.k},) array",
                value=arr.shape,
                valid=(self.k,),
            )
        return arr

    def signals(self, t: float) -> np.ndarray:
        """The leaders' signals (L, k) at time t [s] (an internal buffer)."""
        self._motions(t)
        return self._y

    def rates(self, t: float) -> np.ndarray:
        """The leaders' signal rates (L, k) at time t [s] (an internal buffer)."""
        if t != self._rate_t:
            for row, (q0, v0, a0) in zip(self._rate, self._motions(t)):
                row[...] = self._checked(
                    self.law.leader_signal_rate(self.fleet, t, q0, v0, a0), "leader_signal_rate"
                )
            self._rate_t = t
        return self._rate

    def coordinates(self, t: float) -> np.ndarray:
        """The leaders' positions q_0 (L, d) at time t [s] (a new array)."""
        return np.stack([q0 for q0, _, _ in self._motions(t)])


class _LeaderCoupling:
    """The coupling on n + L vertices, fed the leaders' signals; hands out e of the robots."""

    def __init__(self, n: int, signals: LeaderSignals, coupling: Coupling) -> None:
        self.n, self.signals, self.inner = n, signals, coupling
        self._sources = np.zeros((coupling.n, coupling.k))

    @property
    def history(self) -> SignalHistory | None:
        return self.inner.history

    @history.setter
    def history(self, value: SignalHistory | None) -> None:
        self.inner.history = value

    def disagreement(self, t: float, graph: int, y: np.ndarray) -> np.ndarray:
        """e (n, k) of the robots at time t [s] (a view of an internal buffer)."""
        n = self.n
        self._sources[:n] = y
        self._sources[n:] = self.signals.signals(t)
        return self.inner.disagreement(t, graph, self._sources)[:n]


class _LeaderHistory:
    """The delay history of n + L rows as the loop sees it: the robots' rows are filled by
    the loop, the leaders' by their signals and rates."""

    def __init__(self, n: int, signals: LeaderSignals, history: SignalHistory) -> None:
        self.n, self.signals, self.inner = n, signals, history

    def start(self, y0: np.ndarray) -> None:
        """y(0) of the robots (n, k); the leaders' at t = 0 are added."""
        self.inner.start(np.vstack([np.asarray(y0, dtype=float), self.signals.signals(0.0)]))

    def next_slot(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A sample at step boundary t: the leaders' rows filled, the robots' handed out."""
        n = self.n
        y, d_left, d_right = self.inner.next_slot(t)
        y[n:] = self.signals.signals(t)
        rates = self.signals.rates(t)
        d_left[n:] = rates  # a leader's motion is smooth: no switch changes its rate
        d_right[n:] = rates
        return y[:n], d_left[:n], d_right[:n]

    @property
    def count(self) -> int:
        return self.inner.count

    @property
    def nbytes(self) -> int:
        return self.inner.nbytes


class LeaderLoop(NumpyLoop):
    """The numpy loop of ``law`` on a network with leader vertices (module docstring)."""

    def __init__(self, spec: LoopSpec, law: FleetController, backend: str = "numpy") -> None:
        if spec.messages is not None:
            raise InvalidArgumentError(
                "a leader with sampled communication (simulate(communication=...)) is not "
                "built yet: leaders send continuously (constant or time-varying delays)",
                value="communication",
                valid="communication=None with a leader",
            )
        super().__init__(robots_only(spec), law, backend)
        self.spec = spec
        fleet = spec.fleet
        n, n_leaders = fleet.n, len(spec.leaders)
        self.leader_signals = LeaderSignals(law, fleet, spec.leaders, self.k)
        coupling = Coupling(
            n + n_leaders, self.k, spec.graphs, spec.delays, spec.varying_delays, spec.t_final
        )
        self.coupling = _LeaderCoupling(n, self.leader_signals, coupling)  # type: ignore[assignment]
        self.history = None
        if spec.delays is not None:
            phi = spec.initial_history
            history = SignalHistory(
                n + n_leaders,
                self.k,
                float(np.max(spec.delays)),
                initial_history=None if phi is None else self._with_leaders(phi),
            )
            coupling.history = history
            self.history = _LeaderHistory(n, self.leader_signals, history)  # type: ignore[assignment]

    def _with_leaders(self, phi: Any) -> Any:
        n, k = self.fleet.n, self.k

        def full(t: float) -> np.ndarray:
            return np.vstack([initial_value(phi, t, n, k), self.leader_signals.signals(0.0)])

        return full

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The law's outputs and ``"leader"``: q_0(t) (n, d) on every robot's row."""
        out = super().outputs(x)
        q0 = self.leader_signals.coordinates(self._t)[0]
        out["leader"] = np.broadcast_to(q0, (self.fleet.n, q0.size)).copy()
        return out
