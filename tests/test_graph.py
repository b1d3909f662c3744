"""Digraph, union and the paper's graphs (direction convention: i receives from j)."""

import numpy as np
import pytest

import lagcons
from lagcons import Digraph, union


def random_graph(rng, n, p, tree):
    """A random weighted digraph; with ``tree`` it contains a directed spanning tree."""
    w = (rng.random((n, n)) < p) * rng.uniform(0.2, 3.0, (n, n))
    np.fill_diagonal(w, 0.0)
    if tree:
        order = rng.permutation(n)
        for pos in range(1, n):  # every vertex listens to an earlier one: path to order[0]
            w[order[pos], order[rng.integers(pos)]] = rng.uniform(0.2, 3.0)
    return Digraph(w)


def reference_roots(g):
    """Slow reference: k is a root iff every vertex reaches k along edges i -> j."""
    reach = (g.adjacency > 0) | np.eye(g.n, dtype=bool)
    for _ in range(g.n):
        reach = reach | ((reach.astype(int) @ reach.astype(int)) > 0)
    return tuple(k for k in range(g.n) if reach[:, k].all())


def test_star_whose_leaves_listen_to_the_centre_has_a_tree():
    """Leaves receiving from the centre: the centre is the only root."""
    g = Digraph.from_edges(5, [(1, 0), (2, 0), (3, 0), (4, 0)])
    assert g.has_spanning_tree() and g.roots() == (0,)


def test_a_listener_nobody_listens_to_has_no_tree():
    """A vertex that receives from all others, to which nobody listens: no spanning tree."""
    g = Digraph.from_edges(4, [(0, 1), (0, 2), (0, 3)])
    assert not g.has_spanning_tree() and g.roots() == ()
    assert g.closed_groups() == ((1,), (2,), (3,))
    # with two vertices the single other vertex is reached by the listener: a root
    assert Digraph.from_edges(2, [(0, 1)]).roots() == (1,)


def test_roots_match_the_slow_reference():
    """roots() equals a transitive-closure reference on random sparse graphs."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        g = random_graph(rng, int(rng.integers(1, 9)), 0.2, tree=False)
        assert g.roots() == reference_roots(g)
        assert g.has_spanning_tree() == bool(g.roots())


def test_spanning_tree_iff_laplacian_rank_is_n_minus_1():
    """A spanning tree exists exactly when the zero eigenvalue of L is simple."""
    rng = np.random.default_rng(2)
    for _ in range(100):
        g = random_graph(rng, 7, 0.15, tree=False)
        assert g.has_spanning_tree() == (np.linalg.matrix_rank(g.laplacian) == g.n - 1)


@pytest.mark.parametrize("seed", range(20))
def test_lemma_1_on_random_graphs_with_a_spanning_tree(seed):
    """Lemma 1: simple zero eigenvalue, others Re > 0, L 1 = 0, gamma >= 0, sum 1, gamma^T L = 0."""
    rng = np.random.default_rng(seed)
    g = random_graph(rng, int(rng.integers(2, 12)), 0.1, tree=True)
    lap = g.laplacian
    eig = np.linalg.eigvals(lap)
    eig = eig[np.argsort(np.abs(eig))]
    assert abs(eig[0]) < 1e-9
    assert np.all(eig[1:].real > 1e-9)
    np.testing.assert_allclose(lap @ np.ones(g.n), 0.0, atol=1e-12)
    gamma = g.left_eigenvector()
    assert np.all(gamma >= 0) and gamma.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(gamma @ lap, 0.0, atol=1e-10)
    assert tuple(np.flatnonzero(gamma > 1e-12)) == g.roots()


def test_left_eigenvector_without_tree_raises():
    """gamma is not unique without a spanning tree: ConnectivityError names the groups."""
    g = Digraph.from_edges(3, [(0, 1)])
    with pytest.raises(lagcons.ConnectivityError, match="closed groups") as info:
        g.left_eigenvector()
    assert info.value.value == ((1,), (2,))


def test_laplacian_follows_the_paper():
    """l_ii = sum_k w_ik and l_ij = -w_ij."""
    g = Digraph([[0, 2.0, 0], [0.5, 0, 1.5], [0, 0, 0]])
    np.testing.assert_array_equal(g.laplacian, [[2, -2, 0], [-0.5, 2, -1.5], [0, 0, 0]])


def test_edges_neighbors_and_edge_arrays_agree():
    """edges, neighbors(i) and edge_arrays() describe the same edge set (i receives from j)."""
    g = Digraph.from_edges(4, [(2, 0), (0, 3), (2, 1)], weights=[1.0, 2.0, 3.0])
    assert g.edges == ((0, 3), (2, 0), (2, 1))
    assert g.neighbors(2) == (0, 1) and g.neighbors(1) == ()
    rows, cols, w = g.edge_arrays()
    assert rows.dtype == np.int64 and cols.dtype == np.int64 and w.dtype == np.float64
    assert list(zip(rows, cols, w, strict=True)) == [(0, 3, 2.0), (2, 0, 1.0), (2, 1, 3.0)]
    assert g.edge_arrays()[0] is rows  # cached


def test_arrays_are_read_only_and_graph_immutable():
    """adjacency, laplacian, edge arrays and gamma cannot be written; attributes cannot be set."""
    g = Digraph.from_edges(3, [(1, 0), (2, 1)])
    for a in (g.adjacency, g.laplacian, *g.edge_arrays(), g.left_eigenvector()):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    with pytest.raises(AttributeError, match="immutable"):
        g._w = np.zeros((3, 3))


def test_constructor_copies_its_input():
    """Changing the caller's matrix afterwards does not change the graph."""
    w = np.array([[0.0, 1.0], [0.0, 0.0]])
    g = Digraph(w)
    w[1, 0] = 5.0
    assert g.edges == ((0, 1),)


