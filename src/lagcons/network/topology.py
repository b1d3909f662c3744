"""Switching interaction topologies: which graph holds on ``[t, t + dt)``?

A topology is a finite list of possible graphs ``graphs`` (index order fixed)
and a piecewise-constant, right-continuous choice among them: with switch
instants ``0 = t_0 < t_1 < t_2 < ...``, graph ``graphs[s_k]`` holds on
``[t_k, t_{k+1})``. Times are in seconds [s].

* :class:`FixedTopology`: one graph forever;
* :class:`SwitchingTopology`: a given schedule;
* :class:`RandomSwitching`: the paper's simulation, a graph drawn uniformly at
  random every ``period`` (or after a random dwell time).

Every topology bounds its switching without generating it:
:meth:`Topology.max_switches` (an upper bound on the number of switch instants
before a horizon) and :meth:`Topology.min_dwell` (a lower bound on the time
between two of them). No call generates more than :data:`MAX_SWITCHES` switch
instants: beyond that, a :class:`~lagcons.errors.TopologyError` gives the count
and a horizon that would do, instead of minutes of work and gigabytes.

Graph conventions (edge ``(i, j)``: robot ``i`` receives from ``j``, 0-based)
are those of :mod:`lagcons.network.graph`. A topology made by
:func:`lagcons.with_leader` knows that its last vertices are leaders
(:attr:`Topology.leaders`): its description counts robots and leaders apart.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from functools import cached_property
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from .._validation import blame, is_integer, plural, positive_number, real_array
from ..errors import TopologyError
from .graph import Digraph, same_size_graphs, union

__all__ = [
    "Topology",
    "FixedTopology",
    "SwitchingTopology",
    "RandomSwitching",
    "topology_from_dict",
    "MAX_SWITCHES",
]

#: The most switch instants one call generates (``switch_times``, ``index_sequence``,
#: ``index_at`` far ahead with random dwell times, hence ``check_joint_connectivity``):
#: 10 million, about 160 MB of times and indices and a few seconds of work. A call
#: that would need more raises TopologyError with the count and a horizon that fits.
MAX_SWITCHES = 10_000_000
#: Counts are clipped here (a bound of t_end / period that would overflow an int).
_HUGE = 10**18


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _check_t_end(t_end: float) -> float:
    return positive_number(t_end, "t_end", unit="s", error=TopologyError)


def _positive(name: str, x: object) -> float:
    return positive_number(x, name, unit="s", error=TopologyError)


def _count_bound(ratio: float) -> int:
    """ceil(ratio) as an int, clipped to _HUGE (ratio >= 0, possibly inf)."""
    return math.ceil(ratio) if ratio < _HUGE else _HUGE


def _too_many(topology: Topology, count: float, t_end: float, horizon: float, why: str) -> NoReturn:
    """Refuse ``count`` switch instants in [0, t_end) (``why``: "up to " or "about ")."""
    shown = f"{count:.3g}" if why == "about " else f"{count:,.0f}"
    raise TopologyError(
        f"{topology.describe()}: [0, {t_end:g}) s holds {why}{shown} switch instants, "
        f"more than lagcons generates (MAX_SWITCHES = {MAX_SWITCHES:,}); use a horizon of at "
        f"most {horizon:.4g} s, or switch less often",
        value=count,
        valid=f"at most {MAX_SWITCHES:,} switch instants",
    )


class Topology(ABC):
    """Base class: a right-continuous, piecewise-constant choice among ``graphs``.

    Subclasses provide :meth:`index_at`, :meth:`switch_times`,
    :meth:`index_sequence`, :meth:`describe` and :meth:`to_dict`, and should
    override :meth:`max_switches` and :meth:`min_dwell` with bounds that do not
    generate the schedule (the defaults here do).
    """

    #: L, how many of the last vertices are leaders (see :attr:`leaders`).
    _leaders: int = 0

    def __init__(self, graphs: Sequence[Digraph]) -> None:
        self._graphs = same_size_graphs(graphs, TopologyError)

    @property
    def graphs(self) -> tuple[Digraph, ...]:
        """The possible graphs, in fixed index order."""
        return self._graphs

    @property
    def n(self) -> int:
        """Number of vertices of every graph (the robots, then the leaders)."""
        return self._graphs[0].n

    @property
    def leaders(self) -> int:
        """L, how many of the last vertices are leaders (:mod:`lagcons.network.leader`;
        set by :func:`lagcons.with_leader`); 0 for robots only."""
        return self._leaders

    def _set_leaders(self, count: int) -> None:
        """Mark the last ``count`` vertices as leaders (made by with_leader, or read back)."""
        if not is_integer(count, 0) or count >= self.n:
            raise TopologyError(
                f"leaders = {count!r} for a topology of {plural(self.n, 'vertex', 'vertices')}",
                value=count,
                valid=f"an integer 0..{self.n - 1}",
            )
        self._leaders = int(count)

    def _vertices(self) -> str:
        """'6 robots', or '6 robots and a leader' (for the descriptions)."""
        robots = plural(self.n - self._leaders, "robot")
        if not self._leaders:
            return robots
        return robots + (" and a leader" if self._leaders == 1 else f" and {self._leaders} leaders")

    def _leaders_dict(self) -> dict[str, Any]:
        """``{"leaders": L}`` for :meth:`to_dict` when there are leaders (else nothing, so
        a topology of robots only is described as before)."""
        return {"leaders": self._leaders} if self._leaders else {}

    @cached_property
    def union_graph(self) -> Digraph:
        """The union of all possible graphs (every edge that can ever be active)."""
        return union(self._graphs)

    def graph_at(self, t: float) -> Digraph:
        """The graph holding at time ``t`` [s] (on ``[t_k, t_{k+1})``, right-continuous)."""
        return self._graphs[self.index_at(t)]

    @abstractmethod
    def index_at(self, t: float) -> int:
        """Index in ``graphs`` of the graph holding at ``t >= 0`` [s]; O(log K)."""

    @abstractmethod
    def switch_times(self, t_end: float) -> np.ndarray:
        """Switch instants ``t_k`` with ``0 < t_k < t_end`` [s], increasing, read-only."""

    @abstractmethod
    def index_sequence(self, t_end: float) -> np.ndarray:
        """Graph index on each of ``[0, t_1), [t_1, t_2), ..., [t_K, t_end)``.

        int64, shape ``(K + 1,)`` with ``K = len(switch_times(t_end))``, read-only.
        """

    def max_switches(self, t_end: float) -> int:
        """An upper bound on the number of switch instants in ``(0, t_end)``, without
        generating them (O(1) for the lagcons topologies)."""
        return int(self.switch_times(t_end).size)

    def min_dwell(self, t_end: float | None = None) -> float:
        """A lower bound [s] on ``t_{k+1} - t_k`` (``t_0 = 0``) over the switch instants
        before ``t_end`` (all of them when None); ``inf`` without switches."""
        if t_end is None:
            return 0.0  # the only bound that holds without looking at the schedule
        times = self.switch_times(t_end)
        return float(np.diff(np.concatenate(([0.0], times))).min()) if times.size else math.inf

    @abstractmethod
    def describe(self) -> str:
        """One line describing the topology, for printing before a run."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The settings as plain Python values (see :func:`topology_from_dict`)."""

    def _check_t(self, t: float) -> None:
        try:
            ok = t >= 0  # also catches NaN
        except TypeError:
            ok = False
        if not ok:
            why = "negative" if isinstance(t, (int, float)) and t < 0 else "not a number >= 0"
            raise TopologyError(f"time t = {t!r} s is {why}", value=t, valid="t >= 0 [s]")

    def _graphs_dict(self) -> list[dict[str, Any]]:
        return [g.to_dict() for g in self._graphs]

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.describe()}>"


