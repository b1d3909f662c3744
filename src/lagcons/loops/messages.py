"""What crosses a sampled network during a run: the events, the messages in flight, the
values each receiver holds (:mod:`lagcons.network.communication` says what they mean).

:func:`build_events` merges a run's :class:`~lagcons.network.communication.MessagePlan`
and the samples of a sampled-data controller into one sorted list of events: at equal
times, messages are sent first (a zero-delay message then arrives at once), then
delivered, then the controller samples. :class:`Messages` keeps the values: a message
captures its sender's signal when it is sent; on arrival it replaces the value its edge
holds unless it is lost or older than what is held; e_i = sum_j w_ij(t) [y_i - held_ij].
The compiled kernel keeps the same state in C++ (``src/kernel/messages.hpp``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..network.communication import MessagePlan
    from ..network.graph import Digraph

__all__ = ["SEND", "ARRIVE", "SAMPLE", "Events", "build_events", "Messages"]

SEND, ARRIVE, SAMPLE = 0, 1, 2


@dataclass(frozen=True)
class Events:
    """A run's events, sorted by (time, kind, payload): ``kind`` SEND / ARRIVE (payload:
    the message) or SAMPLE (payload -1)."""

    times: np.ndarray
    kinds: np.ndarray
    payload: np.ndarray

    def __len__(self) -> int:
        return int(self.times.shape[0])


def build_events(
    plan: MessagePlan | None, control_period: float | None, t_final: float
) -> Events | None:
    """The sorted events of a run up to (not including) t_final; None when there are none."""
    times, kinds, payload = [], [], []
    if plan is not None and len(plan):
        m = np.arange(len(plan), dtype=np.int64)
        times += [plan.send, plan.arrive]
        kinds += [np.full(m.size, SEND, np.int64), np.full(m.size, ARRIVE, np.int64)]
        payload += [m, m]
    if control_period is not None:
        samples = control_period * np.arange(int(np.ceil(t_final / control_period)) + 1)
        samples = samples[samples < t_final]
        times.append(samples)
        kinds.append(np.full(samples.size, SAMPLE, np.int64))
        payload.append(np.full(samples.size, -1, np.int64))
    if not times:
        return None
    t = np.concatenate(times)
    k = np.concatenate(kinds)
    p = np.concatenate(payload)
    keep = t < t_final
    t, k, p = t[keep], k[keep], p[keep]
    order = np.lexsort((p, k, t))
    return Events(t[order], k[order], p[order])


class Messages:
    """The messages of a run and the value each edge of the union graph holds (numpy)."""

    def __init__(self, plan: MessagePlan, n: int, k: int, graphs: Sequence[Digraph]) -> None:
        from scipy.sparse import csr_matrix

        self.plan = plan
        self.n, self.k = n, k
        E = plan.edges.shape[0]
        self.values = np.zeros((len(plan), k))
        self.held = np.zeros((E, k))
        self.held_send = np.full(E, -np.inf)
        index = {(int(i), int(j)): e for e, (i, j) in enumerate(plan.edges)}
        self._graphs = []
        for g in graphs:
            rows, cols, w = (np.asarray(a) for a in g.edge_arrays())
            deg = np.zeros(n)
            np.add.at(deg, rows, np.asarray(w, float))
            e = np.array([index[(int(i), int(j))] for i, j in zip(rows, cols)], dtype=np.int64)
            S = csr_matrix((np.asarray(w, float), (rows, e)), shape=(n, max(E, 1)))
            self._graphs.append((deg[:, None], S, rows.size > 0))
        self.e = np.zeros((n, k))

    def start(self, y0: np.ndarray) -> None:
        """Every receiver holds its neighbour's y(0) (n, k) before a message arrives."""
        if self.plan.edges.size:
            self.held[...] = y0[self.plan.edges[:, 1]]
        self.held_send[...] = -np.inf

    def send(self, messages: np.ndarray, y: np.ndarray) -> None:
        """Messages ``messages`` leave now, carrying their senders' signals y (n, k)."""
        self.values[messages] = y[self.plan.source[messages]]

    def arrive(self, messages: np.ndarray) -> None:
        """Messages ``messages`` arrive now: each replaces what its edge holds, unless it is
        lost or was sent before the one held."""
        plan = self.plan
        for m in messages.tolist():
            e = plan.edge[m]
            if plan.lost[m] or not plan.send[m] > self.held_send[e]:
                continue
            self.held[e] = self.values[m]
            self.held_send[e] = plan.send[m]

    def disagreement(self, graph: int, y: np.ndarray) -> np.ndarray:
        """e_i = sum_j w_ij [y_i - held_ij] (n, k) with graph ``graph`` active (an internal
        buffer)."""
        deg, S, has_edges = self._graphs[graph]
        np.multiply(deg, y, out=self.e)
        if has_edges:
            self.e -= S @ self.held
        return self.e

    def received(self) -> np.ndarray:
        """(n, D, k): what each robot holds from its in-neighbours of the union graph, in
        the order of :meth:`in_neighbours` (D the largest in-degree; padded with 0)."""
        edges = self.plan.edges
        D = max((int(np.sum(edges[:, 0] == i)) for i in range(self.n)), default=0)
        out = np.zeros((self.n, max(D, 1), self.k))
        slot = np.zeros(self.n, dtype=np.int64)
        for e, (i, _) in enumerate(edges):
            out[i, slot[i]] = self.held[e]
            slot[i] += 1
        return out

    def in_neighbours(self) -> list[list[int]]:
        """For each robot, the senders of the union graph's edges into it, in order."""
        out: list[list[int]] = [[] for _ in range(self.n)]
        for i, j in self.plan.edges.tolist():
            out[i].append(int(j))
        return out