@pytest.mark.parametrize(
    ("adjacency", "match"),
    [
        (np.zeros((2, 3)), r"shape \(2, 3\)"),
        (np.zeros((0, 0)), r"shape \(0, 0\)"),
        (np.zeros(3), r"shape \(3,\)"),
        ([[0, np.nan], [0, 0]], r"adjacency\[0, 1\] = nan is not finite"),
        ([[0, 0], [np.inf, 0]], r"adjacency\[1, 0\] = inf"),
        ([[0, -1.0], [0, 0]], r"adjacency\[0, 1\] = -1.0 is negative"),
        ([[0, 1], [0, 2.0]], r"adjacency\[1, 1\].*self-loop"),
        ([["a", 0], [0, 0]], "cannot be read"),
    ],
)
def test_bad_adjacency_raises_graph_error(adjacency, match):
    """Each bad adjacency gives a GraphError naming the offending entry or shape."""
    with pytest.raises(lagcons.GraphError, match=match):
        Digraph(adjacency)


@pytest.mark.parametrize(
    ("n", "edges", "weights", "match"),
    [
        (0, [], 1.0, "n = 0"),
        (3, [(0, 3)], 1.0, r"outside 0..2"),
        (3, [(1, 1)], 1.0, "self-loop"),
        (3, [(0, 1), (0, 1)], 1.0, "twice"),
        (3, [(0, 1)], 0.0, "weight 0.0"),
        (3, [(0, 1)], [1.0, 2.0], "2 weights given for 1 edge"),
        (3, [(0, 1.5)], 1.0, "not a pair of vertex indices"),
    ],
)
def test_bad_edge_list_raises_graph_error(n, edges, weights, match):
    """Bad edge lists give a GraphError naming the edge."""
    with pytest.raises(lagcons.GraphError, match=match):
        Digraph.from_edges(n, edges, weights)


def test_neighbors_rejects_unknown_vertex():
    """neighbors(i) with i out of range names the valid range."""
    with pytest.raises(lagcons.GraphError, match=r"vertex 5 is not one of 0..2"):
        Digraph.from_edges(3, [(0, 1)]).neighbors(5)


def test_union_is_the_union_of_edge_sets():
    """The union has exactly the edges of its members, the largest weight, and is idempotent."""
    a = Digraph.from_edges(3, [(0, 1), (1, 2)], weights=[1.0, 2.0])
    b = Digraph.from_edges(3, [(0, 1), (2, 0)], weights=[3.0, 1.0])
    u = union([a, b])
    assert set(u.edges) == set(a.edges) | set(b.edges)
    assert u.adjacency[0, 1] == 3.0
    assert union([a, a]) == a and union([a]) is a


def test_union_rejects_bad_lists():
    """An empty list, a non-graph or mixed sizes give a GraphError."""
    with pytest.raises(lagcons.GraphError, match="empty"):
        union([])
    with pytest.raises(lagcons.GraphError, match=r"graphs\[1\] is a list"):
        union([Digraph.from_edges(2, []), [[0, 1], [0, 0]]])
    with pytest.raises(lagcons.GraphError, match=r"graphs\[1\] has 3 vertices"):
        union([Digraph.from_edges(2, []), Digraph.from_edges(3, [])])


def test_paper_graphs_jointly_connected():
    """No paper graph alone has a spanning tree; their union is strongly connected, unbalanced."""
    gs = lagcons.paper_graphs()
    assert len(gs) == 3 and all(g.n == 6 for g in gs)
    for g in gs:
        assert not g.has_spanning_tree()
        assert len(g.closed_groups()) >= 2
    u = union(gs)
    assert u.roots() == tuple(range(6))
    gamma = u.left_eigenvector()
    assert np.all(gamma > 0) and np.ptp(gamma) > 0.1  # not balanced
    np.testing.assert_allclose(gamma @ u.laplacian, 0, atol=1e-12)


def test_equality_hash_and_dict_round_trip():
    """Equal adjacency means equal graphs with equal hashes; to_dict/from_dict round-trips."""
    g = Digraph.from_edges(4, [(1, 0), (3, 2)], weights=[0.5, 2.0])
    h = Digraph.from_dict(g.to_dict())
    assert h == g and hash(h) == hash(g)
    assert g != Digraph.from_edges(4, [(1, 0)])
    with pytest.raises(lagcons.GraphError, match="not a graph description"):
        Digraph.from_dict({"n": 2})


def test_networkx_round_trip():
    """to_networkx keeps edge direction and weights; from_networkx inverts it."""
    nx = pytest.importorskip("networkx")
    g = Digraph.from_edges(4, [(1, 0), (2, 1), (0, 3)], weights=[1.0, 2.5, 0.5])
    h = g.to_networkx()
    assert isinstance(h, nx.DiGraph) and sorted(h.nodes) == [0, 1, 2, 3]
    assert h.edges[2, 1]["weight"] == 2.5 and not h.has_edge(1, 2)
    assert Digraph.from_networkx(h) == g
    with pytest.raises(lagcons.GraphError, match="node 'a'"):
        Digraph.from_networkx(nx.DiGraph([("a", "b")]))
    with pytest.raises(lagcons.GraphError, match="to_directed"):
        Digraph.from_networkx(nx.Graph([(0, 1)]))


def test_networkx_missing_gives_a_clear_error(monkeypatch):
    """Without networkx the conversion raises ImportError naming the package."""
    import sys

    monkeypatch.setitem(sys.modules, "networkx", None)
    with pytest.raises(ImportError, match="optional package 'networkx'"):
        Digraph.from_edges(2, [(0, 1)]).to_networkx()
