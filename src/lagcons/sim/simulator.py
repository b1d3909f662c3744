"""The network of robots under the dynamic-feedback controller, integrated with RK4.

The whole fleet's state is one flat vector

    x = [q (n*m), v (n*m), z (n*m), theta_hat (sum_i p_i)]

(robot-major inside each block), and :class:`NetworkDynamics` evaluates its
time derivative for a given graph. :func:`rk4_step` is one classical RK4
step; :func:`simulate` runs a whole scenario: no step straddles a switch (a
step that contains a switch instant is split there), delays are served from
an :class:`~lagcons.sim.history.XiHistory`, and divergence raises
:class:`~lagcons.errors.SimulationDiverged` naming the time and the robot.
"""

from __future__ import annotations

import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .._validation import is_integer, plural, positive_number, real_array
from ..control.dynamic_feedback import BoundGains, DynamicFeedbackConsensus
from ..control.protocol import Controller
from ..errors import (
    DelayError,
    DofMismatchError,
    InvalidArgumentError,
    ShapeError,
    SimulationDiverged,
    StepSizeError,
    TopologyError,
)
from ..models.robot import JointTermColumns
from .history import XiHistory
from .per_robot import PerRobotDynamics
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot
    from ..network.graph import Digraph
    from ..network.topology import Topology

__all__ = [
    "NetworkDynamics",
    "rk4_step",
    "simulate",
    "stability_step_limit",
    "RK4_STABILITY_CONSTANT",
    "MAX_STEPS",
    "MEMORY_FRACTION",
    "MAX_RECORD_BYTES",
    "MIN_DWELL_STEPS",
]

#: RK4 is stable on s' = -M^-1 K_eff s for h < this * lambda_min(M) / lambda_max(K_eff).
RK4_STABILITY_CONSTANT = 2.785

#: simulate refuses a run of more RK4 steps than this: at ~10 us per robot and step
#: (README, "What was measured") 1e10 steps of one robot take more than a day.
MAX_STEPS = 10**10
#: simulate refuses a run whose record (the Trajectory arrays) and delay history would
#: need more memory than MEMORY_FRACTION of the machine's available memory
#: (``MemAvailable`` in /proc/meminfo, when readable) ...
MEMORY_FRACTION = 0.5
#: ... or more than MAX_RECORD_BYTES (8 GiB) on any machine: a record that size is
#: already too big to save, plot or replay comfortably. Pass ``record_every`` to thin it.
MAX_RECORD_BYTES = 8 * 2**30
#: simulate refuses a topology whose switch instants can be closer than this many steps:
#: each switch cuts a step, so closer switches mean many RK4 sub-steps per step.
MIN_DWELL_STEPS = 1e-3

ExternalTorque = Callable[[float, int, np.ndarray, np.ndarray], Any]
Progress = bool | None | Callable[[float, float], None]


