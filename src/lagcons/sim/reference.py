"""A slow, per-robot reference implementation of the simulator.

It evaluates the paper's equations robot by robot and neighbour by neighbour
with the robots' public API (``Robot.regressor``, ``Robot.forward_dynamics``)
and the graphs' ``neighbors``/``adjacency``, keeps the delay history in plain
Python lists, and integrates with the same RK4 scheme, step splitting and
Hermite interpolation as :func:`lagcons.simulate`. It exists to test the
batched simulator (they agree to ~1e-12); do not use it for real runs.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any, TypedDict

import numpy as np

from ..control.dynamic_feedback import DynamicFeedbackConsensus

__all__ = ["simulate_reference", "ReferenceRun"]


class _RobotState:
    def __init__(self, q: np.ndarray, v: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
        self.q, self.v, self.z, self.theta = q, v, z, theta

    def plus(self, h: float, d: _RobotState) -> _RobotState:
        return _RobotState(
            self.q + h * d.q, self.v + h * d.v, self.z + h * d.z, self.theta + h * d.theta
        )


class ReferenceRun(TypedDict):
    """What :func:`simulate_reference` returns."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    theta_hat: list[np.ndarray]


def simulate_reference(
    robots: Sequence[Any],
    controller: DynamicFeedbackConsensus,
    topology: Any,
    q0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    v0: np.ndarray | None = None,
    delays: Any = None,
    theta_hat0: Sequence[np.ndarray] | None = None,
) -> ReferenceRun:
    """Per-robot reference run; returns ``{"t", "q", "v", "z", "theta_hat", "tau"}``.

    Arrays are (N, n, m) (theta_hat: list per robot of (N, p_i)), recorded at
    every step boundary and at t_final.
    """
    from ..network.delays import validate_delays
    from ..network.graph import Digraph
    from ..network.topology import FixedTopology

    if isinstance(topology, Digraph):
        topology = FixedTopology(topology)
    n = len(robots)
    m = robots[0].dof
    gains = controller.bind([r.dof for r in robots], [r.n_parameters for r in robots])
    alpha = gains.alpha
    T = None if delays is None else np.array(validate_delays(delays, topology), dtype=float)
    states = [
        _RobotState(
            np.array(q0[i], dtype=float),
            np.zeros(m) if v0 is None else np.array(v0[i], dtype=float),
            np.zeros(m),
            np.zeros(r.n_parameters) if theta_hat0 is None else np.array(theta_hat0[i], float),
        )
        for i, r in enumerate(robots)
    ]
    xi_initial = [st.v + alpha * st.q for st in states]  # the history before t = 0
    # per robot: times, xi, left and right derivatives of xi at step boundaries
    hist: list[list[Any]] = [[[], [], [], []] for _ in range(n)]

    def xi_of(st: _RobotState) -> np.ndarray:
        return st.v + alpha * st.q

    def delayed_xi(j: int, when: float) -> np.ndarray:
        times, xs, dls, drs = hist[j]
        if not times or when < times[0]:
            return xi_initial[j]
        if len(times) == 1:
            return xs[0]
        k = bisect.bisect_right(times, when) - 1
        k = min(max(k, 0), len(times) - 2)
        h = times[k + 1] - times[k]
        s = (when - times[k]) / h
        return (
            (2 * s**3 - 3 * s**2 + 1) * xs[k]
            + (s**3 - 2 * s**2 + s) * h * drs[k]
            + (-2 * s**3 + 3 * s**2) * xs[k + 1]
            + (s**3 - s**2) * h * dls[k + 1]
        )

    def f(t: float, sts: list[_RobotState], g: int) -> tuple[list[_RobotState], list[np.ndarray]]:
        graph = topology.graphs[g]
        W = np.asarray(graph.adjacency)
        out, taus = [], []
        for i, (r, st) in enumerate(zip(robots, sts)):
            coupling = np.zeros(m)
            for j in graph.neighbors(i):
                xj = xi_of(sts[j]) if T is None or T[i, j] == 0 else delayed_xi(j, t - T[i, j])
                coupling += W[i, j] * (xi_of(st) - xj)
            zdot = -alpha * st.v - coupling
            s = st.v - st.z
            Y = r.regressor(st.q, st.v, st.z, zdot)
            tau = -gains.K[i] @ s + Y @ st.theta
            thetadot = -gains.Gamma[i] @ (Y.T @ s)
            vdot = r.forward_dynamics(st.q, st.v, tau)
            out.append(_RobotState(st.v.copy(), vdot, zdot, thetadot))
            taus.append(tau)
        return out, taus

    rec: dict[str, list[Any]] = {"t": [], "q": [], "v": [], "z": [], "theta": [], "tau": []}

    def record(t: float, sts: list[_RobotState], taus: list[np.ndarray]) -> None:
        rec["t"].append(t)
        rec["q"].append([st.q.copy() for st in sts])
        rec["v"].append([st.v.copy() for st in sts])
        rec["z"].append([st.z.copy() for st in sts])
        rec["theta"].append([st.theta.copy() for st in sts])
        rec["tau"].append([tau.copy() for tau in taus])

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
            k1, taus = f(a, states, g)
            if a == t0:
                record(a, states, taus)
            if T is not None:
                if g_prev is not None and g != g_prev:
                    left, _ = f(a, states, g_prev)
                else:
                    left = k1
                for i, st in enumerate(states):
                    hist[i][0].append(a)
                    hist[i][1].append(xi_of(st))
                    hist[i][2].append(left[i].v + alpha * st.v)
                    hist[i][3].append(k1[i].v + alpha * st.v)
            h = b - a
            s2 = [st.plus(h / 2, d) for st, d in zip(states, k1)]
            k2, _ = f(a + h / 2, s2, g)
            s3 = [st.plus(h / 2, d) for st, d in zip(states, k2)]
            k3, _ = f(a + h / 2, s3, g)
            s4 = [st.plus(h, d) for st, d in zip(states, k3)]
            k4, _ = f(a + h, s4, g)
            states = [
                _RobotState(
                    st.q + h / 6 * (d1.q + 2 * d2.q + 2 * d3.q + d4.q),
                    st.v + h / 6 * (d1.v + 2 * d2.v + 2 * d3.v + d4.v),
                    st.z + h / 6 * (d1.z + 2 * d2.z + 2 * d3.z + d4.z),
                    st.theta + h / 6 * (d1.theta + 2 * d2.theta + 2 * d3.theta + d4.theta),
                )
                for st, d1, d2, d3, d4 in zip(states, k1, k2, k3, k4)
            ]
            g_prev = g
    _, taus = f(t_final, states, int(topology.index_at(t_final)))
    record(t_final, states, taus)
    return {
        "t": np.array(rec["t"]),
        "q": np.array(rec["q"]),
        "v": np.array(rec["v"]),
        "z": np.array(rec["z"]),
        "tau": np.array(rec["tau"]),
        "theta_hat": [np.array([row[i] for row in rec["theta"]]) for i in range(n)],
    }
