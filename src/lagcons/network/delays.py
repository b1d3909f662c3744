"""Constant communication delays ``T_ij`` (the paper's Section IV).

``T_ij`` [s] is the delay with which robot ``i`` receives from robot ``j``
(edge ``(i, j)``, 0-based): robot ``i`` uses ``xi_j(t - T_ij)``. Delays are
constant, non-uniform and ``>= 0``; only entries on edges matter.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validation import is_integer, plural, real_array
from ..errors import DelayError
from .graph import Digraph, first_index
from .topology import Topology

__all__ = ["validate_delays", "max_delay"]


def _edge_pattern(topology_or_n: Topology | Digraph | int) -> tuple[int, np.ndarray]:
    """``n`` and the (n, n) bool mask of the entries that can be edges."""
    if isinstance(topology_or_n, Topology):
        return topology_or_n.n, topology_or_n.union_graph.adjacency > 0
    if isinstance(topology_or_n, Digraph):
        return topology_or_n.n, topology_or_n.adjacency > 0
    n = topology_or_n
    if not is_integer(n, 1):
        raise DelayError(
            f"topology_or_n = {n!r} is neither a Topology, a Digraph nor a positive integer",
            value=n,
            valid="Topology, Digraph or int >= 1",
        )
    return int(n), ~np.eye(int(n), dtype=bool)


def validate_delays(
    delays: float | ArrayLike | None, topology_or_n: Topology | Digraph | int
) -> np.ndarray:
    """Check delays and return them as a matrix ``T`` with ``T[i, j] = T_ij`` [s].

    Parameters
    ----------
    delays:
        ``None`` (no delay: all zeros), a scalar ``T >= 0`` or an ``(n, n)``
        matrix of finite entries ``>= 0``.
    topology_or_n:
        The topology (or a graph, or just the number of robots ``n``).

    Returns
    -------
    numpy.ndarray
        Shape ``(n, n)``, float64, read-only. A scalar is put on every entry
        ``(i, j)`` that is an edge of some graph of the topology and 0
        elsewhere (with only ``n`` given: on every off-diagonal entry). A matrix
        is returned as given (a copy): entries off the edges are kept but
        never used.

    Raises
    ------
    DelayError
        On a wrong shape or a negative or non-finite entry (named by its ``(i, j)``).
    """
    n, pattern = _edge_pattern(topology_or_n)
    if delays is None:
        out = np.zeros((n, n))
    else:
        arr = real_array(delays, "delays", finite=False, error=DelayError, unit="s").copy()
        if arr.ndim == 0:
            t = float(arr)
            if not (np.isfinite(t) and t >= 0):
                raise DelayError(
                    f"delay T = {t} s is not finite and >= 0", value=t, valid="finite T >= 0"
                )
            out = np.where(pattern, t, 0.0)
        elif arr.shape != (n, n):
            raise DelayError(
                f"delays have shape {arr.shape}; expected ({n}, {n}) for {plural(n, 'robot')}",
                value=arr.shape,
                valid=(n, n),
            )
        else:
            bad = first_index(~(np.isfinite(arr) & (arr >= 0)))
            if bad is not None:
                i, j = bad
                raise DelayError(
                    f"delay T[{i}, {j}] = {arr[i, j]} s is not finite and >= 0",
                    value=(i, j),
                    valid="finite delays >= 0",
                )
            out = arr
    out.setflags(write=False)
    return out


def max_delay(delays: float | ArrayLike | None, topology_or_n: Topology | Digraph | int) -> float:
    """The largest delay [s] that is ever used: the maximum of ``T_ij`` over the edges.

    Edges are those of any graph of the topology (with only ``n`` given: every
    off-diagonal entry). 0.0 for ``None`` or when there is no edge. Validates
    like :func:`validate_delays`; the simulator sizes its history buffers with it.
    """
    t = validate_delays(delays, topology_or_n)
    _, pattern = _edge_pattern(topology_or_n)
    return float(t[pattern].max()) if pattern.any() else 0.0