class NetworkDynamics:
    """The closed-loop network (equations (3)-(6) of the paper) as x' = f(t, x).

    The batched kernel of :class:`~lagcons.control.dynamic_feedback.DynamicFeedbackConsensus`:
    it evaluates, for the whole fleet at once, the per-robot law written (and tagged with
    its equation numbers) in ``DynamicFeedbackConsensus.signal`` / ``control``;
    ``tests/test_simulator.py`` holds the two equal
    (``test_per_robot_law_equals_the_batched_stage``,
    ``test_batched_kernel_equals_the_per_robot_protocol``).

    Parameters
    ----------
    robots:
        The fleet (``lagcons.Robot``), all with the same dof m; they may
        differ otherwise (URDFs, parameter counts, joint terms).
    gains:
        Gains bound to this fleet (:meth:`DynamicFeedbackConsensus.bind`).
    graphs:
        The possible graphs (``lagcons.Digraph``), indexed as in the topology.
    delays:
        (n, n) delays T_ij [s] or ``None``; with delays, :attr:`history` must
        hold xi up to the current step start before a stage is evaluated.
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` added to robot i's plant, or ``None``.
    initial_history:
        xi for t < 0 with delays, ``phi(t) -> (n, m)``; ``None``: constant xi(0).

    After each call of :meth:`derivative`, :attr:`tau` (n, m) and :attr:`s`
    (n, m) hold that stage's control torques and s_i (views of internal
    buffers, overwritten by the next call).

    How a stage is evaluated (all buffers preallocated): one (5, 3) product
    gives s, (v + z)/2, (v - z)/2, -alpha v and xi for the whole fleet; one
    product with a stacked matrix [I, -L_0, -L_1, ...] gives z' = -alpha v -
    coupling (delayed copies of xi, one per distinct delay value, are stacked
    under xi); robots that share a regressor layout form a group whose
    regressors Y_i fill one (n_g, m, p_full) buffer, on which Y theta and
    Y^T s are two batched products (theta_hat is scattered into the full
    columns and Y^T s gathered back with one flat index per group); what is
    left per robot is the three Pinocchio calls and one subtract, made through
    ``map`` (no Python frame per robot).
    """

    #: With more distinct delay values than this, delayed xi is interpolated per edge.
    MAX_DELAY_GROUPS = 8
    #: Use one ``pin.abaInParallel`` call (one thread) when every robot is the same model.
    USE_ABA_IN_PARALLEL = True

    def __init__(
        self,
        robots: Sequence[Any],
        gains: BoundGains,
        graphs: Sequence[Any],
        delays: np.ndarray | None = None,
        external_torque: ExternalTorque | None = None,
        initial_history: Callable[[float], np.ndarray] | None = None,
    ) -> None:
        self.robots = list(robots)
        n = self.n = len(self.robots)
        m = self.m = int(self.robots[0].dof)
        self.p = [int(r.n_parameters) for r in self.robots]
        self.theta_offsets = np.concatenate([[0], np.cumsum(self.p)]).astype(int)
        n_theta = int(self.theta_offsets[-1])
        nm = n * m
        self.size = 3 * nm + n_theta
        self.gains = gains
        self.alpha = gains.alpha
        self.external_torque = external_torque
        self.delays = delays
        self._slices = (slice(0, nm), slice(nm, 2 * nm), slice(2 * nm, 3 * nm))

        # delay groups: the distinct positive delays on the edges of any graph
        edge_delays: list[float] = []
        if delays is not None:
            for g in graphs:
                rows, cols, _ = g.edge_arrays()
                edge_delays.extend(np.asarray(delays[rows, cols], dtype=float).tolist())
        distinct = sorted({d for d in edge_delays if d > 0})
        self._per_edge = len(distinct) > self.MAX_DELAY_GROUPS
        self._delay_values = [] if self._per_edge else distinct
        n_delayed = len(self._delay_values)

        # the stage buffers: the state, and W = [s, hs, hd, -alpha v, xi, xi(t - d_1), ...]
        self._x = np.zeros(self.size)
        self._X3 = self._x[: 3 * nm].reshape(3, nm)
        self._W = np.zeros((5 + n_delayed, nm))
        a = self.alpha
        self._A = np.array(
            [[0, 1, -1], [0, 0.5, 0.5], [0, 0.5, -0.5], [0, -a, 0], [a, 1, 0]], dtype=float
        )
        self._W_lin = self._W[:5]
        self.s = self._W[0].reshape(n, m)
        self._hs = self._W[1].reshape(n, m)
        self._hd = self._W[2].reshape(n, m)
        self._neg_alpha_v = self._W[3].reshape(n, m)
        self._xi = self._W[4].reshape(n, m)
        self._zd_stack = self._W[3:].reshape((2 + n_delayed) * n, m)
        self._xi_delayed = [self._W[5 + k] for k in range(n_delayed)]
        self._delayed_at: tuple[int, float] | None = None  # (history generation, t) of those rows
        self._zd = np.zeros((n, m))
        self.tau = np.zeros((n, m))
        self._coupling = [self._prepare_graph(g) for g in graphs]
        self.history: XiHistory | None = None
        if delays is not None:
            self.history = XiHistory(n, m, float(np.max(delays)), initial_history=initial_history)

        # gains: a scalar, a diagonal per robot, or full matrices
        self._K_scalar = gains.K_scalar
        self._neg_K_diag: np.ndarray | None = None
        self._neg_K: np.ndarray | None = None
        if gains.K_scalar is None:
            K = np.stack(gains.K)
            if np.all(K == np.einsum("nij,ij->nij", K, np.eye(m))):
                self._neg_K_diag = -np.einsum("nii->ni", K).copy()
            else:
                self._neg_K = -K
        self._Gamma_scalar = gains.Gamma_scalar
        self._neg_Gamma_diag: np.ndarray | None = None
        self._neg_Gamma = None
        if gains.Gamma_scalar is None:
            if all(np.all(G == np.diag(np.diag(G))) for G in gains.Gamma):
                self._neg_Gamma_diag = -np.concatenate([np.diag(G) for G in gains.Gamma])
            else:
                from scipy.sparse import block_diag

                self._neg_Gamma = block_diag([-G for G in gains.Gamma], format="csr")
        self._ys_base = np.zeros(n_theta)

        # joint friction of the plant (D v + F_c tanh(v / v_f))
        self._D = np.array([r.damping for r in self.robots], dtype=float)
        self._Fc = np.array([r.coulomb_friction for r in self.robots], dtype=float)
        self._friction = bool(np.any(self._D != 0.0) or np.any(self._Fc != 0.0))
        self._inv_vf = np.array([[1.0 / r.friction_velocity] * m for r in self.robots])
        self._tau_eff = np.zeros((n, m))
        self._tmp = np.zeros((n, m))

        # groups of robots whose regressors stack, and the per-robot call arguments
        keyed: dict[tuple[Any, ...], list[int]] = {}
        for i, r in enumerate(self.robots):
            keyed.setdefault(_Group.key(r), []).append(i)
        self._groups = [
            _Group(members, self.robots, self.theta_offsets) for members in keyed.values()
        ]
        q = self._x[:nm].reshape(n, m)
        v = self._x[nm : 2 * nm].reshape(n, m)
        tau_in = self._tau_eff if (self._friction or external_torque is not None) else self.tau
        q_pin: list[np.ndarray] = [q[i] for i in range(n)]
        for grp in self._groups:
            zeros = np.zeros(m)
            for a_, i in enumerate(grp.members):
                r = self.robots[i]
                if grp.continuous:
                    q_pin[i] = grp.q_pin[a_]
                grp.args_g.append((r.model, r.data, q_pin[i], self._hs[i], self._zd[i]))
                grp.args_0.append((r.layout.model0, r.layout.data0, q_pin[i], self._hd[i], zeros))
                grp.out.append(grp.Y_body[a_])
        self._aba_args = [
            (r.model, r.data, q_pin[i], v[i], tau_in[i]) for i, r in enumerate(self.robots)
        ]
        self._out_views: dict[int, tuple[np.ndarray, ...]] = {}
        self._rk4_buffers = tuple(np.zeros(self.size) for _ in range(4))
        self._rk4_views = [
            (b[:nm], b[nm : 2 * nm], b[2 * nm : 3 * nm], b[3 * nm :]) for b in self._rk4_buffers
        ]
        self._energy_columns = tuple(zip(*[args[:3] for args in self._aba_args]))
        self._s_rows = [self.s[i] for i in range(n)]
        # the rotor term 0.5 armature s^2, where Pinocchio's kinetic energy leaves it out
        # (versions differ: checked once per robot with armature)
        armature = np.zeros((n, m))
        for i, r in enumerate(self.robots):
            if np.any(r.armature):
                q_test = r.to_pinocchio_q(np.zeros(m))
                ones = np.ones(m)
                links_only = _pin_kinetic_energy(r.model, r.data, q_test, ones)
                full = 0.5 * ones @ r.mass_matrix(np.zeros(m)) @ ones
                if abs(full - links_only) > 1e-9 * max(1.0, abs(full)):
                    armature[i] = r.armature
        self._armature = armature if np.any(armature) else None
        self._evaluate = self._build_kernel()

    def _prepare_graph(self, graph: Any) -> dict[str, Any]:
        """The stacked Laplacian [D - A_0, -A_1, ..., -A_D] of a graph (A_k: edges of delay d_k)."""
        n = self.n
        rows, cols, w = graph.edge_arrays()
        rows, cols, w = (np.asarray(rows), np.asarray(cols), np.asarray(w, dtype=float))
        deg = np.zeros(n)
        np.add.at(deg, rows, w)
        prep: dict[str, Any] = {"deg": deg}
        if self.delays is not None:
            edge_delay = np.asarray(self.delays[rows, cols], dtype=float)
        else:
            edge_delay = np.zeros(rows.shape[0])
        if self._per_edge:
            from scipy.sparse import csr_matrix

            e = rows.shape[0]
            prep["rows"], prep["cols"] = rows, cols
            prep["edge_delay"] = edge_delay
            prep["delayed"] = edge_delay > 0
            prep["sum_edges"] = csr_matrix((w, (rows, np.arange(e))), shape=(n, max(e, 1)))
            block = np.zeros(rows.shape[0], dtype=np.intp)
        else:
            lookup = {d: k + 1 for k, d in enumerate(self._delay_values)}
            block = np.array([lookup.get(float(d), 0) for d in edge_delay], dtype=np.intp)
        n_blocks = 1 + len(self._delay_values)
        stacked_rows = np.concatenate([np.arange(n), rows])
        stacked_cols = np.concatenate([np.arange(n), block * n + cols])
        values = np.concatenate([deg, -w])
        # z' = -alpha v - coupling = [I, -laplacian] @ [-alpha v; xi; xi(t - d_1); ...]
        zd_rows = np.concatenate([np.arange(n), stacked_rows])
        zd_cols = np.concatenate([np.arange(n), n + stacked_cols])
        zd_values = np.concatenate([np.ones(n), -values])
        shape = (n, (1 + n_blocks) * n)
        if n <= 48:
            lap = np.zeros(shape)
            np.add.at(lap, (zd_rows, zd_cols), zd_values)
            prep["dense"] = True
        else:
            from scipy.sparse import csr_matrix

            lap = csr_matrix((zd_values, (zd_rows, zd_cols)), shape=shape)
            lap.sum_duplicates()
            prep["dense"] = False
        prep["zd_matrix"] = lap
        return prep

    # -- views ---------------------------------------------------------------
    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views (q, v, z) of shape (n, m) and theta_hat (sum p_i,) into ``x``."""
        n, m = self.n, self.m
        a, b, c = self._slices
        return (
            x[a].reshape(n, m),
            x[b].reshape(n, m),
            x[c].reshape(n, m),
            x[c.stop :],
        )

    def pack(
        self, q: np.ndarray, v: np.ndarray, z: np.ndarray, theta: Sequence[np.ndarray]
    ) -> np.ndarray:
        """The flat state vector from per-block arrays."""
        return np.concatenate(
            [np.ravel(q), np.ravel(v), np.ravel(z), *[np.ravel(t) for t in theta]]
        ).astype(float)

    def xi(self, x: np.ndarray) -> np.ndarray:
        """xi = v + alpha q, shape (n, m): what each robot transmits."""
        q, v, _, _ = self.split(x)
        return v + self.alpha * q

    # -- the interface shared with PerRobotDynamics (what simulate uses) ---------------
    def signal_of(self, x: np.ndarray) -> np.ndarray:
        """The signal xi = v + alpha q (n, m) of state x."""
        return self.xi(x)

    @property
    def k(self) -> int:
        """Signal size: xi_i has m entries."""
        return self.m

    @property
    def y(self) -> np.ndarray:
        """The signal xi (n, m) of the last evaluated stage (a view, overwritten by the next)."""
        return self._xi

    @property
    def state_layout(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The controller state's parts: z (m per robot), then theta_hat (p_i)."""
        return (("z", (self.m,) * self.n), ("theta_hat", tuple(self.p)))

    @property
    def n_state(self) -> int:
        """Entries of the controllers' state: n m + sum p_i."""
        return self.size - 2 * self.n * self.m

    def controller_block(self, x: np.ndarray) -> np.ndarray:
        """z then theta_hat, a view into ``x``."""
        return x[2 * self.n * self.m :]

    def robot_state(self, x: np.ndarray, i: int) -> np.ndarray:
        """Robot i's (q_i, v_i, z_i, theta_hat_i), concatenated."""
        q, v, z, theta = self.split(x)
        th = theta[self.theta_offsets[i] : self.theta_offsets[i + 1]]
        return np.concatenate([q[i], v[i], z[i], th])

    def signal_rate_into(self, x: np.ndarray, dx: np.ndarray, out: np.ndarray) -> None:
        """xi' = v' + alpha v into ``out`` (n, m)."""
        nm = self.n * self.m
        np.multiply(x[nm : 2 * nm].reshape(self.n, self.m), self.alpha, out=out)
        out += dx[nm : 2 * nm].reshape(self.n, self.m)

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """s (n, m) and s^T M s / 2 (n,) of state x (after :meth:`derivative` of x)."""
        return {"s": self.s, "s_energy": self.s_energy(x)}

    # -- the derivative --------------------------------------------------------
    def coupling(self, t: float, xi: np.ndarray, graph_index: int) -> np.ndarray:
        """sum_j w_ij [xi_i - xi_j(t - T_ij)] for every robot, shape (n, m) (a new array)."""
        self._xi[...] = xi
        self._neg_alpha_v[...] = 0.0
        self._z_rate(t, graph_index)
        return -self._zd

    def _z_rate(self, t: float, graph_index: int) -> None:
        """z' = -alpha v - coupling into the stage buffer, from -alpha v and xi held in W."""
        g = self._coupling[graph_index]
        hist = self.history
        if self._delay_values:
            assert hist is not None
            # a recorded xi never changes, so a row already interpolated at this time is
            # kept: RK4's two midpoint stages share t, and so do a step's last stage and
            # the next step's first (2 interpolations per step instead of 4)
            key = (hist.generation, t)
            if key != self._delayed_at:
                for d, row in zip(self._delay_values, self._xi_delayed):
                    hist.interpolate_into(t - d, row)
                self._delayed_at = key
        zd = self._zd
        if self._per_edge:
            xi = self._xi
            cols = g["cols"]
            src = xi[cols]
            delayed = g["delayed"]
            if delayed.any():
                assert hist is not None
                src[delayed] = hist.at_edges(t - g["edge_delay"][delayed], cols[delayed])
            np.multiply(g["deg"][:, None], xi, out=zd)
            zd -= g["sum_edges"] @ src
            np.subtract(self._neg_alpha_v, zd, out=zd)
        elif g["dense"]:
            np.dot(g["zd_matrix"], self._zd_stack, out=zd)
        else:
            zd[...] = g["zd_matrix"] @ self._zd_stack

    def derivative(
        self, t: float, x: np.ndarray, graph_index: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph_index`` active; fills :attr:`tau`, :attr:`s`."""
        dx = np.empty(self.size) if out is None else out
        views = self._out_views.get(id(dx))
        if views is None or views[0] is not dx:
            nm = self.n * self.m
            views = (dx, dx[:nm], dx[nm : 2 * nm], dx[2 * nm : 3 * nm], dx[3 * nm :])
            if out is not None:
                if len(self._out_views) > 16:
                    self._out_views.clear()
                self._out_views[id(dx)] = views
        if x is not self._x:
            np.copyto(self._x, x)
        self._evaluate(t, graph_index, views[1], views[2], views[3], views[4])
        return dx

    def _build_kernel(self) -> Callable[..., None]:
        """The stage evaluation as a closure over the preallocated buffers (no attribute
        look-ups in the loop)."""
        n, m = self.n, self.m
        nm = n * m
        X, A, X3, W_lin = self._x, self._A, self._X3, self._W_lin
        v_flat = X[nm : 2 * nm]
        theta = X[3 * nm :]
        zd = self._zd
        zd_flat = zd.reshape(-1)
        s, tau = self.s, self.tau
        z_rate = self._z_rate
        zd_stack = self._zd_stack
        # without delays and with dense matrices, z' is one product (no method call)
        dense_direct = (
            [g["zd_matrix"] for g in self._coupling]
            if self.delays is None and all(g["dense"] for g in self._coupling)
            else None
        )
        reg, aba = _pin_regressor, _pin_aba
        np_dot, np_matmul, np_multiply, np_subtract = np.dot, np.matmul, np.multiply, np.subtract
        np_copyto, np_concatenate = np.copyto, np.concatenate
        k_scalar, neg_k_diag, neg_k = self._K_scalar, self._neg_K_diag, self._neg_K
        g_scalar, neg_g_diag, neg_g = self._Gamma_scalar, self._neg_Gamma_diag, self._neg_Gamma
        ys_base = self._ys_base
        friction = self._friction
        eff, tmp, inv_vf, Fc, D = self._tau_eff, self._tmp, self._inv_vf, self._Fc, self._D
        external = self.external_torque is not None
        add_external = self._add_external
        # per-robot calls as map() over columns of arguments: no Python frame per robot
        aba_columns = tuple(zip(*self._aba_args))
        # robots that are one and the same model: one abaInParallel call for the fleet (it
        # writes a into the transposed (m, n) view of dv; saves the per-call binding cost)
        first = self.robots[0]
        pool = None
        if self.USE_ABA_IN_PARALLEL and not first.layout.has_continuous:
            if all(r.model is first.model for r in self.robots):
                pool = pin.ModelPool(first.model, 1)
                aba_parallel = pin.abaInParallel
                q_t = X[:nm].reshape(n, m).T
                v_t = v_flat.reshape(n, m).T
                tau_t = (eff if (friction or external) else tau).T
        list_, map_ = list, map
        np_add = np.add
        s3_col, tau3_col = s[:, :, None], tau[:, :, None]
        plans = []
        for grp in self._groups:
            rows = grp.rows
            contiguous = isinstance(rows, slice)
            s_g = s[rows] if contiguous else None
            plans.append(
                (
                    grp,
                    (tuple(zip(*grp.args_g)), tuple(zip(*grp.args_0)), tuple(grp.out)),
                    rows,
                    s_g,
                    None if s_g is None else s_g[:, None, :],
                    tau[rows] if contiguous else None,
                    grp.Y_theta[:, :, 0],
                    theta[grp.theta_pos] if isinstance(grp.theta_pos, slice) else None,
                )
            )

        def evaluate(
            t: float,
            graph_index: int,
            dq: np.ndarray,
            dv: np.ndarray,
            dz: np.ndarray,
            dtheta: np.ndarray,
        ) -> None:
            np_dot(A, X3, out=W_lin)
            if dense_direct is not None:
                np_dot(dense_direct[graph_index], zd_stack, out=zd)
            else:
                z_rate(t, graph_index)
            if k_scalar is not None:
                np_multiply(s, -k_scalar, out=tau)
            elif neg_k_diag is not None:
                np_multiply(s, neg_k_diag, out=tau)
            else:
                assert neg_k is not None  # full K matrices: the only case left
                np_matmul(neg_k, s3_col, out=tau3_col)
            for grp, calls, rows, s_g, s_g3, tau_g, y_theta, theta_g in plans:
                if grp.continuous:
                    grp.fill_q_pin(X[:nm].reshape(n, m))
                columns_g, columns_0, outs = calls
                # Y_body = R_g(q, (v + z)/2, z') - R_0(q, (v - z)/2, 0)
                list_(map_(np_subtract, map_(reg, *columns_g), map_(reg, *columns_0), outs))
                if grp.has_terms:
                    grp.fill_terms(v_flat, zd_flat)
                if s_g3 is None:  # None exactly when s_g is (rows not a slice)
                    s_g = s[rows]
                    s_g3 = s_g[:, None, :]
                # tau = -K s + Y_full theta_full (theta_hat embedded in the full columns)
                grp.theta_full_flat[grp.full_pos] = (
                    theta_g if theta_g is not None else theta[grp.theta_pos]
                )
                np_matmul(grp.Y, grp.theta_full_col, out=grp.Y_theta)
                if tau_g is not None:
                    np_add(tau_g, y_theta, out=tau_g)
                else:
                    tau[rows] += y_theta
                np_matmul(s_g3, grp.Y, out=grp.Ys)
                ys_base[grp.theta_pos] = grp.Ys_flat[grp.full_pos]
            if g_scalar is not None:
                np_multiply(ys_base, -g_scalar, out=dtheta)
            elif neg_g_diag is not None:
                np_multiply(ys_base, neg_g_diag, out=dtheta)
            else:
                assert neg_g is not None  # full Gamma matrices: the only case left
                dtheta[...] = neg_g @ ys_base
            v = v_flat.reshape(n, m)
            if friction:
                np_multiply(v, inv_vf, out=eff)
                np.tanh(eff, out=eff)
                np_multiply(eff, Fc, out=eff)
                np_multiply(v, D, out=tmp)
                np.add(eff, tmp, out=eff)
                np_subtract(tau, eff, out=eff)
            elif external:
                np_copyto(eff, tau)
            if external:
                add_external(t, X)
            if pool is not None:
                aba_parallel(1, pool, q_t, v_t, tau_t, dv.reshape(n, m).T)
            else:
                np_concatenate(list_(map_(aba, *aba_columns)), out=dv)
            np_copyto(dq, v_flat)
            np_copyto(dz, zd_flat)

        return evaluate

    def _add_external(self, t: float, X: np.ndarray) -> None:
        q, v, _, _ = self.split(X)
        self._add_external_to(t, q, v, self._tau_eff)

    def _add_external_to(self, t: float, q: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """out[i] += external_torque(t, i, q_i, v_i) for every robot, each value checked."""
        ext = self.external_torque
        assert ext is not None
        m = self.m
        for i in range(self.n):
            extra = ext(t, i, q[i].copy(), v[i].copy())
            if not (
                type(extra) is np.ndarray
                and extra.dtype == np.float64
                and extra.shape == (m,)
                and np.isfinite(extra).all()
            ):
                extra = real_array(
                    extra,
                    f"external_torque(t={t:.6g}, i={i}, q, v)",
                    shape=(m,),
                    hint=": one torque per joint [N m]",
                )
            out[i] += extra

    def s_energy(self, x: np.ndarray) -> np.ndarray:
        """0.5 s_i^T M_i(q_i) s_i for each robot [J], shape (n,), with q from ``x`` and s from
        the last evaluated stage (:attr:`s`).

        It is the kinetic energy at velocity s (one Pinocchio call per robot), plus the
        rotor term 0.5 armature s^2 where Pinocchio's kinetic energy leaves it out.
        """
        if x is not self._x and not np.array_equal(x, self._x):
            np.copyto(self._x, x)
            nm = self.n * self.m
            for grp in self._groups:
                if grp.continuous:
                    grp.fill_q_pin(self._x[:nm].reshape(self.n, self.m))
        models, datas, q_pin = self._energy_columns
        energy = np.fromiter(
            map(_pin_kinetic_energy, models, datas, q_pin, self._s_rows), float, self.n
        )
        if self._armature is not None:
            energy += 0.5 * np.einsum("ni,ni->n", self._armature, self.s * self.s)
        return energy


_pin_regressor = pin.computeJointTorqueRegressor
_pin_aba = pin.aba
_pin_kinetic_energy = pin.computeKineticEnergy


def _as_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when ``idx`` is a contiguous increasing range (views instead of copies)."""
    idx = np.asarray(idx, dtype=np.intp)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class _Group:
    """Robots whose regressors stack into one (n_g, m, p_full) buffer.

    They share the full parameter count p_full, the body-parameter count and
    the coordinate layout (which joints are continuous); their models, base
    columns and joint terms may differ.
    """

    def __init__(self, members: list[int], robots: list[Any], theta_offsets: np.ndarray) -> None:
        first = robots[members[0]]
        m = int(first.dof)
        ng = len(members)
        self.members = members
        self.rows = _as_index(np.array(members))
        self.n_body = first.layout.n_body
        self.p_full = first.layout.p_full
        # pinocchio's body columns first (contiguous when there are no joint terms: a
        # subtract into a strided row block costs 2-3x more)
        p_full = self.p_full
        self.Y = np.zeros((ng, m, p_full))
        self.Y_body = self.Y[:, :, : self.n_body]
        self.Y_flat = self.Y.reshape(-1)
        self.theta_full = np.zeros((ng, p_full))
        self.theta_full_flat = self.theta_full.reshape(-1)
        self.theta_full_col = self.theta_full[:, :, None]
        self.Y_theta = np.zeros((ng, m, 1))
        self.Ys = np.zeros((ng, 1, p_full))
        self.Ys_flat = self.Ys.reshape(-1)
        self.args_g: list[tuple[Any, ...]] = []
        self.args_0: list[tuple[Any, ...]] = []
        self.out: list[np.ndarray] = []
        theta_idx, full_idx = [], []
        for a, i in enumerate(members):
            theta_idx.append(np.arange(theta_offsets[i], theta_offsets[i + 1]))
            full_idx.append(a * p_full + robots[i].layout.columns)
        self.theta_pos = _as_index(np.concatenate(theta_idx))
        self.full_pos = np.concatenate(full_idx).astype(np.intp)
        # the joint-term columns, assembled as Robot.regressor assembles its own
        self.terms = JointTermColumns.stacked(
            [(robots[i].layout, a * m * p_full, i * m) for a, i in enumerate(members)]
        )
        self.has_terms = self.p_full > self.n_body
        self.continuous = bool(first.layout.has_continuous)
        if self.continuous:
            self.q_pin = np.zeros((ng, int(first.model.nq)))
            lay = first.layout
            self._plain_q, self._plain_v = lay.plain_q, lay.plain_v
            self._cos_q, self._sin_q, self._cont_v = lay.cos_q, lay.sin_q, lay.cont_v

    @staticmethod
    def key(robot: Any) -> tuple[Any, ...]:
        """Robots with equal keys can share a group."""
        return robot.layout.group_key()

    def fill_q_pin(self, q: np.ndarray) -> None:
        """Pinocchio configurations of the members from joint positions q (n, m) of the fleet."""
        qg = q[self.rows]
        self.q_pin[:, self._plain_q] = qg[:, self._plain_v]
        angles = qg[:, self._cont_v]
        self.q_pin[:, self._cos_q] = np.cos(angles)
        self.q_pin[:, self._sin_q] = np.sin(angles)

    def fill_terms(self, v_flat: np.ndarray, zd_flat: np.ndarray) -> None:
        """Joint-term columns: v_j (damping), tanh(v_j / v_f) (Coulomb), zeta_dot_j (armature)."""
        self.terms.fill(self.Y_flat, v_flat, zd_flat)


def rk4_step(
    dynamics: NetworkDynamics | PerRobotDynamics,
    t: float,
    x: np.ndarray,
    h: float,
    graph_index: int,
    k1: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """One classical RK4 step of length h [s] from (t, x) with one graph active.

    ``k1`` may be given when f(t, x) was already evaluated; the new state is
    written into ``out`` (which must not be ``x``) when given, else returned new.
    The stages use buffers preallocated on ``dynamics``.
    """
    buffers = dynamics._rk4_buffers
    views = dynamics._rk4_views
    if k1 is None:
        k1 = dynamics.derivative(t, x, graph_index, out=buffers[0])
    compiled = getattr(dynamics, "compiled_rk4", None)
    if compiled is not None:  # the C++ kernel (sim/compiled.py): the same step
        return compiled(t, x, h, graph_index, k1, np.empty_like(x) if out is None else out)
    _, k2, k3, k4 = buffers
    evaluate = dynamics._evaluate  # the stage state is written straight into its buffer
    stage = dynamics._x
    half = 0.5 * h
    np.multiply(k1, half, out=stage)
    stage += x
    evaluate(t + half, graph_index, *views[1])
    np.multiply(k2, half, out=stage)
    stage += x
    evaluate(t + half, graph_index, *views[2])
    np.multiply(k3, h, out=stage)
    stage += x
    evaluate(t + h, graph_index, *views[3])
    # x + h/6 (k1 + 2 (k2 + k3) + k4), accumulated in k2
    k2 += k3
    k2 *= 2.0
    k2 += k1
    k2 += k4
    result = np.empty_like(x) if out is None else out
    np.multiply(k2, h / 6.0, out=result)
    result += x
    return result


def stability_step_limit(
    robots: Sequence[Robot], controller: Controller | BoundGains
) -> np.ndarray:
    """Per-robot estimate of the explicit RK4 step limit [s], shape (n,).

    h_max,i = 2.785 * lambda_min(M_i) / lambda_max(K_i + D_i + F_c,i / v_f,i): the
    fast mode is s' = -M^-1 (K + D + F_c / v_f) s, where K is the controller's
    velocity gain (``Controller.stiffness``: K_i for the adaptive designs, K_d,i for
    PD; or the ``K`` of bound gains), D the joint damping, and the smoothed Coulomb
    friction F_c tanh(v / v_f) acts near v = 0 like a damping of slope F_c / v_f
    (both diagonal). lambda_min(M_i) is estimated over the joint range (see
    ``Robot.mass_matrix_min_eigenvalue``); a robot object listed several times is
    sampled once. Other modes are slower for the usual gains.
    """
    if isinstance(controller, Controller):
        controller.bind(robots)  # the per-robot gains (idempotent)
    cache: dict[int, float] = {}
    lam_m = np.empty(len(robots))
    lam_k = np.empty(len(robots))
    for i, r in enumerate(robots):
        key = id(r)
        if key not in cache:
            cache[key] = float(r.mass_matrix_min_eigenvalue())
        lam_m[i] = cache[key]
        damping = np.asarray(r.damping, dtype=float)
        coulomb = np.asarray(r.coulomb_friction, dtype=float) / float(r.friction_velocity)
        if isinstance(controller, BoundGains):
            K = np.asarray(controller.K[i])
            lam_k[i] = np.linalg.eigvalsh(K + np.diag(damping + coulomb))[-1]
        else:
            # the gain and the (diagonal) joint terms: an upper bound of lambda_max of the sum
            lam_k[i] = float(controller.stiffness(i, r)) + float(np.max(damping + coulomb))
    with np.errstate(divide="ignore"):
        return np.where(
            lam_k > 0, RK4_STABILITY_CONSTANT * lam_m / np.maximum(lam_k, 1e-300), np.inf
        )


class _ProgressBar:
    """A one-line progress bar on stderr, redrawn at most 10 times a second."""

    def __init__(self, t_final: float) -> None:
        self.t_final = t_final
        self.last = 0.0
        self.start = _time.perf_counter()

    def __call__(self, t: float, t_final: float) -> None:
        now = _time.perf_counter()
        if now - self.last < 0.1 and t < t_final:
            return
        self.last = now
        frac = min(t / t_final, 1.0) if t_final > 0 else 1.0
        width = 30
        filled = int(round(width * frac))
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * frac:5.1f}%  "
            f"t = {t:7.3f} / {t_final:.3f} s  elapsed {elapsed:6.1f} s  eta {eta:6.1f} s"
        )
        if t >= t_final:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _progress_callback(progress: Progress, t_final: float) -> Callable[[float, float], None] | None:
    if progress is None:
        progress = sys.stderr.isatty()
    if progress is True:
        return _ProgressBar(t_final)
    if progress is False:
        return None
    if callable(progress):
        return progress
    raise InvalidArgumentError(
        f"progress must be None, True, False or a callable(t, t_final), got {progress!r}",
        value=progress,
        valid="None, True, False, or callable",
    )


