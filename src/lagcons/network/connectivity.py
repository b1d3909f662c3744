"""The paper's joint-connectivity condition, checked on a finite horizon.

Theorems 1 and 3 need switch instants ``0 = t_0 < t_1 < ...`` and a partition
of time into consecutive, uniformly bounded intervals ``[t_{i_p},
t_{i_{p+1}})`` (``t_{i_1} = t_0``) on each of which the union of the graphs
holding there has a directed spanning tree. :func:`check_joint_connectivity`
builds that partition greedily on ``[0, t_end)``: from the start of each
interval it adds switching intervals until the union has a directed spanning
tree, closes it there and starts the next one. Unions only grow with the
interval, so greedy closing ends the k-th interval no later than any valid
partition does: no partition covers more of ``[0, t_end)`` than this one.

Direction convention (see :mod:`lagcons.network.graph`): edge ``(i, j)`` means robot
``i`` receives from ``j``; a root is reached from every vertex along edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import is_integer, plural, positive_number
from ..errors import InvalidArgumentError
from .graph import closed_groups
from .topology import Topology

__all__ = ["ConnectivityReport", "check_joint_connectivity"]


@dataclass(frozen=True)
class ConnectivityReport:
    """Result of :func:`check_joint_connectivity`. Times in seconds [s].

    Attributes
    ----------
    ok:
        Whether the condition holds on ``[0, t_end)``: at least one interval
        of the partition was closed, and the trailing stretch whose union has
        no spanning tree yet (cut short by the end of the run) is no longer than
        the longest closed interval.
    t_end:
        The horizon checked.
    intervals:
        The closed partition intervals ``[t_{i_p}, t_{i_{p+1}})``, shape ``(P, 2)``
        (start, end), read-only; the union of the graphs on each has a directed
        spanning tree.
    longest_interval:
        Length of the longest closed interval (0.0 when there is none).
    longest_start:
        Start of that interval (None when there is none).
    remainder:
        ``(start, t_end)`` of the trailing stretch whose union has no directed
        spanning tree, or None when the last interval closes at ``t_end``.
    switch_count:
        Number of switch instants in ``(0, t_end)``.
    dwell_min, dwell_max:
        Shortest and longest ``t_{k+1} - t_k`` over the intervals that end at a
        switch (the last one, cut at ``t_end``, is left out); None without switches.
    failed_since:
        When ``ok`` is False: from this time on the graphs seen never join into
        a spanning tree (the start of ``remainder``); None when ``ok``.
    failing_groups:
        When ``ok`` is False: the groups of vertices (0-based) that, in the
        union of the graphs holding since ``failed_since``, listen to nobody
        outside their group. Two or more groups: vertices of different groups
        cannot reach a common root. With leaders, the groups of robots that
        reach no leader. Empty when ``ok``.
    leaders:
        L, the leader vertices (the last L); with leaders the union on each interval
        must have a spanning tree rooted at a leader (every robot reaches one).
    """

    ok: bool
    t_end: float
    intervals: np.ndarray
    longest_interval: float
    longest_start: float | None
    remainder: tuple[float, float] | None
    switch_count: int
    dwell_min: float | None
    dwell_max: float | None
    failed_since: float | None
    failing_groups: tuple[tuple[int, ...], ...]
    topology: str
    leaders: int = 0

    def __str__(self) -> str:
        verdict = "holds" if self.ok else "FAILS"
        lines = [f"joint connectivity on [0, {self.t_end:g}) s: {verdict} ({self.topology})"]
        if self.dwell_min is not None:
            lines.append(
                f"  {plural(self.switch_count, 'switch', 'switches')}, dwell times "
                f"{self.dwell_min:.4g} to {self.dwell_max:.4g} s"
            )
        else:
            lines.append("  no switch")
        p = len(self.intervals)
        tree = "a directed spanning tree" + (" rooted at the leader" if self.leaders else "")
        if p:
            lines.append(
                f"  {p} interval{'s' if p > 1 else ''} whose union has {tree};"
                f" longest {self.longest_interval:.4g} s (from t = {self.longest_start:.6g} s)"
            )
        if self.remainder is not None:
            start, end = self.remainder
            if self.ok:
                lines.append(
                    f"  last {end - start:.4g} s [{start:.6g}, {end:g}) not joined yet"
                    " (cut short by the end of the run)"
                )
            else:
                groups = ", ".join("{" + ", ".join(map(str, g)) + "}" for g in self.failing_groups)
                lines.append(
                    f"  from t = {start:.6g} s to {end:g} s the union of the graphs has no {tree}:"
                )
                lines.append(
                    f"  the groups {groups} listen to nobody outside themselves,"
                    + (
                        " so they never hear the leader"
                        if self.leaders
                        else " so they have no common root"
                    )
                )
        return "\n".join(lines)


def check_joint_connectivity(
    topology: Topology, t_end: float, *, leaders: int = 0
) -> ConnectivityReport:
    """Check the paper's joint-connectivity condition of ``topology`` on ``[0, t_end)``.

    Parameters
    ----------
    topology:
        Any :class:`~lagcons.network.topology.Topology`.
    t_end:
        Horizon [s], finite and > 0.
    leaders:
        L >= 0, how many of the last vertices are leaders (:mod:`lagcons.network.leader`):
        each interval's union must then have a spanning tree rooted at a leader, i.e.
        every robot has a directed path to a leader (its closed groups are leaders only).

    Returns
    -------
    ConnectivityReport
        ``str(report)`` is a few lines for printing before a run.

    Raises
    ------
    TopologyError
        When ``[0, t_end)`` holds more switch instants than
        :data:`lagcons.network.topology.MAX_SWITCHES` (with the count and a horizon that fits).

    Notes
    -----
    Unions are computed once per distinct set of graph indices, so the cost is
    one pass over the switching intervals (60,000 intervals take tens of ms).
    """
    if not isinstance(topology, Topology):
        raise InvalidArgumentError(
            f"topology is a {type(topology).__name__}, not a lagcons Topology",
            value=type(topology).__name__,
            valid="FixedTopology, SwitchingTopology or RandomSwitching",
        )
    t_end = positive_number(t_end, "t_end", unit="s")
    if not is_integer(leaders, 0) or leaders >= topology.n:
        raise InvalidArgumentError(
            f"leaders = {leaders!r} for a topology of {topology.n} vertices",
            value=leaders,
            valid=f"an integer 0..{topology.n - 1}",
        )
    first_leader = topology.n - int(leaders)
    times = topology.switch_times(t_end)
    seq = topology.index_sequence(t_end).tolist()
    bounds = np.concatenate(([0.0], times, [t_end]))
    graphs = topology.graphs
    n = topology.n
    edges = [g.edge_arrays()[:2] for g in graphs]
    cache: dict[int, list[np.ndarray]] = {}

    def joined(groups: list[np.ndarray]) -> bool:
        if not leaders:
            return len(groups) == 1
        return all(g.size == 1 and g[0] >= first_leader for g in groups)

    def groups_of(mask: int) -> list[np.ndarray]:
        if mask not in cache:
            members = [k for k in range(len(graphs)) if mask >> k & 1]
            rows = np.concatenate([edges[k][0] for k in members])
            cols = np.concatenate([edges[k][1] for k in members])
            cache[mask] = closed_groups(n, rows, cols)
        return cache[mask]

    closes: list[int] = []  # index of the switching interval that closes each partition interval
    mask = 0
    for k, s in enumerate(seq):
        mask |= 1 << s
        if joined(groups_of(mask)):
            closes.append(k)
            mask = 0
    ends_at = np.asarray(closes, dtype=np.int64) + 1
    starts_at = np.concatenate(([0], ends_at))[:-1].astype(np.int64)
    intervals = np.stack((bounds[starts_at], bounds[ends_at]), axis=1).reshape(-1, 2)
    intervals.setflags(write=False)
    lengths = intervals[:, 1] - intervals[:, 0]
    longest = int(np.argmax(lengths)) if closes else None
    longest_len = float(lengths[longest]) if longest is not None else 0.0
    rem_start = float(bounds[ends_at[-1]]) if closes else 0.0
    remainder = None if mask == 0 else (rem_start, t_end)
    ok = bool(closes) and (remainder is None or t_end - rem_start <= longest_len)
    dwell = np.diff(bounds[:-1]) if times.size else None
    return ConnectivityReport(
        ok=ok,
        t_end=t_end,
        intervals=intervals,
        longest_interval=longest_len,
        longest_start=float(intervals[longest, 0]) if longest is not None else None,
        remainder=remainder,
        switch_count=int(times.size),
        dwell_min=float(dwell.min()) if dwell is not None else None,
        dwell_max=float(dwell.max()) if dwell is not None else None,
        failed_since=None if ok else rem_start,
        failing_groups=()
        if ok
        else tuple(tuple(g.tolist()) for g in groups_of(mask) if g.max() < first_leader),
        topology=topology.describe(),
        leaders=int(leaders),
    )
