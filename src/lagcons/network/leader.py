"""Leaders: vertices of the network that send a prescribed motion and never listen.

A network of n robots and L leaders has n + L vertices, the leaders last: leader l is
vertex n + l of every graph. An edge (i, n + l), weight w_{i,n+l} > 0, means robot i
receives from leader l; a leader's row has no edge (it listens to nobody). A leader
sends what the law's signal makes of its motion (the law's ``leader_signal``: for the
paper's law xi_0 = q_0' + alpha q_0), over the same graphs and with the same delays
as the robots' signals, so every law sees a leader as one more neighbour:

    e_i = sum_j w_ij [y_i - y_j(t - T_ij)] + sum_l w_{i,n+l} [y_i - y_{0,l}(t - T_{i,n+l})].

The tracking objective needs every robot to hear a leader, directly or through
others: in the union of the graphs every robot has a directed path to a leader
(:func:`check_leaders`, which :func:`lagcons.simulate` runs); jointly over intervals,
as in Theorem 1, :func:`lagcons.check_joint_connectivity` with ``leaders=L``.

This release runs one leader (L = 1); the layout (leader vertices last, a tuple of
leaders everywhere) is that of several leaders (containment), which may come later.

:func:`with_leader` adds the leader's vertex to a graph or a topology: it appends
vertex n and the edges (i, n) of the robots that receive from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._validation import is_integer, plural, positive_number
from ..errors import InvalidArgumentError, TopologyError
from ..motions import Motion
from .graph import Digraph, union
from .topology import FixedTopology, Topology, topology_from_dict

__all__ = ["Leader", "with_leader", "check_leaders", "leader_tuple", "MAX_LEADERS"]

#: Leaders a run can have in this release (containment, several leaders, is not built).
MAX_LEADERS = 1


class Leader:
    """A leader vertex: a prescribed :class:`~lagcons.motions.Motion` q_0(t) (with q_0'
    and q_0''), in the coordinates the law agrees on (joint positions [rad] for a
    joint-space law, a position in the world [m] for a task-space law).

    Parameters
    ----------
    motion:
        Any :class:`~lagcons.motions.Motion` (``Hold``, ``ConstantVelocity``, ``Sine``,
        ``SmoothStep``, ``Circle``, ``Spline``, ``FunctionMotion``).
    name:
        For records and displays.
    """

    def __init__(self, motion: Motion, *, name: str = "leader") -> None:
        if not isinstance(motion, Motion):
            raise InvalidArgumentError(
                f"motion is a {type(motion).__name__}, not a lagcons.motions.Motion",
                value=type(motion).__name__,
                valid="Hold, ConstantVelocity, Sine, SmoothStep, Circle, Spline or "
                "FunctionMotion (lagcons.motions)",
            )
        if not isinstance(name, str) or not name:
            raise InvalidArgumentError(f"name = {name!r}", value=name, valid="a non-empty string")
        self.motion = motion
        self.name = name

    @property
    def dim(self) -> int:
        """d, the number of coordinates of the motion."""
        return self.motion.dim

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_0, q_0', q_0'') at time t [s]."""
        return self.motion.at(t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able settings: the name and the motion's."""
        return {"name": self.name, "motion": self.motion.to_dict()}

    def describe(self) -> str:
        """One line: the name and the motion."""
        return f"{self.name}: {self.motion.describe()}"

    def __repr__(self) -> str:
        return f"Leader({self.motion!r}, name={self.name!r})"


def leader_tuple(leader: Leader | Sequence[Leader] | None) -> tuple[Leader, ...]:
    """``leader`` (one, a sequence, or None) as a tuple, checked: at most
    :data:`MAX_LEADERS`, each a :class:`Leader`."""
    if leader is None:
        return ()
    leaders = (leader,) if isinstance(leader, Leader) else tuple(leader)
    for k, item in enumerate(leaders):
        if not isinstance(item, Leader):
            raise InvalidArgumentError(
                f"leader[{k}] is a {type(item).__name__}, not a lagcons.Leader",
                value=type(item).__name__,
                valid="lagcons.Leader(motion)",
            )
    if len(leaders) > MAX_LEADERS:
        raise InvalidArgumentError(
            f"{plural(len(leaders), 'leader')} given; this release runs one (several "
            "leaders, containment, is not built yet)",
            value=len(leaders),
            valid=f"at most {MAX_LEADERS} leader",
        )
    return leaders


def _graph_with_leader(g: Digraph, receivers: Sequence[int], weight: float) -> Digraph:
    n = g.n
    w = np.zeros((n + 1, n + 1))
    w[:n, :n] = g.adjacency
    w[list(receivers), n] = weight
    return Digraph(w)


def with_leader(
    topology: Topology | Digraph,
    receivers: Sequence[int],
    *,
    weight: float = 1.0,
    graphs: Sequence[int] | None = None,
) -> Any:
    """The same network with one leader appended as vertex n (a Digraph for a Digraph,
    a topology of the same kind and schedule for a topology).

    Parameters
    ----------
    topology:
        The robots' graph or topology (n vertices).
    receivers:
        The robots (0-based) that receive from the leader.
    weight:
        w_{i,n} > 0 of those edges (dimensionless).
    graphs:
        The graph indices (of the topology) that carry the leader's edges; default
        every graph.
    """
    n = topology.n
    recv = list(receivers)
    if not recv or any(not is_integer(i, 0) or i >= n for i in recv) or len(set(recv)) < len(recv):
        raise TopologyError(
            f"receivers = {recv!r}: the robots that receive from the leader are distinct "
            f"indices 0..{n - 1}",
            value=recv,
            valid=f"distinct robots 0..{n - 1}, at least one",
        )
    w = positive_number(weight, "weight", error=TopologyError)
    if isinstance(topology, Digraph):
        return _graph_with_leader(topology, recv, w)
    if not isinstance(topology, Topology):
        raise TopologyError(
            f"topology is a {type(topology).__name__}, not a Digraph or a lagcons Topology",
            value=type(topology).__name__,
            valid="a Digraph or a topology",
        )
    count = len(topology.graphs)
    chosen = list(range(count)) if graphs is None else list(graphs)
    if not chosen or any(not is_integer(k, 0) or k >= count for k in chosen):
        raise TopologyError(
            f"graphs = {graphs!r}: graph indices of the topology are 0..{count - 1}",
            value=graphs,
            valid=f"indices 0..{count - 1}",
        )
    described = topology.to_dict()
    new = []
    for k, g in enumerate(topology.graphs):
        if k in chosen:
            new.append(_graph_with_leader(g, recv, w))
        else:
            new.append(_graph_with_leader(g, [], w))
    if isinstance(topology, FixedTopology):
        return FixedTopology(new[0])
    described["graphs"] = [g.to_dict() for g in new]
    return topology_from_dict(described)


def check_leaders(topology: Topology, n_robots: int, leaders: Sequence[Leader]) -> None:
    """Refuse a network that cannot carry the leaders: it must have n + L vertices, no
    leader may listen (an edge out of a leader's row), and in the union of the graphs
    every robot must have a directed path to a leader. One line each, naming the value.
    """
    n_leaders = len(leaders)
    if not n_leaders:
        return
    total = n_robots + n_leaders
    if topology.n != total:
        raise TopologyError(
            f"the topology has {plural(topology.n, 'vertex', 'vertices')} but the fleet has "
            f"{plural(n_robots, 'robot')} and {plural(n_leaders, 'leader')}: it needs "
            f"{total}, the leader last (vertex {n_robots}; lagcons.with_leader adds it)",
            value=topology.n,
            valid=total,
        )
    for k, g in enumerate(topology.graphs):
        rows, cols, _ = g.edge_arrays()
        listening = rows >= n_robots
        if listening.any():
            e = int(np.flatnonzero(listening)[0])
            raise TopologyError(
                f"graph {k} has the edge ({int(rows[e])}, {int(cols[e])}): leader vertex "
                f"{int(rows[e])} would listen to vertex {int(cols[e])}, and a leader never listens",
                value=(int(rows[e]), int(cols[e])),
                valid=f"edges (i, j) with i < {n_robots} (robots) only",
            )
    rows, cols, _ = union(topology.graphs).edge_arrays()
    reach = _reaches_leader(total, n_robots, rows, cols)
    lost = [i for i in range(n_robots) if not reach[i]]
    if lost:
        raise TopologyError(
            f"robot{'s' if len(lost) > 1 else ''} {', '.join(map(str, lost))} never hear"
            f"{'' if len(lost) > 1 else 's'} the leader, even in the union of the graphs (no "
            "directed path to the leader vertex): give them, or a robot they listen to, an "
            f"edge (i, {n_robots})",
            value=lost,
            valid="every robot with a directed path to a leader",
        )


def _reaches_leader(total: int, n_robots: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Whether each vertex has a directed path (receiver -> sender) to a leader vertex."""
    reach = np.zeros(total, dtype=bool)
    reach[n_robots:] = True
    changed = True
    while changed:
        new = reach.copy()
        np.logical_or.at(new, rows, reach[cols])
        changed = bool((new != reach).any())
        reach = new
    return reach