def _as_fleet_array(name: str, value: Any, n: int, m: int, unit: str = "") -> np.ndarray:
    """A finite real (n, m) array: one row per robot, one column per joint."""
    return real_array(
        value,
        name,
        shape=(n, m),
        expected=f"(n, m) = ({n}, {m})",
        hint=f": one row per robot ({plural(n, 'robot')}), one column per joint ({m})",
        unit=unit,
    )


def _initial_theta(theta_hat0: Any, robots: Sequence[Any]) -> list[np.ndarray]:
    n = len(robots)
    if theta_hat0 is None:
        return [np.zeros(r.n_parameters) for r in robots]
    if isinstance(theta_hat0, str):
        if theta_hat0 != "nominal":
            raise InvalidArgumentError(
                f"theta_hat0={theta_hat0!r} is not understood",
                value=theta_hat0,
                valid="None (zeros), 'nominal', or one array (p_i,) per robot",
            )
        return [np.array(r.nominal_parameters, dtype=float) for r in robots]
    if not isinstance(theta_hat0, Sequence) and not (
        isinstance(theta_hat0, np.ndarray) and theta_hat0.ndim >= 1
    ):
        raise InvalidArgumentError(
            f"theta_hat0 = {theta_hat0!r} ({type(theta_hat0).__name__}) is not understood",
            value=theta_hat0,
            valid="None (zeros), 'nominal', or one array (p_i,) per robot",
        )
    if len(theta_hat0) != n:
        raise ShapeError(
            f"theta_hat0 gives {plural(len(theta_hat0), 'estimate')} for "
            f"{plural(n, 'robot')}: one array (p_i,) per robot",
            value=len(theta_hat0),
            valid=n,
        )
    out = []
    for i, (th, r) in enumerate(zip(theta_hat0, robots)):
        p = int(r.n_parameters)
        hint = f": robot {i} ({r.name}) has {plural(p, 'parameter')}"
        out.append(real_array(th, f"theta_hat0[{i}]", shape=(p,), hint=hint).copy())
    return out


