"""Switching interaction topologies: which graph holds on ``[t, t + dt)``?

A topology is a finite list of possible graphs ``graphs`` (index order fixed)
and a piecewise-constant, right-continuous choice among them: with switch
instants ``0 = t_0 < t_1 < t_2 < ...``, graph ``graphs[s_k]`` holds on
``[t_k, t_{k+1})``. Times are in seconds [s].

* :class:`FixedTopology`: one graph forever;
* :class:`SwitchingTopology`: a given schedule;
* :class:`RandomSwitching`: the paper's simulation, a graph drawn uniformly at
  random every ``period`` (or after a random dwell time).

Graph conventions (edge ``(i, j)``: robot ``i`` receives from ``j``, 0-based)
are those of :mod:`lagcons.graph`.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import TopologyError
from .graph import Digraph, same_size_graphs, union

__all__ = [
    "Topology",
    "FixedTopology",
    "SwitchingTopology",
    "RandomSwitching",
    "topology_from_dict",
]


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _check_t_end(t_end: float) -> float:
    t = float(t_end)
    if not (math.isfinite(t) and t > 0):
        raise TopologyError(
            f"t_end = {t_end!r} s is not finite and > 0", value=t_end, valid="finite t_end > 0"
        )
    return t


def _positive(name: str, x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise TopologyError(f"{name} = {x!r} is not finite and > 0", value=x, valid="finite > 0")
    return v


class Topology(ABC):
    """Base class: a right-continuous, piecewise-constant choice among ``graphs``.

    Subclasses provide :meth:`index_at`, :meth:`switch_times`,
    :meth:`index_sequence`, :meth:`describe` and :meth:`to_dict`.
    """

    def __init__(self, graphs: Sequence[Digraph]) -> None:
        self._graphs = same_size_graphs(graphs, TopologyError)

    @property
    def graphs(self) -> tuple[Digraph, ...]:
        """The possible graphs, in fixed index order."""
        return self._graphs

    @property
    def n(self) -> int:
        """Number of vertices (robots) of every graph."""
        return self._graphs[0].n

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

    @abstractmethod
    def describe(self) -> str:
        """One line describing the topology, for printing before a run."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The settings as plain Python values (see :func:`topology_from_dict`)."""

    def _check_t(self, t: float) -> None:
        if not t >= 0:  # also catches NaN
            raise TopologyError(f"time t = {t!r} s is negative", value=t, valid="t >= 0")

    def _graphs_dict(self) -> list[dict[str, Any]]:
        return [g.to_dict() for g in self._graphs]

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.describe()}>"


