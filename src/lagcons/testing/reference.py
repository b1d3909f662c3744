"""A slow, per-robot reference implementation of the simulator, for any controller.

It runs any :class:`lagcons.Controller` through its per-robot protocol methods
only (``initial_state``, ``signal``, ``signal_rate``, ``control``), the plant
through ``Robot.forward_dynamics`` (M a + C v + g + D v + F_c tanh(v / v_f) = tau),
evaluates the disagreement

    e_i(t) = sum_j w_ij(t) [y_i(t) - y_j(t - T_ij)]

robot by robot and neighbour by neighbour from the graphs' ``neighbors`` and
``adjacency``, keeps the delay history of every y_j in plain Python lists
(value and left/right derivatives from ``signal_rate`` at every step boundary,
cubic Hermite in between; y(0) before t = 0), and integrates with the same RK4
scheme and step splitting at switches as :func:`lagcons.simulate`. It exists
to test the fast simulator; do not use it for real runs.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from ..control.protocol import Controller

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["simulate_reference", "ReferenceRun"]


class _RobotState:
    """q, v (m,) and the controller state x (r_i,) of one robot."""

    def __init__(self, q: np.ndarray, v: np.ndarray, x: np.ndarray) -> None:
        self.q, self.v, self.x = q, v, x

    def plus(self, h: float, d: _RobotState) -> _RobotState:
        return _RobotState(self.q + h * d.q, self.v + h * d.v, self.x + h * d.x)


class ReferenceRun(TypedDict):
    """What :func:`simulate_reference` returns (N recorded times, n robots, m joints).

    ``t`` (N,) [s]; ``q``, ``v``, ``tau`` (N, n, m); ``y`` (N, n, k) the signals;
    ``x`` one (N, r_i) array per robot; ``state`` each named state part
    (``controller.state_parts``) as one (N, size) array per robot.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    y: np.ndarray
    x: list[np.ndarray]
    state: dict[str, list[np.ndarray]]


class _History:
    """Samples (t_k, y_k, left and right dy/dt at t_k) of one robot's signal."""

    def __init__(self, y0: np.ndarray) -> None:
        self.y0 = y0  # the signal before t = 0
        self.times: list[float] = []
        self.values: list[np.ndarray] = []
        self.left: list[np.ndarray] = []
        self.right: list[np.ndarray] = []

    def at(self, when: float) -> np.ndarray:
        times, ys = self.times, self.values
        if not times or when < times[0]:
            return self.y0
        if len(times) == 1:
            return ys[0]
        k = bisect.bisect_right(times, when) - 1
        k = min(max(k, 0), len(times) - 2)
        h = times[k + 1] - times[k]
        s = (when - times[k]) / h
        return (
            (2 * s**3 - 3 * s**2 + 1) * ys[k]
            + (s**3 - 2 * s**2 + s) * h * self.right[k]
            + (-2 * s**3 + 3 * s**2) * ys[k + 1]
            + (s**3 - s**2) * h * self.left[k + 1]
        )