def _versions() -> dict[str, str]:
    import pinocchio

    from .. import __version__

    return {"lagcons": __version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__}


def _fleet_dofs(robots: Sequence[Any]) -> int:
    if len(robots) == 0:
        raise InvalidArgumentError("the fleet is empty", value=[], valid="at least one robot")
    dofs = [int(r.dof) for r in robots]
    if len(set(dofs)) != 1:
        listing = ", ".join(f"{i}: {r.name} ({d})" for i, (r, d) in enumerate(zip(robots, dofs)))
        raise DofMismatchError(
            f"all robots must have the same number of joints to reach consensus; dofs are "
            f"{listing}",
            value=dofs,
            valid="equal dofs",
        )
    return dofs[0]


def _as_topology(topology: Any, n: int) -> Topology:
    from ..network.graph import Digraph
    from ..network.topology import FixedTopology

    if isinstance(topology, Digraph):
        topology = FixedTopology(topology)
    if not hasattr(topology, "index_at") or not hasattr(topology, "graphs"):
        raise TopologyError(
            f"topology must be a Digraph or a topology (FixedTopology, SwitchingTopology, "
            f"RandomSwitching), got {type(topology).__name__}",
            value=topology,
            valid="a lagcons topology",
        )
    if topology.n != n:
        raise TopologyError(
            f"the topology has {plural(topology.n, 'vertex', 'vertices')} but the fleet has "
            f"{plural(n, 'robot')}",
            value=topology.n,
            valid=n,
        )
    return topology


