"""Directed weighted interaction graphs (the paper's Section II-A).

Conventions, exactly as in the paper (with 0-based indices):

* vertices are ``0, ..., n-1`` (the paper's robot 1 is vertex 0);
* an edge ``(i, j)`` means robot ``i`` *receives* from robot ``j``:
  ``N_i = {j | (i, j) in E}``;
* weights: ``w_ij > 0`` iff ``j in N_i``, ``w_ii = 0``;
* Laplacian: ``l_ii = sum_k w_ik`` and ``l_ij = -w_ij`` for ``i != j``, so that
  ``L 1 = 0``;
* a graph *has a directed spanning tree* if some vertex ``k0`` (a *root*) is
  such that every other vertex has a directed path to ``k0`` following edges
  ``i -> j`` (from a receiver to the robot it listens to). Information flows
  the other way: from ``k0`` to everyone. This is the opposite of the
  textbooks that draw an edge from sender to receiver.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .._validation import is_integer, plural, real_array
from ..errors import ConnectivityError, GraphError, LagconsError

if TYPE_CHECKING:  # pragma: no cover
    import networkx

__all__ = ["Digraph", "union", "paper_graphs"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def closed_groups(n: int, rows: np.ndarray, cols: np.ndarray) -> list[np.ndarray]:
    """The closed groups of a graph given by its edges ``(rows[e], cols[e])``.

    A closed group is a strongly connected component with no edge ``i -> j``
    leaving it: its members listen to nobody outside the group. Every vertex
    has a path to at least one closed group; the graph has a directed spanning
    tree iff there is exactly one, and then its members are the roots.

    Returns the groups as sorted int64 arrays, ordered by their smallest vertex.
    """
    if rows.size == 0:
        return [np.array([k], dtype=np.int64) for k in range(n)]
    pattern = csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    count, labels = connected_components(pattern, directed=True, connection="strong")
    leaving = labels[rows] != labels[cols]
    open_labels = np.unique(labels[rows[leaving]])
    closed = np.setdiff1d(np.arange(count), open_labels)
    groups = [np.flatnonzero(labels == c).astype(np.int64) for c in closed]
    return sorted(groups, key=lambda g: int(g[0]))


class Digraph:
    """An immutable directed weighted graph on ``n`` vertices.

    Parameters
    ----------
    adjacency:
        The weighted adjacency matrix ``W``, shape ``(n, n)``: ``W[i, j] = w_ij > 0``
        when robot ``i`` receives from robot ``j`` (edge ``(i, j)``), ``0``
        otherwise. Entries must be finite and ``>= 0`` and the diagonal zero
        (no self-loops). Weights are dimensionless [1] (the paper uses 1.0).

    Raises
    ------
    GraphError
        On a non-square, empty, non-finite or negative matrix, or a self-loop.

    Notes
    -----
    Edge ``(i, j)`` means ``i`` receives from ``j`` (``j in N_i``); vertices are
    0-based. See the module docstring for the spanning-tree direction.
    """

    def __init__(self, adjacency: ArrayLike) -> None:
        w = real_array(adjacency, "adjacency", finite=False, error=GraphError).copy()
        if w.ndim != 2 or w.shape[0] != w.shape[1] or w.shape[0] == 0:
            raise GraphError(
                f"adjacency has shape {w.shape}; expected a square (n, n) matrix with n >= 1",
                value=w.shape,
                valid="(n, n) with n >= 1",
            )
        bad = first_index(~np.isfinite(w))
        if bad is not None:
            i, j = bad
            raise GraphError(
                f"adjacency[{i}, {j}] = {w[i, j]} is not finite",
                value=(i, j),
                valid="finite weights >= 0",
            )
        bad = first_index(w < 0)
        if bad is not None:
            i, j = bad
            raise GraphError(
                f"adjacency[{i}, {j}] = {w[i, j]} is negative",
                value=(i, j),
                valid="weights >= 0 (w_ij > 0 iff robot i receives from j)",
            )
        loops = np.flatnonzero(np.diagonal(w))
        if loops.size:
            i = int(loops[0])
            raise GraphError(
                f"adjacency[{i}, {i}] = {w[i, i]}: self-loops are not allowed (w_ii = 0)",
                value=(i, i),
                valid="a zero diagonal",
            )
        self._w = _readonly(w)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_edges(
        cls, n: int, edges: Iterable[tuple[int, int]], weights: float | Sequence[float] = 1.0
    ) -> Digraph:
        """Build a graph from an edge list.

        Parameters
        ----------
        n:
            Number of vertices (>= 1).
        edges:
            Pairs ``(i, j)``, 0-based: robot ``i`` receives from robot ``j``.
            No duplicates, no self-loops.
        weights:
            One weight ``> 0`` for every edge, or one per edge (same order).
        """
        if not is_integer(n, 1):
            raise GraphError(f"n = {n!r} is not a positive integer", value=n, valid="int >= 1")
        n = int(n)
        try:
            pairs = [tuple(e) for e in edges]
        except TypeError:
            raise GraphError(
                f"edges = {edges!r} is not a list of pairs (i, j)",
                value=edges,
                valid="a list of (i, j) with integers 0 <= i, j < n",
            ) from None
        w_array = real_array(weights, "weights", finite=False, error=GraphError)
        if w_array.ndim == 0:
            ws = [float(w_array)] * len(pairs)
        else:
            ws = w_array.reshape(-1).tolist()
            if w_array.ndim != 1 or len(ws) != len(pairs):
                raise GraphError(
                    f"{plural(len(ws), 'weight')} given for {plural(len(pairs), 'edge')}",
                    value=len(ws),
                    valid=f"a scalar or {plural(len(pairs), 'weight')}",
                )
        w = np.zeros((n, n))
        for k, (e, x) in enumerate(zip(pairs, ws, strict=True)):
            if len(e) != 2 or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in e
            ):
                raise GraphError(
                    f"edges[{k}] = {e!r} is not a pair of vertex indices",
                    value=e,
                    valid="(i, j) with integers 0 <= i, j < n",
                )
            i, j = int(e[0]), int(e[1])
            if not (0 <= i < n and 0 <= j < n):
                raise GraphError(
                    f"edges[{k}] = {(i, j)} has a vertex outside 0..{n - 1}",
                    value=(i, j),
                    valid=f"vertices 0..{n - 1}",
                )
            if i == j:
                raise GraphError(
                    f"edges[{k}] = {(i, j)} is a self-loop",
                    value=(i, j),
                    valid="i != j",
                )
            if w[i, j] != 0:
                raise GraphError(
                    f"edges[{k}] = {(i, j)} is listed twice",
                    value=(i, j),
                    valid="each edge once",
                )
            if not (np.isfinite(x) and x > 0):
                raise GraphError(
                    f"weight {x} of edge {(i, j)} is not finite and > 0",
                    value=x,
                    valid="finite weights > 0",
                )
            w[i, j] = x
        return cls(w)

    @classmethod
    def from_networkx(cls, g: networkx.DiGraph, weight: str = "weight") -> Digraph:
        """Build a graph from a ``networkx.DiGraph`` whose nodes are ``0..n-1``.

        A networkx edge ``(i, j)`` keeps the lagcons meaning: ``i`` receives
        from ``j``. The edge attribute ``weight`` gives ``w_ij`` (1.0 when
        absent). Needs the optional package networkx.
        """
        nx = _import_networkx("Digraph.from_networkx")
        if not isinstance(g, nx.DiGraph) or g.is_multigraph():
            raise GraphError(
                f"expected a networkx.DiGraph, got {type(g).__name__}"
                " (use g.to_directed() for an undirected graph)",
                value=type(g).__name__,
                valid="networkx.DiGraph",
            )
        n = g.number_of_nodes()
        nodes = set(g.nodes)
        if nodes != set(range(n)):
            odd = sorted((v for v in nodes if v not in range(n)), key=repr)
            raise GraphError(
                f"node {odd[0]!r} is not one of 0..{n - 1}"
                " (relabel with networkx.convert_node_labels_to_integers)",
                value=odd[0],
                valid=f"nodes 0..{n - 1}",
            )
        w = np.zeros((n, n))
        for i, j, data in g.edges(data=True):
            w[i, j] = data.get(weight, 1.0)
        return cls(w)

    def to_networkx(self) -> networkx.DiGraph:
        """This graph as a ``networkx.DiGraph`` (edge ``(i, j)``: i receives from j).

        Each edge carries its weight in the attribute ``"weight"``. Needs the
        optional package networkx.
        """
        nx = _import_networkx("Digraph.to_networkx")
        g = nx.DiGraph()
        g.add_nodes_from(range(self.n))
        rows, cols, weights = self.edge_arrays()
        g.add_weighted_edges_from(zip(rows.tolist(), cols.tolist(), weights.tolist(), strict=True))
        return g

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python description: ``{"n", "edges": [[i, j], ...], "weights": [...]}``."""
        rows, cols, weights = self.edge_arrays()
        return {
            "n": self.n,
            "edges": [[i, j] for i, j in zip(rows.tolist(), cols.tolist(), strict=True)],
            "weights": weights.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Digraph:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls.from_edges(d["n"], [tuple(e) for e in d["edges"]], d["weights"])
        except (KeyError, TypeError) as exc:
            raise GraphError(
                f"not a graph description: {exc!r}",
                value=d,
                valid="{'n': int, 'edges': [[i, j], ...], 'weights': [float, ...]}",
            ) from None

    # ------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of vertices (robots)."""
        return self._w.shape[0]

    @property
    def adjacency(self) -> np.ndarray:
        """Weighted adjacency ``W``, shape ``(n, n)``, float64, read-only; ``W[i, j] = w_ij``."""
        return self._w

    @cached_property
    def laplacian(self) -> np.ndarray:
        """Laplacian ``L = diag(W 1) - W``, shape ``(n, n)``, float64, read-only."""
        return _readonly(np.diag(self._w.sum(axis=1)) - self._w)

    def edge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges as arrays ``(rows, cols, weights)``, in row-major order.

        Edge ``e`` is ``(rows[e], cols[e])``: robot ``rows[e]`` receives from
        ``cols[e]`` with weight ``weights[e]``. Shapes ``(E,)``; int64, int64,
        float64; cached and read-only (use them for sparse coupling).
        """
        return self._edge_arrays

    @cached_property
    def _edge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows, cols = np.nonzero(self._w)
        rows = rows.astype(np.int64)
        cols = cols.astype(np.int64)
        return _readonly(rows), _readonly(cols), _readonly(self._w[rows, cols].copy())

    @cached_property
    def edges(self) -> tuple[tuple[int, int], ...]:
        """The edges ``(i, j)`` (``i`` receives from ``j``), row-major order."""
        rows, cols, _ = self._edge_arrays
        return tuple(zip(rows.tolist(), cols.tolist(), strict=True))

    def neighbors(self, i: int) -> tuple[int, ...]:
        """``N_i``: the robots that robot ``i`` receives from, increasing."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.n:
            raise GraphError(
                f"vertex {i!r} is not one of 0..{self.n - 1}",
                value=i,
                valid=f"0..{self.n - 1}",
            )
        return tuple(np.flatnonzero(self._w[i]).tolist())

    @cached_property
    def _groups(self) -> list[np.ndarray]:
        rows, cols, _ = self._edge_arrays
        return closed_groups(self.n, rows, cols)

    def closed_groups(self) -> tuple[tuple[int, ...], ...]:
        """Groups of vertices that listen to nobody outside the group.

        Strongly connected components with no edge leaving them, ordered by
        smallest vertex. There is a directed spanning tree iff there is exactly
        one; with two or more, vertices of different groups have no common root.
        """
        return tuple(tuple(g.tolist()) for g in self._groups)

    def roots(self) -> tuple[int, ...]:
        """Every possible ``k0``: vertices to which every other vertex has a directed path.

        Empty when the graph has no directed spanning tree.
        """
        groups = self._groups
        return tuple(groups[0].tolist()) if len(groups) == 1 else ()

    def has_spanning_tree(self) -> bool:
        """Whether some vertex ``k0`` is reached (along edges ``i -> j``) from every other."""
        return len(self._groups) == 1

    @cached_property
    def _gamma(self) -> np.ndarray:
        roots = self.roots()
        if not roots:
            raise ConnectivityError(
                "the left eigenvector gamma of L is unique only when the graph has a directed"
                f" spanning tree; this graph has {len(self._groups)} closed groups"
                f" {self.closed_groups()} and no common root",
                value=self.closed_groups(),
                valid="a graph with a directed spanning tree",
            )
        r = np.asarray(roots)
        # gamma vanishes outside the root group; on it, solve gamma_R^T L_RR = 0, sum = 1.
        # Replacing one equation by the normalisation keeps the system non-singular.
        a = self.laplacian[np.ix_(r, r)].T.copy()
        a[-1, :] = 1.0
        b = np.zeros(r.size)
        b[-1] = 1.0
        gamma = np.zeros(self.n)
        gamma[r] = np.clip(np.linalg.solve(a, b), 0.0, None)
        gamma /= gamma.sum()
        return _readonly(gamma)

    def left_eigenvector(self) -> np.ndarray:
        """Lemma 1's ``gamma``: ``gamma >= 0``, ``sum(gamma) = 1``, ``gamma^T L = 0``.

        Shape ``(n,)``, read-only; ``gamma_k > 0`` exactly on the roots.

        Raises
        ------
        ConnectivityError
            When the graph has no directed spanning tree (gamma is then not unique).
        """
        return self._gamma

    # ------------------------------------------------------------ dunder
    def __setattr__(self, name: str, value: Any) -> None:
        if name == "_w" and "_w" not in self.__dict__:
            object.__setattr__(self, name, value)
            return
        raise AttributeError(f"Digraph is immutable: cannot set {name!r}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Digraph):
            return NotImplemented
        return self.n == other.n and bool(np.array_equal(self._w, other._w))

    def __hash__(self) -> int:
        return hash((self.n, self._w.tobytes()))

    def __repr__(self) -> str:
        edges = self.edges
        shown = ", ".join(map(str, edges[:8])) + (", ..." if len(edges) > 8 else "")
        return f"Digraph(n={self.n}, {plural(len(edges), 'edge')}: [{shown}])"


def _import_networkx(caller: str) -> Any:
    try:
        import networkx
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs the optional package 'networkx', which is not installed"
            " (pip install networkx)"
        ) from exc
    return networkx


def same_size_graphs(graphs: Iterable[Digraph], error: type[LagconsError]) -> tuple[Digraph, ...]:
    """Check a non-empty collection of Digraphs of one size; raise ``error`` otherwise."""
    if isinstance(graphs, Digraph):
        graphs = [graphs]
    try:
        gs = tuple(graphs)
    except TypeError:
        raise error(
            f"graphs must be a sequence of Digraph, got {type(graphs).__name__}",
            value=graphs,
            valid="a non-empty sequence of Digraph",
        ) from None
    if not gs:
        raise error("the list of graphs is empty", value=gs, valid="at least one Digraph")
    for k, g in enumerate(gs):
        if not isinstance(g, Digraph):
            raise error(
                f"graphs[{k}] is a {type(g).__name__}, not a lagcons.Digraph",
                value=type(g).__name__,
                valid="Digraph",
            )
        if g.n != gs[0].n:
            raise error(
                f"graphs[{k}] has {plural(g.n, 'vertex', 'vertices')} but graphs[0] has {gs[0].n}",
                value=g.n,
                valid=gs[0].n,
            )
    return gs


def first_index(mask: np.ndarray) -> tuple[int, ...] | None:
    """Index of the first True entry of ``mask`` (row-major), or None."""
    bad = np.argwhere(mask)
    return tuple(int(x) for x in bad[0]) if bad.size else None


def union(graphs: Iterable[Digraph]) -> Digraph:
    """The union of graphs on the same vertices: the union of their edge sets.

    The weight of an edge in the union is the largest of its weights in the
    graphs that have it, so ``union([g, g]) == g``. Only the edge set matters
    for the paper's connectivity condition.

    Raises
    ------
    GraphError
        On an empty list, a non-Digraph or graphs of different sizes.
    """
    gs = same_size_graphs(graphs, GraphError)
    if len(gs) == 1:
        return gs[0]
    return Digraph(np.maximum.reduce([g.adjacency for g in gs]))


def paper_graphs() -> tuple[Digraph, Digraph, Digraph]:
    """Three graphs on six robots for the paper's simulations (its Fig. 1 is not available).

    Edges ``(i, j)`` mean robot ``i`` receives from robot ``j``; vertices are
    0-based (the paper's robot 1 is 0); every weight is 1.0 (the paper's
    ``w_ij = 1``):

    * ``G1``: ``(1, 0), (2, 0), (3, 1), (5, 4)``
      (information flows 0 -> 1, 0 -> 2, 1 -> 3, 4 -> 5; closed groups {0}, {4});
    * ``G2``: ``(4, 2), (0, 3), (3, 5)``
      (2 -> 4, 3 -> 0, 5 -> 3; closed groups {1}, {2}, {5});
    * ``G3``: ``(2, 5), (5, 1), (1, 3), (4, 0)``
      (5 -> 2, 1 -> 5, 3 -> 1, 0 -> 4; closed groups {0}, {3}).

    No graph alone has a directed spanning tree; their union is strongly
    connected (every robot is a root) but neither balanced nor regular: its
    left eigenvector gamma is not uniform, which the paper's controller does
    not need. Two of the three already have a spanning tree in their union,
    so random switching joins the graph quickly and the fleet converges in
    about 20 s with the paper's gains (a design that needs all three graphs
    in every interval, such as a ring split in three, converges about five
    times more slowly).
    """
    return (
        Digraph.from_edges(6, [(1, 0), (2, 0), (3, 1), (5, 4)]),
        Digraph.from_edges(6, [(4, 2), (0, 3), (3, 5)]),
        Digraph.from_edges(6, [(2, 5), (5, 1), (1, 3), (4, 0)]),
    )
