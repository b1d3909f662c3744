"""The recorded samples of a run, preallocated, and the Trajectory they become."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..loops.protocol import ClosedLoop

__all__ = ["Recorder"]


class Recorder:
    """Storage for ``capacity`` samples of a closed loop (sized by
    :func:`lagcons.sim.budget.sample_bytes`): t, q, v, tau, y, the controller state, the
    active graph and the controller's outputs (``output_shapes``: per-robot shapes by name).

    A compiled loop writes whole runs of samples into these arrays itself (then advances
    :attr:`k`); :meth:`record` stores one.
    """

    def __init__(
        self, capacity: int, loop: ClosedLoop, output_shapes: dict[str, tuple[int, ...]]
    ) -> None:
        lay = loop.layout
        n, m, k = lay.n, lay.m, loop.k
        self.k = 0
        self.capacity = capacity
        self.t = np.empty(capacity)
        self.q = np.empty((capacity, n, m))
        self.v = np.empty((capacity, n, m))
        self.tau = np.empty((capacity, n, m))
        self.y = np.empty((capacity, n, k))
        self.x = np.empty((capacity, lay.n_state))
        self.g = np.empty(capacity, dtype=np.int64)
        self.outputs = {
            name: np.empty((capacity, n, *shape)) for name, shape in output_shapes.items()
        }

    def record(self, t: float, x: np.ndarray, loop: ClosedLoop, g: int) -> None:
        """Store the sample at time t [s]; the loop's last stage must be that of state x."""
        k = self.k
        lay = loop.layout
        self.t[k] = t
        self.q[k] = lay.q(x)
        self.v[k] = lay.v(x)
        self.tau[k] = loop.tau
        self.y[k] = loop.y
        self.x[k] = lay.controller_block(x)
        self.g[k] = g
        if self.outputs:
            for name, value in loop.outputs(x).items():
                self.outputs[name][k] = value
        self.k = k + 1

    def finish(
        self,
        loop: ClosedLoop,
        robots: Sequence[Any],
        topology: Any,
        lyapunov_terms: tuple[list[np.ndarray], list[np.ndarray]] | None,
        settings: dict[str, Any],
    ) -> Trajectory:
        """The Trajectory of the samples stored."""
        k = self.k
        full = k == self.t.shape[0]

        def take(a: np.ndarray) -> np.ndarray:
            # the buffers are sized exactly: hand them out without a second copy
            return a[:k] if full else a[:k].copy()

        return Trajectory(
            t=take(self.t),
            q=take(self.q),
            v=take(self.v),
            tau=take(self.tau),
            y=take(self.y),
            x=take(self.x),
            state_layout=loop.layout.as_tuple(),
            graph_index=take(self.g),
            graph_adjacency=np.stack([np.asarray(g.adjacency) for g in topology.graphs]),
            robot_names=[str(getattr(r, "name", f"robot{i}")) for i, r in enumerate(robots)],
            outputs={name: take(a) for name, a in self.outputs.items()},
            theta_true=None if lyapunov_terms is None else lyapunov_terms[0],
            gamma_inverse=None if lyapunov_terms is None else lyapunov_terms[1],
            settings=settings,
        )