def simulate(
    robots: Sequence[Robot],
    controller: Controller,
    topology: Topology | Digraph,
    q0: npt.ArrayLike,
    *,
    v0: npt.ArrayLike | None = None,
    t_final: float,
    dt: float,
    delays: float | npt.ArrayLike | None = None,
    record_every: int = 1,
    external_torque: ExternalTorque | None = None,
    progress: Progress = None,
    z0: npt.ArrayLike | None = None,
    theta_hat0: str | Sequence[npt.ArrayLike] | None = None,
    initial_history: Callable[[float], np.ndarray] | None = None,
    step_check: Literal["error", "warn", "off"] = "error",
    batched: bool = True,
    backend: Literal["auto", "compiled", "numpy"] = "auto",
    threads: int | None = None,
) -> Trajectory:
    """Simulate the fleet under a consensus controller on a switching, delayed network.

    Parameters
    ----------
    robots:
        n robots (``lagcons.Robot``) with the same dof m; they may differ
        otherwise (different URDFs and parameter counts).
    controller:
        Any :class:`~lagcons.control.protocol.Controller`: the paper's
        :class:`DynamicFeedbackConsensus`, the baselines
        (``StaticFeedbackConsensus``, ``PDConsensus``) or your own.
    topology:
        A ``Digraph`` (fixed) or a topology (``FixedTopology``,
        ``SwitchingTopology``, ``RandomSwitching``) on n vertices.
    q0, v0:
        Initial joint positions and velocities, shape (n, m) [rad, rad/s];
        v0 defaults to zero.
    t_final, dt:
        Horizon and RK4 step [s]. A step that contains a switch instant is
        split there; the last step is shortened to end at t_final.
    delays:
        ``None``, a scalar T [s] on every edge, or an (n, n) matrix T_ij:
        robot i receives y_j(t - T_ij) (only the signal y is delayed).
        Positive delays must be >= dt.
    record_every:
        Record one step in ``record_every`` (and always the last).
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` torque added to robot i's plant.
    progress:
        ``None`` (a bar on stderr when it is a terminal), ``True``,
        ``False``, or a callable ``(t, t_final)``.
    z0, theta_hat0:
        The paper's controller only: initial z (n, m) (default 0) and parameter
        estimates: ``None`` (zeros, the paper's), ``"nominal"`` (each robot's
        nominal parameters) or one array (p_i,) per robot. Other controllers
        set their initial state themselves (``Controller.initial_state``).
    initial_history:
        y for t < 0 with delays: ``phi(t) -> (n, k)``; default the constant y(0).
    step_check:
        What to do when dt exceeds the estimated RK4 stability limit:
        ``"error"`` (raise :class:`StepSizeError`), ``"warn"``, ``"off"``.
    batched:
        Use the controller's batched fleet implementation when it has one (the
        paper's controller does); ``False`` runs the per-robot protocol methods
        (the definition; slower), which the tests hold equal.
    backend:
        Which implementation runs the paper's batched kernel: ``"compiled"`` (the
        C++ kernel, ``lagcons.sim.compiled``, with delays, initial history and
        external torque; an error when it is not built, or for another controller
        or ``batched=False``), ``"numpy"`` (the reference), or ``"auto"`` (compiled
        when it is built and the controller is the paper's, else numpy; a missing
        build is said once, as a ``CompiledKernelUnavailable`` warning).
    threads:
        The compiled kernel only: robots split across up to this many threads
        inside each stage (``None``: the machine's cores,
        ``lagcons.sim.compiled.default_threads()``), for fleets large enough
        (``CompiledNetworkDynamics.MIN_ROBOTS_PER_THREAD`` robots per thread). The
        threads claim robots one at a time and the caller never waits for a thread
        that has not started, so a busy core slows a run down little. The results
        are bit-identical for any count. ``settings["threads"]`` records the count
        used.

    Returns
    -------
    Trajectory
        With ``settings["controller"]`` (its kind and gains) and
        ``settings["path"]`` (``"batched"`` or ``"per_robot"``) and
        ``settings["backend"]`` (``"compiled"`` or ``"numpy"``: which ran).

    Raises
    ------
    SimulationDiverged
        When the state becomes non-finite or explodes; names the time and robot.
    """
    robots = list(robots)
    m = _fleet_dofs(robots)
    n = len(robots)
    _check_controller(controller)
    topology = _as_topology(topology, n)
    t_final = positive_number(t_final, "t_final", unit="s")
    dt = positive_number(dt, "dt", unit="s")
    _check_options(record_every, step_check, controller, z0, theta_hat0)
    q0a = _as_fleet_array("q0", q0, n, m, "rad or m")
    v0a = np.zeros((n, m)) if v0 is None else _as_fleet_array("v0", v0, n, m, "rad/s or m/s")
    controller.bind(robots)
    delay_matrix = _delay_matrix(delays, topology, dt)
    backend_used = _choose_backend(backend, controller, batched)
    if threads is not None and (not is_integer(threads, 1)):
        raise InvalidArgumentError(
            f"threads must be a positive integer or None (the machine's cores), got {threads!r}",
            value=threads,
            valid="None, 1, 2, ...",
        )

    # sizes first: refuse (with the numbers) what would take days or all the memory
    n_steps = _check_step_count(t_final, dt, n)
    _check_switching(topology, t_final, dt)
    switches = np.asarray(topology.switch_times(t_final), dtype=float)  # at most MAX_SWITCHES
    limits = _check_step_size(robots, controller, dt, step_check)

    dyn = _closed_loop(
        robots,
        controller,
        topology,
        delay_matrix,
        external_torque,
        initial_history,
        batched,
        backend_used,
        threads,
    )
    x = _initial_state(dyn, controller, robots, q0a, v0a, z0, theta_hat0)
    if dyn.history is not None:
        dyn.history.start(dyn.signal_of(x))  # y(0): the history before t = 0 by default
    # the first stage tells the size of the controller's outputs
    dyn.derivative(0.0, x, int(topology.index_at(0.0)))
    shapes = {name: tuple(np.shape(a))[1:] for name, a in dyn.outputs(x).items()}
    n_outputs = n * sum(math.prod(shape) for shape in shapes.values())
    _check_memory(
        _sample_bytes(n, m, dyn.k, dyn.n_state, n_outputs),
        n,
        dyn.k,
        n_steps,
        int(record_every),
        dt,
        t_final,
        None if delay_matrix is None else float(delay_matrix.max()),
        int(switches.size),
    )
    rec = _Recorder(_record_count(n_steps, record_every), dyn, shapes)

    wall0 = _time.perf_counter()
    x = _integrate(dyn, x, topology, switches, n_steps, dt, t_final, record_every, rec, progress)
    wall = _time.perf_counter() - wall0

    settings = {
        "controller": controller.to_dict(),
        "path": "batched" if isinstance(dyn, NetworkDynamics) else "per_robot",
        "backend": backend_used,
        "threads": int(getattr(dyn, "threads", 1)),
        "dt": dt,
        "t_final": t_final,
        "n_steps": n_steps,
        "record_every": int(record_every),
        "topology": topology.to_dict() if hasattr(topology, "to_dict") else repr(topology),
        "delays": None if delay_matrix is None else delay_matrix.tolist(),
        "robots": [getattr(r, "name", f"robot{i}") for i, r in enumerate(robots)],
        "step_limit": float(limits.min()),
        "theta_hat0": (
            theta_hat0 if isinstance(theta_hat0, str) or theta_hat0 is None else "given"
        ),
        "wall_time": wall,
        "versions": _versions(),
    }
    return rec.finish(dyn, robots, topology, controller.lyapunov_terms(robots), settings)


