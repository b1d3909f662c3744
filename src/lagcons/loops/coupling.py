"""The network's coupling: every robot's disagreement e_i = sum_j w_ij(t) [y_i(t) - y_j(t - T_ij)].

Only the signal y crosses the network, with its delays; w_ij(t) is the active graph's
weight (zero off its edges). :class:`Coupling` evaluates e for the whole fleet:

* the distinct positive delays d_1 < d_2 < ... on the edges of any graph (at most
  :attr:`Coupling.MAX_DELAY_GROUPS`) each get one delayed copy of y, interpolated once
  from the history (RK4's two midpoint stages share a time, and so do a step's last
  stage and the next step's first, so a copy is reused); then e is one product of the
  graph's stacked Laplacian [D - A_0, -A_1, ...] with [y; y(t - d_1); ...] (A_k: the
  edges of delay d_k; dense up to 48 robots, sparse beyond);
* with more distinct delays, each edge's y_j(t - T_ij) is interpolated (per-edge mode);
* with delays that vary in time (``varying``: :class:`~lagcons.network.delay_models.EdgeDelays`
  with a model per edge), every edge's T_ij(t) is evaluated at each stage (all edges in
  one vectorized call, :class:`~lagcons.network.delay_models.DelayTable`) and its
  y_j(t - T_ij(t)) interpolated, per edge.

The compiled kernel builds the same sums (``src/kernel/coupling.hpp``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..network.delay_models import DelayTable, EdgeDelays
    from ..network.graph import Digraph
    from .history import SignalHistory

__all__ = ["Coupling", "delayed_sources"]


def delayed_sources(
    graphs: Sequence[Digraph], delays: np.ndarray | None
) -> list[tuple[float, int]]:
    """The distinct (T, j) with T > 0 on the edges of any graph, sorted: the delayed
    signals y_j(t - T) a run reads."""
    pairs: set[tuple[float, int]] = set()
    if delays is None:
        return []
    for g in graphs:
        rows, cols, _ = g.edge_arrays()
        for d, j in zip(delays[rows, cols].tolist(), cols.tolist()):
            if d > 0:
                pairs.add((float(d), int(j)))
    return sorted(pairs)


class Coupling:
    """e = sum_j w_ij [y_i - y_j(t - T_ij)] for n robots and signals of size k.

    Parameters
    ----------
    n, k:
        Robots and the signal size.
    graphs:
        The possible graphs, indexed as in the topology.
    delays:
        (n, n) delays T_ij [s] or None; with delays, :attr:`history` must be set and
        hold y up to the current step start before :meth:`disagreement` is called.
    """

    #: With more distinct delay values than this, delayed y is interpolated per edge.
    MAX_DELAY_GROUPS = 8

    def __init__(
        self,
        n: int,
        k: int,
        graphs: Sequence[Digraph],
        delays: np.ndarray | None,
        varying: EdgeDelays | None = None,
        t_final: float = 0.0,
    ) -> None:
        self.n, self.k = n, k
        self.delays = delays
        self.table: DelayTable | None = None
        if varying is not None:
            from ..network.delay_models import DelayTable

            # edges whose delay can be positive read the table; the others are undelayed
            self._varying_edges = sorted(e for e, m in varying.models.items() if m.upper > 0)
            self._edge_slot = {e: s for s, e in enumerate(self._varying_edges)}
            self.table = DelayTable([varying.models[e] for e in self._varying_edges], t_final)
        distinct = sorted({d for d, _ in delayed_sources(graphs, delays)})
        self.per_edge = varying is not None or len(distinct) > self.MAX_DELAY_GROUPS
        self.delay_values = [] if self.per_edge else distinct
        n_delayed = len(self.delay_values)
        self.history: SignalHistory | None = None
        #: [y; y(t - d_1); ...] as rows of (1 + n_delayed) n k values
        self.stack = np.zeros(((1 + n_delayed) * n, k))
        self.y = self.stack[:n]
        self._delayed_rows = [
            self.stack[(1 + p) * n : (2 + p) * n].reshape(-1) for p in range(n_delayed)
        ]
        self._delayed_at: tuple[int, float] | None = None
        self.e = np.zeros((n, k))
        self._graphs = [self._prepare(g) for g in graphs]

    def _prepare(self, graph: Digraph) -> dict[str, Any]:
        n = self.n
        rows, cols, w = (np.asarray(a) for a in graph.edge_arrays())
        w = np.asarray(w, dtype=float)
        deg = np.zeros(n)
        np.add.at(deg, rows, w)
        edge_delay = (
            np.zeros(rows.shape[0])
            if self.delays is None
            else np.asarray(self.delays[rows, cols], dtype=float)
        )
        prep: dict[str, Any] = {"deg": deg[:, None], "has_edges": rows.size > 0}
        if self.per_edge:
            from scipy.sparse import csr_matrix

            e = rows.shape[0]
            prep["cols"] = cols
            prep["edge_delay"] = edge_delay
            prep["delayed"] = edge_delay > 0
            if self.table is not None:  # T_ij(t) from the table: which slot each edge reads
                slots = [self._edge_slot.get((int(i), int(j)), -1) for i, j in zip(rows, cols)]
                prep["slot"] = np.array(slots, dtype=np.intp)
                prep["delayed"] = prep["slot"] >= 0
                prep["slot_delayed"] = prep["slot"][prep["delayed"]]
            prep["sum_edges"] = csr_matrix((w, (rows, np.arange(e))), shape=(n, max(e, 1)))
            return prep
        lookup = {d: p + 1 for p, d in enumerate(self.delay_values)}
        block = np.array([lookup.get(float(d), 0) for d in edge_delay], dtype=np.intp)
        # e = [D - A_0, -A_1, ...] @ [y; y(t - d_1); ...]
        lap_rows = np.concatenate([np.arange(n), rows])
        lap_cols = np.concatenate([np.arange(n), block * n + cols])
        values = np.concatenate([deg, -w])
        shape = (n, (1 + len(self.delay_values)) * n)
        if n <= 48:
            lap = np.zeros(shape)
            np.add.at(lap, (lap_rows, lap_cols), values)
            prep["dense"] = True
        else:
            from scipy.sparse import csr_matrix

            lap = csr_matrix((values, (lap_rows, lap_cols)), shape=shape)
            lap.sum_duplicates()
            prep["dense"] = False
        prep["matrix"] = lap
        return prep

    def disagreement(self, t: float, graph: int, y: np.ndarray) -> np.ndarray:
        """e (n, k) at time t [s] with graph ``graph`` active and signals y (n, k) now
        (a view of an internal buffer, overwritten by the next call)."""
        g = self._graphs[graph]
        np.copyto(self.y, y)
        hist = self.history
        if self.per_edge:
            cols = g["cols"]
            src = self.y[cols]
            delayed = g["delayed"]
            if delayed.any():
                assert hist is not None
                if self.table is not None:
                    when = t - self.table.at(t)[g["slot_delayed"]]
                else:
                    when = t - g["edge_delay"][delayed]
                src[delayed] = hist.at_edges(when, cols[delayed])
            np.multiply(g["deg"], self.y, out=self.e)
            if g["has_edges"]:
                self.e -= g["sum_edges"] @ src
            return self.e
        if self.delay_values:
            assert hist is not None
            # a recorded y never changes: rows already interpolated at this time are kept
            key = (hist.generation, t)
            if key != self._delayed_at:
                for d, row in zip(self.delay_values, self._delayed_rows):
                    hist.interpolate_into(t - d, row)
                self._delayed_at = key
        if g["dense"]:
            np.dot(g["matrix"], self.stack, out=self.e)
        else:
            self.e[...] = g["matrix"] @ self.stack
        return self.e