def simulate_reference(
    robots: Sequence[Robot],
    controller: Controller,
    topology: Any,
    q0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    v0: np.ndarray | None = None,
    delays: Any = None,
) -> ReferenceRun:
    """Per-robot reference run of ``controller`` on ``robots``.

    Parameters
    ----------
    robots:
        n robots with the same dof m.
    controller:
        Any :class:`~lagcons.Controller`; ``bind(robots)`` is called first.
    topology:
        A ``Digraph`` (fixed) or a topology on n vertices.
    q0, v0:
        Initial positions and velocities, shape (n, m) [rad, rad/s]; v0 defaults to 0.
    t_final, dt:
        Horizon and RK4 step [s]; steps are split at switch instants.
    delays:
        ``None``, a scalar or an (n, n) matrix T_ij [s] (0 or >= dt).

    Returns
    -------
    ReferenceRun
        Recorded at every step boundary and at t_final.
    """
    from ..network.delays import validate_delays
    from ..network.graph import Digraph
    from ..network.topology import FixedTopology

    if isinstance(topology, Digraph):
        topology = FixedTopology(topology)
    robots = list(robots)
    n = len(robots)
    m = robots[0].dof
    controller.bind(robots)
    T = None if delays is None else np.array(validate_delays(delays, topology), dtype=float)
    states = []
    for i, r in enumerate(robots):
        q_i = np.array(q0[i], dtype=float)
        v_i = np.zeros(m) if v0 is None else np.array(v0[i], dtype=float)
        x_i = np.array(controller.initial_state(i, r, q_i.copy(), v_i.copy()), dtype=float)
        states.append(_RobotState(q_i, v_i, x_i))

    def signals(sts: list[_RobotState]) -> list[np.ndarray]:
        return [
            np.array(controller.signal(i, r, st.q, st.v, st.x), dtype=float)
            for i, (r, st) in enumerate(zip(robots, sts))
        ]

    hist = [_History(y) for y in signals(states)]

    def f(
        t: float, sts: list[_RobotState], g: int
    ) -> tuple[list[_RobotState], list[np.ndarray], list[np.ndarray]]:
        """Derivatives, torques and signals of every robot at time t under graph g."""
        graph = topology.graphs[g]
        W = np.asarray(graph.adjacency)
        ys = signals(sts)
        out, taus = [], []
        for i, (r, st) in enumerate(zip(robots, sts)):
            e = np.zeros_like(ys[i])
            for j in graph.neighbors(i):
                yj = ys[j] if T is None or T[i, j] == 0 else hist[j].at(t - T[i, j])
                e += W[i, j] * (ys[i] - yj)
            tau, x_dot = controller.control(i, r, t, st.q, st.v, st.x, e)
            tau = np.array(tau, dtype=float)
            a = np.array(r.forward_dynamics(st.q, st.v, tau), dtype=float)
            out.append(_RobotState(st.v.copy(), a, np.array(x_dot, dtype=float)))
            taus.append(tau)
        return out, taus, ys

    def rates(sts: list[_RobotState], ds: list[_RobotState]) -> list[np.ndarray]:
        return [
            np.array(controller.signal_rate(i, r, st.q, st.v, st.x, d.v, d.x), dtype=float)
            for i, (r, st, d) in enumerate(zip(robots, sts, ds))
        ]

    rec: dict[str, list[Any]] = {"t": [], "q": [], "v": [], "x": [], "tau": [], "y": []}

    def record(t: float, sts: list[_RobotState], taus: list[np.ndarray], ys: list[np.ndarray]):
        rec["t"].append(t)
        rec["q"].append([st.q.copy() for st in sts])
        rec["v"].append([st.v.copy() for st in sts])
        rec["x"].append([st.x.copy() for st in sts])
        rec["tau"].append([tau.copy() for tau in taus])
        rec["y"].append([y.copy() for y in ys])

    switches = list(np.asarray(topology.switch_times(t_final), dtype=float))
    n_steps = max(int(math.ceil(t_final / dt - 1e-9)), 1)
    tol = 1e-9 * dt
    g_prev = None
    for k in range(n_steps):
        t0 = k * dt
        t1 = min((k + 1) * dt, t_final)
        cuts = [t0] + [s for s in switches if t0 + tol < s < t1 - tol] + [t1]
        for a, b in zip(cuts[:-1], cuts[1:]):
            g = int(topology.index_at(0.5 * (a + b)))
            k1, taus, ys = f(a, states, g)
            if a == t0:
                record(a, states, taus, ys)
            if T is not None:
                if g_prev is not None and g != g_prev:
                    left, _, _ = f(a, states, g_prev)
                else:
                    left = k1
                for i, (left_rate, right_rate) in enumerate(
                    zip(rates(states, left), rates(states, k1))
                ):
                    hist[i].times.append(a)
                    hist[i].values.append(ys[i])
                    hist[i].left.append(left_rate)
                    hist[i].right.append(right_rate)
            h = b - a
            s2 = [st.plus(h / 2, d) for st, d in zip(states, k1)]
            k2, _, _ = f(a + h / 2, s2, g)
            s3 = [st.plus(h / 2, d) for st, d in zip(states, k2)]
            k3, _, _ = f(a + h / 2, s3, g)
            s4 = [st.plus(h, d) for st, d in zip(states, k3)]
            k4, _, _ = f(a + h, s4, g)
            states = [
                _RobotState(
                    st.q + h / 6 * (d1.q + 2 * d2.q + 2 * d3.q + d4.q),
                    st.v + h / 6 * (d1.v + 2 * d2.v + 2 * d3.v + d4.v),
                    st.x + h / 6 * (d1.x + 2 * d2.x + 2 * d3.x + d4.x),
                )
                for st, d1, d2, d3, d4 in zip(states, k1, k2, k3, k4)
            ]
            g_prev = g
    _, taus, ys = f(t_final, states, int(topology.index_at(t_final)))
    record(t_final, states, taus, ys)
    x = [np.array([row[i] for row in rec["x"]]).reshape(len(rec["t"]), -1) for i in range(n)]
    state: dict[str, list[np.ndarray]] = {}
    for i, r in enumerate(robots):
        start = 0
        for name, size in controller.state_parts(r):
            state.setdefault(name, []).append(x[i][:, start : start + size])
            start += size
    return {
        "t": np.array(rec["t"]),
        "q": np.array(rec["q"]),
        "v": np.array(rec["v"]),
        "tau": np.array(rec["tau"]),
        "y": np.array(rec["y"]),
        "x": x,
        "state": state,
    }