#: The compiled kernel runs at most this many steps per call (between calls the progress
#: bar moves; inside one, the kernel checks for signals every 16 steps).
COMPILED_CHUNK = 256

#: What simulate integrates: the paper's batched kernel or the per-robot loop.
ClosedLoop = NetworkDynamics | PerRobotDynamics


def _choose_backend(backend: Any, controller: Controller, batched: bool) -> str:
    """What runs ("compiled" or "numpy"), from the ``backend`` asked for and the run."""
    if backend not in ("auto", "compiled", "numpy"):
        raise InvalidArgumentError(
            f"backend={backend!r} is not one of 'auto', 'compiled', 'numpy'",
            value=backend,
            valid="'auto', 'compiled' or 'numpy'",
        )
    if backend == "numpy":
        return "numpy"
    lacks = []
    if not isinstance(controller, DynamicFeedbackConsensus):
        lacks.append(f"the compiled kernel runs only the paper's DynamicFeedbackConsensus, "
                     f"not {type(controller).__name__}")  # fmt: skip
    elif not batched:
        lacks.append("batched=False asks for the per-robot protocol loop")
    from .compiled import compiled_available, compiled_missing, warn_numpy_fallback

    if backend == "compiled":
        if not compiled_available():
            raise InvalidArgumentError(
                f"backend='compiled': {compiled_missing()}",
                value=backend,
                valid="backend='numpy' or 'auto'",
            )
        if lacks:
            raise InvalidArgumentError(
                "backend='compiled' cannot run this simulation: " + "; ".join(lacks),
                value=backend,
                valid="backend='numpy' or 'auto' (which then runs numpy)",
            )
        return "compiled"
    if lacks:
        return "numpy"
    if not compiled_available():
        warn_numpy_fallback()
        return "numpy"
    return "compiled"


def _check_controller(controller: Any) -> None:
    if not isinstance(controller, Controller):
        raise InvalidArgumentError(
            f"controller must be a lagcons.Controller (DynamicFeedbackConsensus, "
            f"StaticFeedbackConsensus, PDConsensus or a subclass of your own), got "
            f"{type(controller).__name__}",
            value=controller,
            valid="an instance of a lagcons.Controller subclass",
        )


def _check_options(
    record_every: Any, step_check: Any, controller: Controller, z0: Any, theta_hat0: Any
) -> None:
    if not is_integer(record_every, 1):
        raise InvalidArgumentError(
            f"record_every must be a positive integer, got {record_every!r}",
            value=record_every,
            valid="1, 2, 3, ...",
        )
    if step_check not in ("error", "warn", "off"):
        raise InvalidArgumentError(
            f"step_check={step_check!r}", value=step_check, valid="'error', 'warn' or 'off'"
        )
    if not isinstance(controller, DynamicFeedbackConsensus):
        for name, value in (("z0", z0), ("theta_hat0", theta_hat0)):
            if value is not None:
                raise InvalidArgumentError(
                    f"{name} is an option of the paper's controller (DynamicFeedbackConsensus); "
                    f"{type(controller).__name__} sets its initial state itself "
                    "(its initial_state method, or its own arguments)",
                    value=name,
                    valid=f"{name}=None",
                )


def _delay_matrix(delays: Any, topology: Topology, dt: float) -> np.ndarray | None:
    """The (n, n) delays T_ij [s], checked against the topology and the step."""
    if delays is None:
        return None
    from ..network.delays import validate_delays

    delay_matrix = np.array(validate_delays(delays, topology), dtype=float)
    positive = delay_matrix[delay_matrix > 0]
    if positive.size and positive.min() < dt * (1 - 1e-9):
        raise DelayError(
            f"the smallest positive delay ({positive.min():.6g} s) is shorter than dt "
            f"({dt:.6g} s): the delayed signal would be needed inside the current step",
            value=float(positive.min()),
            valid=f"delays of 0 or >= dt; choose dt <= {positive.min():.6g} s",
        )
    return delay_matrix


