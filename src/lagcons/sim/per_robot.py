"""The closed loop of any :class:`~lagcons.control.protocol.Controller`, robot by robot.

:class:`PerRobotDynamics` evaluates x' = f(t, x) for a fleet under a
controller through the protocol's per-robot methods only: it is the
definition of the closed loop, used for every controller that offers no
batched implementation (and, for the paper's controller, to test the batched
one). The state is

    x = [q (n m), v (n m), controller state (sum r_i), part by part]

where each part of the controller state (``Controller.state_parts``) holds
robot 0's entries, then robot 1's, ... For a stage it

1. asks every robot for its signal y_i = signal(q_i, v_i, x_i);
2. forms the disagreement e_i = sum_j w_ij [y_i - y_j(t - T_ij)] (delayed
   signals from the Hermite history of y);
3. asks every robot for (tau_i, x_i') = control(t, q_i, v_i, x_i, e_i);
4. integrates the plant with ``Robot.forward_dynamics`` (joint damping and
   Coulomb friction included), plus any external torque.

It has the same interface as the batched :class:`~lagcons.sim.simulator.NetworkDynamics`
(``derivative``, ``y``, ``tau``, ``history``, the RK4 buffers), so
:func:`~lagcons.sim.simulator.simulate` and :func:`~lagcons.sim.simulator.rk4_step`
run either.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.protocol import Controller
from ..errors import ControllerError, InvalidArgumentError
from .history import XiHistory

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot
    from ..network.graph import Digraph

__all__ = ["PerRobotDynamics", "fleet_state_layout"]

ExternalTorque = Callable[[float, int, np.ndarray, np.ndarray], Any]


def fleet_state_layout(
    controller: Controller, robots: Sequence[Robot]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """The controller state's parts and their size on each robot, checked.

    Every robot must list the same part names in the same order, with sizes
    summing to its ``state_size``; else :class:`ControllerError`.
    """
    per_robot = []
    for i, r in enumerate(robots):
        parts = [(str(name), int(size)) for name, size in controller.state_parts(r)]
        total = int(controller.state_size(r))
        if sum(size for _, size in parts) != total or any(size < 0 for _, size in parts):
            raise ControllerError(
                f"{type(controller).__name__}.state_parts(robot {i}) = {parts} does not add up "
                f"to state_size = {total}",
                value=parts,
                valid=f"named parts of sizes >= 0 summing to {total}",
            )
        per_robot.append(parts)
    names = [name for name, _ in per_robot[0]]
    for i, parts in enumerate(per_robot):
        if [name for name, _ in parts] != names:
            raise ControllerError(
                f"{type(controller).__name__}: robot {i} has state parts "
                f"{[name for name, _ in parts]}, robot 0 {names}: every robot needs the same",
                value=parts,
                valid=names,
            )
    return tuple((name, tuple(parts[p][1] for parts in per_robot)) for p, name in enumerate(names))


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.setflags(write=False)
    return view


class PerRobotDynamics:
    """The closed loop of ``controller`` on ``robots`` (see the module docstring).

    Parameters
    ----------
    robots:
        The fleet, all with the same dof m.
    controller:
        Any :class:`Controller`, already checked against the fleet (``bind``).
    graphs:
        The possible graphs, indexed as in the topology.
    delays:
        (n, n) delays T_ij [s], or None.
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` added to robot i's plant, or None.
    initial_history:
        y for t < 0 with delays, ``phi(t) -> (n, k)``; None: constant y(0).
    """

    def __init__(
        self,
        robots: Sequence[Robot],
        controller: Controller,
        graphs: Sequence[Digraph],
        delays: np.ndarray | None = None,
        external_torque: ExternalTorque | None = None,
        initial_history: Callable[[float], np.ndarray] | None = None,
    ) -> None:
        self.robots = list(robots)
        self.controller = controller
        n = self.n = len(self.robots)
        m = self.m = int(self.robots[0].dof)
        sizes = {int(controller.signal_size(r)) for r in self.robots}
        if len(sizes) != 1 or min(sizes) < 1:
            raise ControllerError(
                f"{type(controller).__name__}.signal_size differs across the fleet or is < 1 "
                f"({sorted(sizes)}): every robot must send a signal of one length",
                value=sorted(sizes),
                valid="one size k >= 1",
            )
        k = self.k = sizes.pop()
        self.state_layout = fleet_state_layout(controller, self.robots)
        nm = n * m
        # per robot, the positions of its entries in the controller block, part by part
        index: list[list[np.ndarray]] = [[] for _ in range(n)]
        start = 0
        for _, part_sizes in self.state_layout:
            offsets = np.concatenate([[0], np.cumsum(part_sizes)]) + start
            for i in range(n):
                index[i].append(np.arange(offsets[i], offsets[i + 1]))
            start = int(offsets[-1])
        self._index = [
            np.concatenate(ix).astype(np.intp) if ix else np.zeros(0, np.intp) for ix in index
        ]
        self.n_state = start
        self.size = 2 * nm + start
        self.external_torque = external_torque
        self.delays = delays

        self._x = np.zeros(self.size)
        q = self._x[:nm].reshape(n, m)
        v = self._x[nm : 2 * nm].reshape(n, m)
        self._q_rows = [_read_only(q[i]) for i in range(n)]
        self._v_rows = [_read_only(v[i]) for i in range(n)]
        self.y = np.zeros((n, k))
        self.e = np.zeros((n, k))
        self._e_rows = [_read_only(self.e[i]) for i in range(n)]
        self.tau = np.zeros((n, m))
        self._t_last = 0.0
        self._coupling = [self._prepare_graph(g) for g in graphs]
        self.history: XiHistory | None = None
        if delays is not None:
            self.history = XiHistory(n, k, float(np.max(delays)), initial_history=initial_history)
        self._rk4_buffers = tuple(np.zeros(self.size) for _ in range(4))
        self._rk4_views = [(b[:nm], b[nm : 2 * nm], b[2 * nm :]) for b in self._rk4_buffers]
        self._out_views: dict[int, tuple[np.ndarray, ...]] = {}
        self._evaluate = self._stage

    # -- the graph ---------------------------------------------------------------------
    def _prepare_graph(self, graph: Digraph) -> dict[str, Any]:
        from scipy.sparse import csr_matrix

        rows, cols, w = (np.asarray(a) for a in graph.edge_arrays())
        w = np.asarray(w, dtype=float)
        deg = np.zeros(self.n)
        np.add.at(deg, rows, w)
        e = rows.shape[0]
        edge_delay = (
            np.zeros(e) if self.delays is None else np.asarray(self.delays[rows, cols], float)
        )
        return {
            "deg": deg[:, None],
            "cols": cols,
            "sum_edges": csr_matrix((w, (rows, np.arange(e))), shape=(self.n, max(e, 1))),
            "edge_delay": edge_delay,
            "delayed": edge_delay > 0,
        }

    def _disagreement(self, t: float, graph_index: int) -> None:
        """e_i = sum_j w_ij [y_i - y_j(t - T_ij)] into :attr:`e`."""
        g = self._coupling[graph_index]
        src = self.y[g["cols"]]
        delayed = g["delayed"]
        if delayed.any():
            assert self.history is not None
            src[delayed] = self.history.at_edges(t - g["edge_delay"][delayed], g["cols"][delayed])
        np.multiply(g["deg"], self.y, out=self.e)
        if src.shape[0]:
            self.e -= g["sum_edges"] @ src

    # -- views -------------------------------------------------------------------------
    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views (q (n, m), v (n, m), controller block (sum r_i,)) into ``x``."""
        nm = self.n * self.m
        return x[:nm].reshape(self.n, self.m), x[nm : 2 * nm].reshape(self.n, self.m), x[2 * nm :]

    def controller_block(self, x: np.ndarray) -> np.ndarray:
        """The controllers' states, part by part, a view into ``x``."""
        return x[2 * self.n * self.m :]

    def robot_state(self, x: np.ndarray, i: int) -> np.ndarray:
        """Robot i's (q_i, v_i, x_i), concatenated."""
        q, v, xc = self.split(x)
        return np.concatenate([q[i], v[i], xc[self._index[i]]])

    def initial_state(self, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """The flat state at t = 0: x_i(0) from the controller's ``initial_state``."""
        x = np.zeros(self.size)
        q, v, xc = self.split(x)
        q[...] = q0
        v[...] = v0
        for i, r in enumerate(self.robots):
            x_i = np.asarray(self.controller.initial_state(i, r, q0[i].copy(), v0[i].copy()))
            xc[self._index[i]] = self._checked(x_i, (self._index[i].size,), "initial_state", i)
        return x

    def _checked(self, value: Any, shape: tuple[int, ...], method: str, i: int) -> np.ndarray:
        arr = np.asarray(value, dtype=float) if not isinstance(value, np.ndarray) else value
        if arr.shape != shape or not np.isfinite(arr).all():
            raise InvalidArgumentError(
                f"{type(self.controller).__name__}.{method}(robot {i}) returned "
                f"{np.array2string(np.asarray(arr), threshold=8)}; expected a finite array of "
                f"shape {shape}",
                value=np.shape(arr),
                valid=shape,
            )
        return arr

    def signal_of(self, x: np.ndarray) -> np.ndarray:
        """Every robot's signal y_i (n, k) at state x."""
        q, v, xc = self.split(x)
        return np.stack(
            [
                self._checked(
                    self.controller.signal(i, r, q[i], v[i], xc[self._index[i]]),
                    (self.k,),
                    "signal",
                    i,
                )
                for i, r in enumerate(self.robots)
            ]
        )

    # -- a stage -----------------------------------------------------------------------
    def derivative(
        self, t: float, x: np.ndarray, graph_index: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph_index`` active; fills :attr:`y`, :attr:`e`,
        :attr:`tau`."""
        dx = np.empty(self.size) if out is None else out
        if x is not self._x:
            np.copyto(self._x, x)
        nm = self.n * self.m
        self._stage(t, graph_index, dx[:nm], dx[nm : 2 * nm], dx[2 * nm :])
        return dx

    def _stage(
        self, t: float, graph_index: int, dq: np.ndarray, dv: np.ndarray, dxc: np.ndarray
    ) -> None:
        ctrl, robots, n, m, k = self.controller, self.robots, self.n, self.m, self.k
        xc = self._x[2 * n * m :]
        states = [xc[ix] for ix in self._index]
        for i, r in enumerate(robots):
            y_i = ctrl.signal(i, r, self._q_rows[i], self._v_rows[i], states[i])
            self.y[i] = self._checked(y_i, (k,), "signal", i)
        self._disagreement(t, graph_index)
        self._t_last = t
        dv2 = dv.reshape(n, m)
        ext = self.external_torque
        for i, r in enumerate(robots):
            q_i, v_i = self._q_rows[i], self._v_rows[i]
            result = ctrl.control(i, r, t, q_i, v_i, states[i], self._e_rows[i])
            if not (isinstance(result, tuple) and len(result) == 2):
                raise InvalidArgumentError(
                    f"{type(ctrl).__name__}.control(robot {i}) returned {type(result).__name__}; "
                    "expected a tuple (tau_i, x_i')",
                    value=type(result).__name__,
                    valid="(tau (m,), x_dot (r_i,))",
                )
            tau = self._checked(result[0], (m,), "control (tau)", i)
            dxc[self._index[i]] = self._checked(
                result[1], (self._index[i].size,), "control (x')", i
            )
            self.tau[i] = tau
            if ext is not None:
                extra = np.asarray(ext(t, i, q_i.copy(), v_i.copy()), dtype=float)
                if extra.shape != (m,) or not np.all(np.isfinite(extra)):
                    raise InvalidArgumentError(
                        f"external_torque(t={t:.6g}, i={i}, ...) returned {extra!r}; "
                        f"expected a finite array of shape ({m},)",
                        value=extra,
                        valid=(m,),
                    )
                tau = tau + extra
            dv2[i] = r._forward_dynamics_unchecked(
                np.ascontiguousarray(q_i), np.ascontiguousarray(v_i), tau
            )
        np.copyto(dq, self._x[n * m : 2 * n * m])  # q' = v

    # -- what the simulator records and keeps --------------------------------------------
    def signal_rate_into(self, x: np.ndarray, dx: np.ndarray, out: np.ndarray) -> None:
        """dy/dt at state x with derivative dx, into ``out`` (n, k), for the delay history."""
        q, v, xc = self.split(x)
        _, dv, dxc = self.split(dx)
        for i, r in enumerate(self.robots):
            ix = self._index[i]
            rate = self.controller.signal_rate(i, r, q[i], v[i], xc[ix], dv[i], dxc[ix])
            out[i] = self._checked(rate, (self.k,), "signal_rate", i)

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The controller's recorded outputs at state x (after :meth:`derivative` of x), by
        name, each (n, ...)."""
        q, v, xc = self.split(x)
        rows: list[dict[str, np.ndarray]] = []
        for i, r in enumerate(self.robots):
            got = self.controller.outputs(
                i, r, self._t_last, q[i], v[i], xc[self._index[i]], self.e[i]
            )
            rows.append({str(name): np.asarray(a, dtype=float) for name, a in got.items()})
        names = list(rows[0])
        for i, row in enumerate(rows):
            if list(row) != names or any(row[k].shape != rows[0][k].shape for k in names):
                raise InvalidArgumentError(
                    f"{type(self.controller).__name__}.outputs(robot {i}) gave "
                    f"{ {k: a.shape for k, a in row.items()} }, robot 0 "
                    f"{ {k: a.shape for k, a in rows[0].items()} }: every robot needs the same",
                    value=list(row),
                    valid=names,
                )
        return {name: np.stack([row[name] for row in rows]) for name in names}