class FixedTopology(Topology):
    """One graph for all time (the paper's Theorem 2 setting)."""

    def __init__(self, graph: Digraph) -> None:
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

    def describe(self) -> str:
        g = self.graph
        tree = "has a" if g.has_spanning_tree() else "has no"
        return f"fixed graph on {g.n} robots, {len(g.edges)} edges ({tree} directed spanning tree)"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "fixed", "graphs": self._graphs_dict()}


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
        super().__init__(graphs)
        try:
            times = np.array(switch_times, dtype=np.float64).reshape(-1)
            seq = np.array(sequence, dtype=object).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TopologyError(
                f"switch_times and sequence must be 1-D numeric: {exc}",
                value=(switch_times, sequence),
                valid="increasing times > 0 and graph indices",
            ) from None
        if times.size and times[0] == 0 and seq.size == times.size:
            times = times[1:]
        if seq.size != times.size + 1:
            raise TopologyError(
                f"{seq.size} graph indices for {times.size} switch instants t_1..t_K;"
                " sequence[k] is the graph on [t_k, t_{k+1}) with t_0 = 0",
                value=seq.size,
                valid=times.size + 1,
            )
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
        for k, s in enumerate(seq.tolist()):
            if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s < count:
                raise TopologyError(
                    f"sequence[{k}] = {s!r} is not a graph index 0..{count - 1}",
                    value=s,
                    valid=f"integers 0..{count - 1}",
                )
        self._times = _readonly(times)
        self._times_list = times.tolist()
        self._seq = _readonly(seq.astype(np.int64))
        self._seq_list = self._seq.tolist()

    def index_at(self, t: float) -> int:
        self._check_t(t)
        return self._seq_list[bisect.bisect_right(self._times_list, t)]

    def switch_times(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        return self._times[: np.searchsorted(self._times, t_end, side="left")]

    def index_sequence(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        return self._seq[: np.searchsorted(self._times, t_end, side="left") + 1]

    def describe(self) -> str:
        return (
            f"given schedule among {len(self._graphs)} graphs on {self.n} robots,"
            f" {self._times.size} switches"
            + (f" up to t = {self._times[-1]:g} s" if self._times.size else "")
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "schedule",
            "graphs": self._graphs_dict(),
            "switch_times": self._times.tolist(),
            "sequence": self._seq.tolist(),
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
        super().__init__(graphs)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise TopologyError(
                f"seed = {seed!r} is not a non-negative integer", value=seed, valid="int >= 0"
            )
        self._seed = int(seed)
        if dwell is None:
            self._period: float | None = _positive("period", period)
            self._dwell: tuple[float, float] | None = None
        else:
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
        self._idx_blocks: list[np.ndarray] = []
        # with dwell: switch instants t_{bB+1} .. t_{(b+1)B} of block b, and block ends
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

    def _generate(self, blocks: int) -> None:
        """Make sure the first ``blocks`` blocks of draws exist."""
        count = len(self._graphs)
        while len(self._idx_blocks) < blocks:
            b = len(self._idx_blocks)
            rng = np.random.default_rng(np.random.SeedSequence(self._seed, spawn_key=(b,)))
            idx = rng.integers(0, count, size=BLOCK).astype(np.int64)
            self._idx_blocks.append(_readonly(idx))
            if self._dwell is not None:
                lengths = rng.uniform(self._dwell[0], self._dwell[1], size=BLOCK)
                start = self._block_ends[-1] if self._block_ends else 0.0
                ends = start + np.cumsum(lengths)
                self._time_blocks.append(_readonly(ends))
                self._block_ends.append(float(ends[-1]))

    def _intervals_before(self, t: float) -> int:
        """Number of switch instants ``t_k <= t`` (k >= 1): the interval index of ``t``."""
        if self._period is not None:
            k = int(t // self._period)
            while (k + 1) * self._period <= t:
                k += 1
            while k > 0 and k * self._period > t:
                k -= 1
            return k
        while not self._block_ends or self._block_ends[-1] <= t:
            self._generate(len(self._idx_blocks) + 1)
        b = bisect.bisect_right(self._block_ends, t)
        within = int(np.searchsorted(self._time_blocks[b], t, side="right"))
        return b * BLOCK + within

    def index_at(self, t: float) -> int:
        self._check_t(t)
        k = self._intervals_before(t)
        self._generate(k // BLOCK + 1)
        return int(self._idx_blocks[k // BLOCK][k % BLOCK])

    def switch_times(self, t_end: float) -> np.ndarray:
        t_end = _check_t_end(t_end)
        if self._period is not None:
            k = np.arange(1, math.ceil(t_end / self._period) + 1)
            times = k * self._period
            return _readonly(times[times < t_end])
        self._intervals_before(t_end)  # generates the blocks up to t_end
        times = np.concatenate(self._time_blocks)
        return _readonly(times[: np.searchsorted(times, t_end, side="left")].copy())

    def index_sequence(self, t_end: float) -> np.ndarray:
        count = self.switch_times(t_end).size + 1
        self._generate(-(-count // BLOCK))
        return _readonly(np.concatenate(self._idx_blocks)[:count].copy())

    def describe(self) -> str:
        every = (
            f"every {self._period:g} s"
            if self._period is not None
            else f"after dwell times uniform in [{self._dwell[0]:g}, {self._dwell[1]:g}) s"  # type: ignore[index]
        )
        return (
            f"random switching among {len(self._graphs)} graphs on {self.n} robots"
            f" {every} (uniform, seed {self._seed})"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "random",
            "graphs": self._graphs_dict(),
            "period": self._period,
            "seed": self._seed,
            "dwell": list(self._dwell) if self._dwell is not None else None,
        }


def topology_from_dict(d: dict[str, Any]) -> Topology:
    """Rebuild a topology from its :meth:`Topology.to_dict` description."""
    kind = d.get("kind") if isinstance(d, dict) else None
    kinds = ("fixed", "schedule", "random")
    if kind not in kinds:
        raise TopologyError(f"unknown topology kind {kind!r}", value=kind, valid=kinds)
    graphs = [Digraph.from_dict(g) for g in d.get("graphs", [])]
    try:
        if kind == "fixed":
            (graph,) = graphs
            return FixedTopology(graph)
        if kind == "schedule":
            return SwitchingTopology(graphs, d["switch_times"], d["sequence"])
        dwell = d.get("dwell")
        return RandomSwitching(
            graphs,
            period=d["period"] if dwell is None else 0.05,
            seed=d["seed"],
            dwell=None if dwell is None else (dwell[0], dwell[1]),
        )
    except (KeyError, ValueError) as exc:
        if isinstance(exc, TopologyError):
            raise
        raise TopologyError(
            f"incomplete {kind} topology description: {exc!r}",
            value=d,
            valid="a dict produced by Topology.to_dict()",
        ) from None