def _check_step_size(
    robots: Sequence[Robot], controller: Controller, dt: float, step_check: str
) -> np.ndarray:
    """The per-robot RK4 step limits; refuse (or warn about) a dt above the smallest."""
    limits = stability_step_limit(robots, controller)
    if step_check != "off" and dt > limits.min():
        worst = int(np.argmin(limits))
        msg = (
            f"dt = {dt:.6g} s is above the estimated explicit RK4 stability limit "
            f"{limits[worst]:.4g} s of robot {worst} ({robots[worst].name}): "
            f"2.785 * lambda_min(M) / lambda_max(K + D + F_c / v_f), K the controller's "
            f"velocity gain. Choose dt <= {0.8 * limits[worst]:.3g} s"
        )
        if step_check == "error":
            raise StepSizeError(msg, value=dt, valid=f"dt <= {limits[worst]:.4g}")
        import warnings

        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return limits


def _closed_loop(
    robots: Sequence[Robot],
    controller: Controller,
    topology: Topology,
    delays: np.ndarray | None,
    external_torque: ExternalTorque | None,
    initial_history: Callable[[float], np.ndarray] | None,
    batched: bool,
    backend: str = "numpy",
    threads: int | None = None,
) -> ClosedLoop:
    """The paper's batched kernel when the controller is the paper's (and ``batched``),
    compiled or numpy as ``backend`` says (:func:`_choose_backend`), else the per-robot
    loop of the protocol."""
    network: dict[str, Any] = dict(
        delays=delays, external_torque=external_torque, initial_history=initial_history
    )
    if backend == "compiled":
        from .compiled import CompiledNetworkDynamics

        assert isinstance(controller, DynamicFeedbackConsensus)
        gains = controller.bind(robots)
        return CompiledNetworkDynamics(
            robots, gains, topology.graphs, threads=threads, **network
        )  # fmt: skip
    if batched and isinstance(controller, DynamicFeedbackConsensus):
        return NetworkDynamics(robots, controller.bind(robots), topology.graphs, **network)
    return PerRobotDynamics(robots, controller, topology.graphs, **network)


def _initial_state(
    dyn: ClosedLoop,
    controller: Controller,
    robots: Sequence[Robot],
    q0: np.ndarray,
    v0: np.ndarray,
    z0: Any,
    theta_hat0: Any,
) -> np.ndarray:
    """The flat state at t = 0 (z0, theta_hat0: the paper's controller)."""
    n, m = dyn.n, dyn.m
    if isinstance(controller, DynamicFeedbackConsensus):
        z = np.zeros((n, m)) if z0 is None else _as_fleet_array("z0", z0, n, m, "rad/s or m/s")
        if theta_hat0 is None:  # the controller's own (zeros unless it was given one)
            theta = [controller.initial_state(i, r, q0[i], v0[i])[m:] for i, r in enumerate(robots)]
        else:
            theta = _initial_theta(theta_hat0, robots)
        x = np.concatenate([q0.ravel(), v0.ravel(), z.ravel(), *theta]).astype(float)
        if x.size != dyn.size:  # pragma: no cover - the layouts are built alike
            raise AssertionError("state layout mismatch")
        return x
    assert isinstance(dyn, PerRobotDynamics)
    return dyn.initial_state(q0, v0)


def _integrate(
    dyn: ClosedLoop,
    x: np.ndarray,
    topology: Topology,
    switches: np.ndarray,
    n_steps: int,
    dt: float,
    t_final: float,
    record_every: int,
    rec: _Recorder,
    progress: Progress,
) -> np.ndarray:
    """RK4 from t = 0 to t_final, steps split at switches, the signal history kept; the
    samples go to ``rec``; returns the final state."""
    callback = _progress_callback(progress, t_final)
    switch_list = [float(s) for s in switches]
    n_switches = len(switch_list)
    sw = 0  # next switch to consider
    tol = 1e-9 * dt
    g_prev: int | None = None
    g = int(topology.index_at(0.0))
    t = 0.0
    hist = dyn.history
    k1 = np.zeros(dyn.size)
    left = np.zeros(dyn.size)
    x_next = np.zeros(dyn.size)
    # the compiled kernel runs the steps between recording and switch instants in one call
    run = getattr(dyn, "compiled_run", None)
    # ... recording the samples too, into the recorder's arrays
    run_rec = getattr(dyn, "compiled_run_recording", None)
    # ... and keeps the delay history itself
    push = getattr(dyn, "compiled_push_history", None)
    step = 0
    while step < n_steps:
        t = step * dt
        t_end = min((step + 1) * dt, t_final)
        # sub-steps split at the switch instants strictly inside (t, t_end)
        cuts = None
        crossed = False
        while sw < n_switches and switch_list[sw] < t_end - tol:
            if switch_list[sw] > t + tol:
                if cuts is None:
                    cuts = [t]
                cuts.append(switch_list[sw])
            sw += 1
            crossed = True
        if cuts is None:
            intervals: Any = ((t, t_end),)
        else:
            cuts.append(t_end)
            intervals = zip(cuts[:-1], cuts[1:])
        for a, b in intervals:
            if crossed or g_prev is None:
                # the graph is constant between switch instants: look it up only after one
                g = int(topology.index_at(0.5 * (a + b)))
                crossed = cuts is not None
            switched = hist is not None and g_prev is not None and g != g_prev
            if switched:
                # the left derivative at this switch instant, with the old graph
                assert g_prev is not None
                dyn.derivative(a, x, g_prev, out=left)
            dyn.derivative(a, x, g, out=k1)
            if a == t and step % record_every == 0:
                rec.record(a, x, dyn, g)
            if push is not None and hist is not None:
                push(a, k1, left if switched else None)
            elif hist is not None:
                # y(a) is in the stage buffer; its one-sided rates from k1 (and the left one)
                y, dl, dr = hist.next_slot(a)
                np.copyto(y, dyn.y)
                dyn.signal_rate_into(x, k1, dr)
                if switched:
                    dyn.signal_rate_into(x, left, dl)
                else:
                    np.copyto(dl, dr)
            rk4_step(dyn, a, x, b - a, g, k1=k1, out=x_next)
            x, x_next = x_next, x
            g_prev = g
        # min/max are plain reductions (np.dot would wake BLAS threads on large fleets)
        if not (-1e10 < x.min() and x.max() < 1e10) and not (np.abs(x).max() < 1e10):
            _raise_diverged(dyn, x, t_end)
        if callback is not None:
            callback(t_end, t_final)
        step += 1
        if run is not None and step < n_steps:
            every = None if run_rec is not None else record_every
            stop = _free_steps(step, n_steps, every, dt, t_final, tol, switch_list, sw)
            stop = min(stop, step + COMPILED_CHUNK)  # the progress bar moves
            if stop > step:
                assert g_prev is not None
                if run_rec is not None:
                    done = run_rec(x, step, stop, dt, t_final, g, record_every, rec)
                else:
                    done = run(x, step, stop, dt, t_final, g)
                step += done
                t_end = min(step * dt, t_final)
                if not (-1e10 < x.min() and x.max() < 1e10) and not (np.abs(x).max() < 1e10):
                    _raise_diverged(dyn, x, t_end)
                if callback is not None:
                    callback(t_end, t_final)
    # the final state
    g = int(topology.index_at(t_final))
    dyn.derivative(t_final, x, g)
    rec.record(t_final, x, dyn, g)
    return x