class FixedTopology(Topology):
    """One graph for all time (the paper's Theorem 2 setting)."""

    def __init__(self, graph: Digraph) -> None:
        with blame("graphs"):
            super().__init__([graph])

    @property
    def graph(self) -> Digraph:
        """The graph."""
        return self._graphs[0]

    def index_at(self, t: float) -> int:
        self._check_t(t)
        return 0

    def switch_times(self, t_end: float) -> np.ndarray:
        _check_t_end(t_end)
        return _readonly(np.zeros(0))

    def index_sequence(self, t_end: float) -> np.ndarray:
        _check_t_end(t_end)
        return _readonly(np.zeros(1, dtype=np.int64))

    def max_switches(self, t_end: float) -> int:
        _check_t_end(t_end)
        return 0

    def min_dwell(self, t_end: float | None = None) -> float:
        return math.inf

    def describe(self) -> str:
        g = self.graph
        tree = "has a" if g.has_spanning_tree() else "has no"
        return (
            f"fixed graph on {self._vertices()}, {plural(len(g.edges), 'edge')} "
            f"({tree} directed spanning tree)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "fixed", "graphs": self._graphs_dict(), **self._leaders_dict()}


class SwitchingTopology(Topology):
    """A given switching schedule.

    Parameters
    ----------
    graphs:
        The possible graphs (same number of vertices).
    switch_times:
        The instants ``t_1 < t_2 < ... < t_K`` [s], finite and ``> 0``. A
        leading ``t_0 = 0`` may be included (then ``sequence`` has the same
        length as ``switch_times``).
    sequence:
        Indices into ``graphs``: ``sequence[k]`` holds on ``[t_k, t_{k+1})``
        with ``t_0 = 0``; the last one holds after ``t_K`` forever. Length
        ``K + 1``.
    """

    def __init__(
        self, graphs: Sequence[Digraph], switch_times: ArrayLike, sequence: Sequence[int]
    ) -> None:
        with blame("graphs"):
            super().__init__(graphs)
        with blame("switch_times"):
            times = real_array(
                switch_times, "switch_times", finite=False, error=TopologyError, unit="s"
            ).reshape(-1)
        with blame("sequence"):
            try:
                seq = np.array(sequence, dtype=object).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise TopologyError(
                    f"sequence must be a 1-D list of graph indices: {exc}",
                    value=sequence,
                    valid="graph indices",
                ) from None
            if times.size and times[0] == 0 and seq.size == times.size:
                times = times[1:]
            if seq.size != times.size + 1:
                indices = plural(seq.size, "graph index", "graph indices")
                instants = plural(times.size, "switch instant")
                raise TopologyError(
                    f"{indices} for {instants} t_1..t_K; sequence[k] is the graph on "
                    "[t_k, t_{k+1}) with t_0 = 0",
                    value=seq.size,
                    valid=times.size + 1,
                )
        with blame("switch_times"):
            for k, t in enumerate(times):
                if not (math.isfinite(t) and t > 0):
                    raise TopologyError(
                        f"switch time t_{k + 1} = {t} s is not finite and > 0",
                        value=float(t),
                        valid="finite times > 0",
                    )
            steps = np.flatnonzero(np.diff(times) <= 0)
            if steps.size:
                k = int(steps[0]) + 1
                raise TopologyError(
                    f"switch times are not increasing: t_{k} = {times[k - 1]} s, "
                    f"t_{k + 1} = {times[k]} s",
                    value=(float(times[k - 1]), float(times[k])),
                    valid="strictly increasing times",
                )
        count = len(self._graphs)
        with blame("sequence"):
            for k, s in enumerate(seq.tolist()):
                if (
                    isinstance(s, bool)
                    or not isinstance(s, (int, np.integer))
                    or not 0 <= s < count
                ):
                    raise TopologyError(
                        f"sequence[{k}] = {s!r} is not a graph index 0..{count - 1}",
                        value=s,
                        valid=f"integers 0..{count - 1}",
                    )
        self._times = _readonly(times)
        self._times_list = times.tolist()
        self._seq = _readonly(seq.astype(np.int64))
        self._seq_list = self._seq.tolist()
        # shortest interval [t_k, t_{k+1}) (t_0 = 0) among the first k + 1, for min_dwell
        gaps = np.diff(np.concatenate(([0.0], times)))
        self._shortest_gap = _readonly(np.minimum.accumulate(gaps)) if gaps.size else gaps

    def index_at(self, t: float) -> int:
        self._check_t(t)
        return self._seq_list[bisect.bisect_right(self._times_list, t)]

    def switch_times(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        return self._times[: np.searchsorted(self._times, t_end, side="left")]

    def index_sequence(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        return self._seq[: np.searchsorted(self._times, t_end, side="left") + 1]

    def max_switches(self, t_end: float) -> int:
        t_end = _check_t_end(t_end)
        return int(np.searchsorted(self._times, t_end, side="left"))

    def min_dwell(self, t_end: float | None = None) -> float:
        count = self._times.size
        if t_end is not None:
            count = int(np.searchsorted(self._times, _check_t_end(t_end), side="left"))
        return float(self._shortest_gap[count - 1]) if count else math.inf

    def describe(self) -> str:
        return (
            f"given schedule among {plural(len(self._graphs), 'graph')} on "
            f"{self._vertices()}, {plural(self._times.size, 'switch', 'switches')}"
            + (f" up to t = {self._times[-1]:g} s" if self._times.size else "")
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "schedule",
            "graphs": self._graphs_dict(),
            "switch_times": self._times.tolist(),
            "sequence": self._seq.tolist(),
            **self._leaders_dict(),
        }


#: Draws are made in blocks of this many intervals, block ``b`` from
#: ``SeedSequence(seed, spawn_key=(b,))``. Part of the reproducibility contract.
BLOCK = 4096


class RandomSwitching(Topology):
    """The paper's random switching: a graph drawn uniformly at random per interval.

    Parameters
    ----------
    graphs:
        The possible graphs (same number of vertices).
    period:
        Interval length [s] when ``dwell`` is None: switches at ``k * period``.
    seed:
        Non-negative integer. The schedule depends only on ``seed`` (and
        ``dwell``), not on the simulator's step, on ``t_end`` or on the order
        of the queries: interval ``k`` takes its draws from block
        ``k // 4096``, generated from ``numpy.random.SeedSequence(seed,
        spawn_key=(block,))`` (graph indices first, then dwell times).
    dwell:
        ``(T_D, T_0)`` with ``0 < T_D < T_0`` [s]: interval lengths drawn
        uniformly from ``[T_D, T_0)`` (the paper's ``T_D <= t_{k+1} - t_k <
        T_0``); ``period`` is then ignored. The graph sequence is the same as
        without ``dwell`` for the same seed.

    Notes
    -----
    A draw may repeat the previous graph; its instant still counts as a switch
    instant (the graph just does not change there).
    """

    def __init__(
        self,
        graphs: Sequence[Digraph],
        period: float = 0.05,
        seed: int = 0,
        dwell: tuple[float, float] | None = None,
    ) -> None:
        with blame("graphs"):
            super().__init__(graphs)
        if not is_integer(seed, 0):
            with blame("seed"):
                raise TopologyError(
                    f"seed = {seed!r} is not a non-negative integer", value=seed, valid="int >= 0"
                )
        self._seed = int(seed)
        if dwell is None:
            with blame("period"):
                self._period: float | None = _positive("period", period)
            self._dwell: tuple[float, float] | None = None
        else:
            with blame("dwell"):
                try:
                    t_d, t_0 = dwell
                except (TypeError, ValueError):
                    raise TopologyError(
                        f"dwell = {dwell!r} is not a pair (T_D, T_0)",
                        value=dwell,
                        valid="(T_D, T_0) with 0 < T_D < T_0",
                    ) from None
                t_d, t_0 = _positive("dwell T_D", t_d), _positive("dwell T_0", t_0)
                if not t_d < t_0:
                    raise TopologyError(
                        f"dwell = {dwell!r}: T_D = {t_d} s is not < T_0 = {t_0} s",
                        value=dwell,
                        valid="(T_D, T_0) with 0 < T_D < T_0",
                    )
            self._period = None
            self._dwell = (t_d, t_0)
        # graph indices of block b (generated on demand, any b); with dwell, the switch
        # instants t_{bB+1} .. t_{(b+1)B} of blocks 0, 1, ... (in order) and their ends
        self._idx_blocks: dict[int, np.ndarray] = {}
        self._time_blocks: list[np.ndarray] = []
        self._block_ends: list[float] = []

    @property
    def period(self) -> float | None:
        """Fixed interval length [s], or None with a random dwell time."""
        return self._period

    @property
    def dwell(self) -> tuple[float, float] | None:
        """``(T_D, T_0)`` [s] when interval lengths are random, else None."""
        return self._dwell

    @property
    def seed(self) -> int:
        """The seed."""
        return self._seed

    def max_switches(self, t_end: float) -> int:
        """``ceil(t_end / period)``, or ``ceil(t_end / T_D)`` with random dwell times."""
        t_end = _check_t_end(t_end)
        return _count_bound(t_end / self.min_dwell())

    def min_dwell(self, t_end: float | None = None) -> float:
        """``period``, or ``T_D`` with random dwell times (a bound: draws are >= T_D)."""
        if self._period is not None:
            return self._period
        assert self._dwell is not None
        return self._dwell[0]

    def _block(self, b: int) -> np.ndarray:
        """The graph indices of block ``b`` (intervals ``b B .. (b + 1) B - 1``)."""
        idx = self._idx_blocks.get(b)
        if idx is None:
            rng = np.random.default_rng(np.random.SeedSequence(self._seed, spawn_key=(b,)))
            idx = _readonly(rng.integers(0, len(self._graphs), size=BLOCK).astype(np.int64))
            self._idx_blocks[b] = idx
            if self._dwell is not None and b == len(self._time_blocks):
                self._append_times(rng)
        return idx

    def _append_times(self, rng: np.random.Generator) -> None:
        """The next block of switch instants, from that block's generator (after its indices)."""
        assert self._dwell is not None
        lengths = rng.uniform(self._dwell[0], self._dwell[1], size=BLOCK)
        start = self._block_ends[-1] if self._block_ends else 0.0
        ends = start + np.cumsum(lengths)
        self._time_blocks.append(_readonly(ends))
        self._block_ends.append(float(ends[-1]))

    def _times_until(self, t: float) -> None:
        """With dwell: generate blocks of switch instants until one lies beyond ``t``.

        Refuses (TopologyError) a ``t`` that needs more than MAX_SWITCHES instants: at
        once when even intervals of T_0 would need more, else when generation reaches it.
        """
        assert self._dwell is not None
        t_d, t_0 = self._dwell
        mean = 0.5 * (t_d + t_0)
        if t / t_0 > MAX_SWITCHES:
            _too_many(self, t / mean, t, MAX_SWITCHES * mean, "about ")
        while not self._block_ends or self._block_ends[-1] <= t:
            b = len(self._time_blocks)
            if b * BLOCK > MAX_SWITCHES:
                _too_many(self, t / mean, t, MAX_SWITCHES * mean, "about ")
            if b in self._idx_blocks:
                rng = np.random.default_rng(np.random.SeedSequence(self._seed, spawn_key=(b,)))
                rng.integers(0, len(self._graphs), size=BLOCK)  # the block's index draws
                self._append_times(rng)
            else:
                self._block(b)

    def _intervals_before(self, t: float) -> int:
        """Number of switch instants ``t_k <= t`` (k >= 1): the interval index of ``t``."""
        if self._period is not None:
            k = int(t // self._period)
            while (k + 1) * self._period <= t:
                k += 1
            while k > 0 and k * self._period > t:
                k -= 1
            return k
        self._times_until(t)
        b = bisect.bisect_right(self._block_ends, t)
        within = int(np.searchsorted(self._time_blocks[b], t, side="right"))
        return b * BLOCK + within

    def index_at(self, t: float) -> int:
        self._check_t(t)
        k = self._intervals_before(t)
        return int(self._block(k // BLOCK)[k % BLOCK])

    def _check_count(self, t_end: float) -> None:
        if self._period is not None:
            count = self.max_switches(t_end)
            if count > MAX_SWITCHES:
                _too_many(self, count, t_end, MAX_SWITCHES * self._period, "up to ")

    def switch_times(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        self._check_count(t_end)
        if self._period is not None:
            times = np.arange(1, math.ceil(t_end / self._period) + 1, dtype=np.float64)
            times *= self._period
            return _readonly(times[: np.searchsorted(times, t_end, side="left")])
        self._times_until(t_end)
        times = np.concatenate(self._time_blocks)
        return _readonly(times[: np.searchsorted(times, t_end, side="left")].copy())

    def index_sequence(self, t_end: float) -> np.ndarray:
        count = self.switch_times(t_end).size + 1
        blocks = [self._block(b) for b in range(-(-count // BLOCK))]
        return _readonly(np.concatenate(blocks)[:count].copy())

    def describe(self) -> str:
        every = (
            f"every {self._period:g} s"
            if self._period is not None
            else f"after dwell times uniform in [{self._dwell[0]:g}, {self._dwell[1]:g}) s"  # type: ignore[index]
        )
        return (
            f"random switching among {plural(len(self._graphs), 'graph')} on "
            f"{self._vertices()} {every} (uniform, seed {self._seed})"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "random",
            "graphs": self._graphs_dict(),
            "period": self._period,
            "seed": self._seed,
            "dwell": list(self._dwell) if self._dwell is not None else None,
            **self._leaders_dict(),
        }


def topology_from_dict(d: dict[str, Any]) -> Topology:
    """Rebuild a topology from its :meth:`Topology.to_dict` description."""
    kind = d.get("kind") if isinstance(d, dict) else None
    kinds = ("fixed", "schedule", "random")
    if kind not in kinds:
        raise TopologyError(f"unknown topology kind {kind!r}", value=kind, valid=kinds)
    graphs = [Digraph.from_dict(g) for g in d.get("graphs", [])]
    try:
        topology: Topology
        if kind == "fixed":
            (graph,) = graphs
            topology = FixedTopology(graph)
        elif kind == "schedule":
            topology = SwitchingTopology(graphs, d["switch_times"], d["sequence"])
        else:
            dwell = d.get("dwell")
            topology = RandomSwitching(
                graphs,
                period=d["period"] if dwell is None else 0.05,
                seed=d["seed"],
                dwell=None if dwell is None else (dwell[0], dwell[1]),
            )
        topology._set_leaders(d.get("leaders", 0))
        return topology
    except (KeyError, ValueError) as exc:
        if isinstance(exc, TopologyError):
            raise
        raise TopologyError(
            f"incomplete {kind} topology description: {exc!r}",
            value=d,
            valid="a dict produced by Topology.to_dict()",
        ) from None
