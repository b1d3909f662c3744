"""The paper's joint-connectivity condition on schedules that pass and fail."""

import numpy as np
import pytest

import lagcons
from lagcons import (
    Digraph,
    FixedTopology,
    RandomSwitching,
    SwitchingTopology,
    check_joint_connectivity,
    union,
)


@pytest.fixture
def graphs():
    """A directed ring 0 -> 1 -> ... -> 5 -> 0 split in three: every interval needs all three."""
    return (
        Digraph.from_edges(6, [(1, 0), (4, 3)]),
        Digraph.from_edges(6, [(2, 1), (5, 4)]),
        Digraph.from_edges(6, [(3, 2), (0, 5)]),
    )


def reference_partition(topology, t_end):
    """Slow reference: grow a union of Digraphs interval by interval, close on a tree."""
    bounds = [0.0, *topology.switch_times(t_end).tolist(), t_end]
    seq = topology.index_sequence(t_end).tolist()
    closed, start, seen = [], 0.0, []
    for k, s in enumerate(seq):
        seen.append(topology.graphs[s])
        if union(seen).has_spanning_tree():
            closed.append((start, bounds[k + 1]))
            start, seen = bounds[k + 1], []
    return closed, (start if seen else None)


def test_cyclic_schedule_passes_with_the_expected_partition(graphs):
    """G1, G2, G3 repeated every second: each interval of the partition spans three switches."""
    top = SwitchingTopology(graphs, np.arange(1.0, 9.0), [0, 1, 2] * 3)
    rep = check_joint_connectivity(top, 9.0)
    assert rep.ok and rep.remainder is None
    np.testing.assert_array_equal(rep.intervals, [[0, 3], [3, 6], [6, 9]])
    assert rep.longest_interval == 3.0 and rep.longest_start == 0.0
    assert rep.dwell_min == rep.dwell_max == 1.0 and rep.switch_count == 8
    assert rep.failed_since is None and rep.failing_groups == ()


def test_schedule_stuck_on_two_graphs_fails_from_the_right_time(graphs):
    """After t = 3 s only G1 and G2 hold: the check fails from 3 s and names the groups."""
    top = SwitchingTopology(graphs, np.arange(1.0, 20.0), [0, 1, 2] + [0, 1] * 8 + [0])
    rep = check_joint_connectivity(top, 20.0)
    assert not rep.ok
    assert rep.failed_since == 3.0 and rep.remainder == (3.0, 20.0)
    # G1 u G2 carries information 0 -> 1 -> 2 and 3 -> 4 -> 5: vertices 0 and 3 hear nobody
    assert rep.failing_groups == ((0,), (3,))
    text = str(rep)
    assert "FAILS" in text and "from t = 3 s" in text and "{0}, {3}" in text
    assert len(text.splitlines()) <= 6


def test_fixed_graph_with_and_without_tree(graphs):
    """A fixed graph passes iff it has a directed spanning tree."""
    assert check_joint_connectivity(FixedTopology(union(graphs)), 5.0).ok
    rep = check_joint_connectivity(FixedTopology(graphs[0]), 5.0)
    assert not rep.ok and rep.failed_since == 0.0 and len(rep.intervals) == 0
    assert rep.failing_groups == graphs[0].closed_groups()
    assert rep.dwell_min is None and "no switch" in str(rep)


def test_short_unfinished_tail_does_not_fail(graphs):
    """A trailing stretch no longer than the longest interval is cut short, not a failure."""
    top = SwitchingTopology(graphs, [1.0, 2.0, 3.0], [0, 1, 2, 0])
    rep = check_joint_connectivity(top, 4.0)
    assert rep.ok and rep.remainder == (3.0, 4.0)
    assert "cut short" in str(rep)


@pytest.mark.parametrize(("period", "t_end", "seed"), [(0.05, 20.0, 0), (0.05, 20.0, 1)])
def test_paper_random_switching_passes_and_matches_the_reference(graphs, period, t_end, seed):
    """20 s of the paper's random switching passes; the partition equals the slow reference."""
    top = RandomSwitching(graphs, period=period, seed=seed)
    rep = check_joint_connectivity(top, t_end)
    closed, rem = reference_partition(top, t_end)
    assert rep.ok
    np.testing.assert_array_equal(rep.intervals, np.array(closed))
    assert (rep.remainder[0] if rep.remainder else None) == rem
    assert rep.dwell_min == pytest.approx(period) and rep.dwell_max == pytest.approx(period)
    lengths = rep.intervals[:, 1] - rep.intervals[:, 0]
    assert rep.longest_interval == lengths.max() and lengths.min() >= 3 * period - 1e-12
    assert not rep.intervals.flags.writeable


def test_paper_graphs_random_switching_passes():
    """The paper graphs under 20 s of random switching pass; intervals need two graphs at least."""
    top = RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    rep = check_joint_connectivity(top, 20.0)
    closed, rem = reference_partition(top, 20.0)
    assert rep.ok
    np.testing.assert_array_equal(rep.intervals, np.array(closed))
    lengths = rep.intervals[:, 1] - rep.intervals[:, 0]
    assert lengths.min() >= 2 * 0.05 - 1e-12


def test_dwell_times_are_reported(graphs):
    """With a random dwell, the reported min and max lie in [T_D, T_0)."""
    rep = check_joint_connectivity(RandomSwitching(graphs, seed=2, dwell=(0.02, 0.1)), 30.0)
    assert 0.02 <= rep.dwell_min < rep.dwell_max < 0.1


def test_large_fleet_ring_split_in_many_graphs():
    """A 300-robot ring split among 30 graphs passes only once all 30 have been seen."""
    n, parts = 300, 30
    edges = [((i + 1) % n, i) for i in range(n)]
    gs = [Digraph.from_edges(n, edges[p::parts]) for p in range(parts)]
    top = SwitchingTopology(gs, np.arange(1, 2 * parts) * 0.01, list(range(parts)) * 2)
    rep = check_joint_connectivity(top, 2 * parts * 0.01)
    assert rep.ok and len(rep.intervals) == 2
    assert rep.longest_interval == pytest.approx(parts * 0.01)


def test_bad_arguments(graphs):
    """A non-topology or a bad horizon gives an InvalidArgumentError."""
    with pytest.raises(lagcons.InvalidArgumentError, match="not a lagcons Topology"):
        check_joint_connectivity(graphs, 1.0)
    with pytest.raises(lagcons.InvalidArgumentError, match="t_end = -1.0"):
        check_joint_connectivity(FixedTopology(graphs[0]), -1.0)