def _free_steps(
    step: int,
    n_steps: int,
    record_every: int | None,
    dt: float,
    t_final: float,
    tol: float,
    switch_list: list[float],
    sw: int,
) -> int:
    """The end of the run of steps from ``step`` that neither record a sample (at the
    start; ``record_every`` None: recording does not cut) nor meet a switch instant (one
    not yet consumed, the ``sw``-th, at most ``tol`` before their end): those the
    compiled kernel runs in one call."""
    stop = n_steps
    if record_every is not None:
        stop = min(n_steps, -(-step // record_every) * record_every)
    if sw < len(switch_list) and stop > step:
        s_next = switch_list[sw]
        # steps k with min((k + 1) dt, t_final) < s_next - tol + tol: the Python loop's test
        k = step
        while k < stop and not (s_next < min((k + 1) * dt, t_final) - tol):
            k += 1
            if k - step > 64:  # far from the switch: jump close to it, then walk
                guess = int((s_next + tol) / dt) - 2
                if guess > k:
                    k = min(guess, stop)
        stop = k
    return stop


def _record_count(n_steps: int, record_every: int) -> int:
    """Samples recorded: one step in record_every, plus the final state."""
    return n_steps // record_every + (1 if n_steps % record_every else 0) + 1


def _sample_bytes(n: int, m: int, k: int, n_state: int, n_outputs: int) -> int:
    """Bytes of one recorded sample: t, q, v, tau, y (n k), the controller state x
    (n_state), the graph index and the controller's outputs (n_outputs floats)."""
    return 8 * (1 + 3 * n * m + n * k + n_state + 1 + n_outputs)


def _history_bytes(
    n: int, m: int, max_delay: float | None, dt: float, t_final: float | None = None
) -> int:
    """An estimate of the delay history's buffer: 3 rows of n m floats per sample held, for
    ``max_delay / dt`` samples (no more than the run has: ``t_final / dt``, a delay longer
    than the run reaches only the initial history), up to twice that as the buffer
    doubles while it fills."""
    if not max_delay:
        return 0
    span = max_delay if t_final is None else min(max_delay, t_final)
    return 2 * 3 * 8 * n * m * (math.ceil(span / dt) + 2)


def _format_bytes(count: float) -> str:
    return f"{count / 1e9:.3g} GB" if count >= 1e9 else f"{count / 1e6:.3g} MB"


def _available_memory() -> int | None:
    """``MemAvailable`` of /proc/meminfo [bytes], or None where it cannot be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _memory_limit() -> tuple[float, str]:
    """The most bytes a run may record, and why (for the message)."""
    available = _available_memory()
    cap = float(MAX_RECORD_BYTES)
    if available is not None and MEMORY_FRACTION * available < cap:
        share = f"{MEMORY_FRACTION:.0%} of the {_format_bytes(available)} of memory available"
        return MEMORY_FRACTION * available, share
    return cap, "the cap lagcons.sim.simulator.MAX_RECORD_BYTES"


def _check_step_count(t_final: float, dt: float, n: int) -> int:
    """The number of RK4 steps, refusing more than MAX_STEPS (before any allocation)."""
    ratio = t_final / dt
    if not ratio <= MAX_STEPS:
        days = ratio * n * 1e-5 / 86400
        raise InvalidArgumentError(
            f"t_final / dt = {t_final:g} s / {dt:g} s = {ratio:.3g} RK4 steps, more than "
            f"MAX_STEPS = {MAX_STEPS:.0e} (at ~10 us per robot and step, about {days:.3g} days "
            f"for {plural(n, 'robot')}); use t_final <= {MAX_STEPS * dt:.4g} s or a larger dt",
            value=ratio,
            valid=f"t_final / dt <= {MAX_STEPS:.0e}",
        )
    return max(int(math.ceil(ratio - 1e-9)), 1)


def _check_switching(topology: Any, t_final: float, dt: float) -> None:
    """Refuse switch instants closer than MIN_DWELL_STEPS * dt (they would split every step)."""
    min_dwell = getattr(topology, "min_dwell", None)
    if min_dwell is None:
        return
    dwell = float(min_dwell(t_final))
    floor = MIN_DWELL_STEPS * dt
    if dwell < floor:
        count = int(topology.max_switches(t_final))
        raise TopologyError(
            f"{topology.describe()}: switch instants can be {dwell:.3g} s apart, less than "
            f"{MIN_DWELL_STEPS:g} of the step dt = {dt:g} s: up to "
            f"{plural(count, 'switch', 'switches')} before t_final = {t_final:g} s, each "
            f"cutting an RK4 step. Switch at most every {floor:.3g} s (a period or T_D >= "
            f"{floor:.3g} s; the paper's is 0.05 s)",
            value=dwell,
            valid=f"switch instants at least {floor:.3g} s apart",
        )


def _check_memory(
    sample: int,
    n: int,
    k: int,
    n_steps: int,
    record_every: int,
    dt: float,
    t_final: float,
    max_delay: float | None,
    n_switches: int,
) -> None:
    """Refuse a run whose record would exceed the memory limit, suggesting what would fit."""
    history = _history_bytes(n, k, max_delay, dt, t_final)
    switch_list = 40 * n_switches  # an array and a list of Python floats
    fixed = history + switch_list
    samples = _record_count(n_steps, record_every)
    total = samples * sample + fixed
    limit, why = _memory_limit()
    if total <= limit:
        return
    fits = int((limit - fixed) // sample)  # samples that fit
    parts = f"{samples:,} samples of {sample} B"
    if history:
        parts += f" + {_format_bytes(history)} of delay history"
    if switch_list:
        parts += f" + {_format_bytes(switch_list)} for {n_switches:,} switch instants"
    if fits >= 2:
        every = max(math.ceil(n_steps / (fits - 1)), record_every + 1)
        t_fit = (fits - 1) * record_every * dt
        hint = (
            f"pass record_every = {every} (or more) to record fewer samples, or use "
            f"t_final <= {t_fit:.4g} s"
        )
    else:
        hint = "even 2 samples do not fit: use shorter delays, a larger dt or fewer robots"
    raise InvalidArgumentError(
        f"this run would record about {_format_bytes(total)} ({parts}) over "
        f"t_final = {t_final:g} s, more than the limit of {_format_bytes(limit)} ({why}); " + hint,
        value=total,
        valid=f"at most {_format_bytes(limit)}",
    )


def _raise_diverged(dyn: ClosedLoop, x: np.ndarray, t: float) -> None:
    for i in range(dyn.n):
        block = dyn.robot_state(x, i)
        if not (np.abs(block).max() < 1e10):
            raise SimulationDiverged(
                f"the simulation diverged at t = {t:.6g} s: robot {i} "
                f"({getattr(dyn.robots[i], 'name', '')}) has non-finite or exploding state "
                f"(max |x| = {np.abs(block).max():.3g}). Reduce dt or the gains.",
                time=t,
                robot=i,
                value=float(np.abs(block).max()),
            )
    raise SimulationDiverged(
        f"the simulation diverged at t = {t:.6g} s", time=t, robot=None
    )  # pragma: no cover


class _Recorder:
    """Preallocated storage for the recorded samples (sized by :func:`_sample_bytes`)."""

    def __init__(
        self, capacity: int, dyn: ClosedLoop, output_shapes: dict[str, tuple[int, ...]]
    ) -> None:
        n, m, k = dyn.n, dyn.m, dyn.k
        self.k = 0
        self.t = np.empty(capacity)
        self.q = np.empty((capacity, n, m))
        self.v = np.empty((capacity, n, m))
        self.tau = np.empty((capacity, n, m))
        self.y = np.empty((capacity, n, k))
        self.x = np.empty((capacity, dyn.n_state))
        self.g = np.empty(capacity, dtype=np.int64)
        self.outputs = {
            name: np.empty((capacity, n, *shape)) for name, shape in output_shapes.items()
        }

    def record(self, t: float, x: np.ndarray, dyn: ClosedLoop, g: int) -> None:
        """Store the sample at time t [s]; dyn's last stage must be that of state x."""
        k = self.k
        nm = dyn.n * dyn.m
        self.t[k] = t
        self.q[k] = x[:nm].reshape(dyn.n, dyn.m)
        self.v[k] = x[nm : 2 * nm].reshape(dyn.n, dyn.m)
        self.tau[k] = dyn.tau
        self.y[k] = dyn.y
        self.x[k] = dyn.controller_block(x)
        self.g[k] = g
        if self.outputs:
            for name, value in dyn.outputs(x).items():
                self.outputs[name][k] = value
        self.k = k + 1

    def finish(
        self,
        dyn: ClosedLoop,
        robots: Sequence[Any],
        topology: Any,
        lyapunov_terms: tuple[list[np.ndarray], list[np.ndarray]] | None,
        settings: dict[str, Any],
    ) -> Trajectory:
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
            state_layout=dyn.state_layout,
            graph_index=take(self.g),
            graph_adjacency=np.stack([np.asarray(g.adjacency) for g in topology.graphs]),
            robot_names=[str(getattr(r, "name", f"robot{i}")) for i, r in enumerate(robots)],
            outputs={name: take(a) for name, a in self.outputs.items()},
            theta_true=None if lyapunov_terms is None else lyapunov_terms[0],
            gamma_inverse=None if lyapunov_terms is None else lyapunov_terms[1],
            settings=settings,
        )
