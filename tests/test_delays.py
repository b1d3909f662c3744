"""Delay validation: scalars on the edges, matrices checked, None means no delay."""

import numpy as np
import pytest

import lagcons
from lagcons import max_delay, validate_delays


def test_scalar_goes_on_every_edge_of_some_graph(paper_topology):
    """A scalar T becomes T_ij on the edges of the union and 0 elsewhere."""
    t = validate_delays(1.0, paper_topology)
    assert t.shape == (6, 6) and t.dtype == np.float64 and not t.flags.writeable
    edges = lagcons.union(paper_topology.graphs).adjacency > 0
    np.testing.assert_array_equal(t, np.where(edges, 1.0, 0.0))
    assert max_delay(1.0, paper_topology) == 1.0


def test_scalar_with_only_n_fills_the_off_diagonal():
    """With only n given, a scalar is put on every off-diagonal entry."""
    t = validate_delays(0.2, 3)
    np.testing.assert_array_equal(t, 0.2 * (1 - np.eye(3)))


def test_none_means_no_delay(paper_topology):
    """None gives the zero matrix and a max delay of 0."""
    assert not validate_delays(None, paper_topology).any()
    assert max_delay(None, paper_topology) == 0.0


def test_matrix_is_kept_and_max_is_over_edges(paper_topology):
    """A matrix is returned as a read-only copy; max_delay looks only at edges."""
    m = np.zeros((6, 6))
    m[1, 0] = 0.3  # an edge of G1
    m[0, 1] = 5.0  # not an edge of any graph: never used
    t = validate_delays(m, paper_topology)
    np.testing.assert_array_equal(t, m)
    m[1, 0] = 9.0
    assert t[1, 0] == 0.3
    assert max_delay(t, paper_topology) == 0.3


@pytest.mark.parametrize(
    ("delays", "match"),
    [
        (-1.0, r"T = -1.0 s"),
        (np.nan, r"T = nan s"),
        (np.zeros((5, 5)), r"shape \(5, 5\); expected \(6, 6\)"),
        (np.diag([0, 0, 0, -0.1, 0, 0]), r"T\[3, 3\] = -0.1"),
        (np.where(np.eye(6, k=1) > 0, np.inf, 0.0), r"T\[0, 1\] = inf"),
        ("soon", "not a number"),
    ],
)
def test_bad_delays_raise_delay_error(paper_topology, delays, match):
    """Negative, non-finite or wrongly shaped delays give a DelayError naming the entry."""
    with pytest.raises(lagcons.DelayError, match=match):
        validate_delays(delays, paper_topology)


def test_bad_size_argument_raises():
    """topology_or_n must be a Topology, a Digraph or a positive int."""
    with pytest.raises(lagcons.DelayError, match="topology_or_n = 0"):
        validate_delays(1.0, 0)


def test_digraph_is_accepted():
    """A single Digraph gives the edge pattern of that graph."""
    g = lagcons.Digraph.from_edges(3, [(2, 0)])
    np.testing.assert_array_equal(validate_delays(0.5, g).nonzero(), ([2], [0]))
