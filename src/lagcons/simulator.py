"""The network of robots under the dynamic-feedback controller, integrated with RK4.

The whole fleet's state is one flat vector

    x = [q (n*m), v (n*m), z (n*m), theta_hat (sum_i p_i)]

(robot-major inside each block), and :class:`NetworkDynamics` evaluates its
time derivative for a given graph. :func:`rk4_step` is one classical RK4
step; :func:`simulate` runs a whole scenario: no step straddles a switch (a
step that contains a switch instant is split there), delays are served from
an :class:`~lagcons.history.XiHistory`, and divergence raises
:class:`~lagcons.errors.SimulationDiverged` naming the time and the robot.
"""

from __future__ import annotations

import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np

from .controller import BoundGains, DynamicFeedbackConsensus
from .errors import (
    DelayError,
    DofMismatchError,
    InvalidArgumentError,
    ShapeError,
    SimulationDiverged,
    StepSizeError,
    TopologyError,
)
from .history import XiHistory
from .trajectory import Trajectory

__all__ = [
    "NetworkDynamics",
    "rk4_step",
    "simulate",
    "stability_step_limit",
    "RK4_STABILITY_CONSTANT",
]

#: RK4 is stable on the fast mode s' = -M^-1 K s for h < this * lambda_min(M) / lambda_max(K).
RK4_STABILITY_CONSTANT = 2.785

ExternalTorque = Callable[[float, int, np.ndarray, np.ndarray], Any]
Progress = bool | None | Callable[[float, float], None]


class NetworkDynamics:
    """The closed-loop network (equations (3)-(6) of the paper) as x' = f(t, x).

    Parameters
    ----------
    robots:
        The fleet (``lagcons.Robot``), all with the same dof m.
    gains:
        Gains bound to this fleet (:meth:`DynamicFeedbackConsensus.bind`).
    graphs:
        The possible graphs (``lagcons.Digraph``), indexed as in the topology.
    delays:
        (n, n) delays T_ij [s] or ``None``; with delays, :attr:`history` must
        hold xi up to the current step start before a stage is evaluated.
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` added to robot i's plant, or ``None``.

    After each call of :meth:`derivative`, :attr:`tau` (n, m) and :attr:`s`
    (n, m) hold that stage's control torques and s_i.
    """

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
        self.n = len(self.robots)
        self.m = int(self.robots[0].dof)
        self.p = [int(r.n_parameters) for r in self.robots]
        self.theta_offsets = np.concatenate([[0], np.cumsum(self.p)]).astype(int)
        self.size = 3 * self.n * self.m + int(self.theta_offsets[-1])
        self.gains = gains
        self.alpha = gains.alpha
        self.external_torque = external_torque
        self.delays = delays
        nm = self.n * self.m
        self._slices = (slice(0, nm), slice(nm, 2 * nm), slice(2 * nm, 3 * nm))
        self.tau = np.zeros((self.n, self.m))
        self.s = np.zeros((self.n, self.m))
        self._coupling = [self._prepare_graph(g) for g in graphs]
        self.history: XiHistory | None = None
        if delays is not None:
            self.history = XiHistory(
                self.n, self.m, float(np.max(delays)), initial_history=initial_history
            )
        self._K = gains.K
        self._Gamma = gains.Gamma
        self._regressors = [r._regressor_unchecked for r in self.robots]
        self._fds = [r._forward_dynamics_unchecked for r in self.robots]

    def _prepare_graph(self, graph: Any) -> dict[str, Any]:
        rows, cols, w = graph.edge_arrays()
        deg = np.zeros(self.n)
        np.add.at(deg, rows, w)
        prep: dict[str, Any] = {"rows": rows, "cols": cols, "w": w, "deg": deg}
        if self.n <= 48:
            lap = np.diag(deg)
            lap[rows, cols] -= w
            prep["laplacian"] = lap
            prep["dense"] = True
        else:
            from scipy.sparse import csr_matrix

            lap = csr_matrix((-w, (rows, cols)), shape=(self.n, self.n)).tolil()
            lap.setdiag(deg)
            prep["laplacian"] = lap.tocsr()
            prep["dense"] = False
        if self.delays is not None:
            from scipy.sparse import csr_matrix

            e = rows.shape[0]
            prep["edge_delay"] = np.asarray(self.delays[rows, cols], dtype=float)
            prep["delayed"] = prep["edge_delay"] > 0
            prep["sum_edges"] = csr_matrix((w, (rows, np.arange(e))), shape=(self.n, max(e, 1)))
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

    # -- the derivative --------------------------------------------------------
    def coupling(self, t: float, xi: np.ndarray, graph_index: int) -> np.ndarray:
        """sum_j w_ij [xi_i - xi_j(t - T_ij)] for every robot, shape (n, m)."""
        g = self._coupling[graph_index]
        if self.delays is None:
            return g["laplacian"] @ xi
        cols = g["cols"]
        src = xi[cols]
        delayed = g["delayed"]
        if delayed.any():
            assert self.history is not None
            src[delayed] = self.history.at_edges(t - g["edge_delay"][delayed], cols[delayed])
        return g["deg"][:, None] * xi - g["sum_edges"] @ src

    def derivative(
        self, t: float, x: np.ndarray, graph_index: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph_index`` active; fills :attr:`tau`, :attr:`s`."""
        dx = np.empty(self.size) if out is None else out
        q, v, z, theta = self.split(x)
        dq, dv, dz, dtheta = self.split(dx)
        dq[...] = v
        np.subtract(-self.alpha * v, self.coupling(t, v + self.alpha * q, graph_index), out=dz)
        s = self.s
        np.subtract(v, z, out=s)
        gains = self.gains
        tau = self.tau
        if gains.K_scalar is not None:
            np.multiply(-gains.K_scalar, s, out=tau)
        else:
            for i in range(self.n):
                np.dot(self._K[i], s[i], out=tau[i])
            np.negative(tau, out=tau)
        off = self.theta_offsets
        g_scalar = gains.Gamma_scalar
        ext = self.external_torque
        for i in range(self.n):
            Y = self._regressors[i](q[i], v[i], z[i], dz[i])
            th = theta[off[i] : off[i + 1]]
            tau[i] += Y @ th
            ys = Y.T @ s[i]
            if g_scalar is not None:
                np.multiply(-g_scalar, ys, out=dtheta[off[i] : off[i + 1]])
            else:
                dtheta[off[i] : off[i + 1]] = -(self._Gamma[i] @ ys)
            if ext is None:
                dv[i] = self._fds[i](q[i], v[i], tau[i])
            else:
                extra = np.asarray(ext(t, i, q[i].copy(), v[i].copy()), dtype=float)
                if extra.shape != (self.m,) or not np.all(np.isfinite(extra)):
                    raise InvalidArgumentError(
                        f"external_torque(t={t:.6g}, i={i}, ...) returned {extra!r}; "
                        f"expected a finite array of shape ({self.m},)",
                        value=extra,
                        valid=(self.m,),
                    )
                dv[i] = self._fds[i](q[i], v[i], tau[i] + extra)
        return dx

    def xi_dot(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """d xi / dt = v' + alpha v from a state and its derivative, shape (n, m)."""
        _, v, _, _ = self.split(x)
        _, dv, _, _ = self.split(dx)
        return dv + self.alpha * v


def rk4_step(
    dynamics: NetworkDynamics,
    t: float,
    x: np.ndarray,
    h: float,
    graph_index: int,
    k1: np.ndarray | None = None,
) -> np.ndarray:
    """One classical RK4 step of length h [s] from (t, x) with one graph active.

    ``k1`` may be given when f(t, x) was already evaluated.
    """
    f = dynamics.derivative
    if k1 is None:
        k1 = f(t, x, graph_index)
    half = 0.5 * h
    k2 = f(t + half, x + half * k1, graph_index)
    k3 = f(t + half, x + half * k2, graph_index)
    k4 = f(t + h, x + h * k3, graph_index)
    return x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def stability_step_limit(robots: Sequence[Any], gains: BoundGains) -> np.ndarray:
    """Per-robot estimate of the explicit RK4 step limit [s], shape (n,).

    h_max,i = 2.785 * lambda_min(M_i) / lambda_max(K_i), with lambda_min(M_i)
    estimated over the joint range (see ``Robot.mass_matrix_min_eigenvalue``).
    It bounds the fast mode s' = -M^-1 K s; other modes are slower for the
    usual gains.
    """
    lam_k = gains.K_max_eigenvalue()
    lam_m = np.array([float(r.mass_matrix_min_eigenvalue()) for r in robots])
    return RK4_STABILITY_CONSTANT * lam_m / lam_k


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


def _as_fleet_array(name: str, value: Any, n: int, m: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n, m):
        raise ShapeError(
            f"{name} has shape {arr.shape}; expected (n, m) = ({n}, {m}): one row per robot, "
            "one column per joint",
            value=arr.shape,
            valid=(n, m),
        )
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise InvalidArgumentError(
            f"{name}[{bad[0]}, {bad[1]}] is {arr[bad]}: values must be finite",
            value=arr[bad],
            valid="finite numbers",
        )
    return arr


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
    if len(theta_hat0) != n:
        raise ShapeError(
            f"theta_hat0 gives {len(theta_hat0)} estimates for {n} robots",
            value=len(theta_hat0),
            valid=n,
        )
    out = []
    for i, (th, r) in enumerate(zip(theta_hat0, robots)):
        arr = np.asarray(th, dtype=float)
        if arr.shape != (r.n_parameters,) or not np.all(np.isfinite(arr)):
            raise ShapeError(
                f"theta_hat0[{i}] has shape {arr.shape} (or non-finite entries); robot {i} "
                f"({r.name}) has {r.n_parameters} parameters",
                value=arr.shape,
                valid=(r.n_parameters,),
            )
        out.append(arr)
    return out


def _check_positive(name: str, value: Any) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        f = float("nan")
    if not math.isfinite(f) or f <= 0:
        raise InvalidArgumentError(
            f"{name} must be a positive finite number [s], got {value!r}",
            value=value,
            valid=f"{name} > 0",
        )
    return f


def _versions() -> dict[str, str]:
    import pinocchio

    from . import __version__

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


def _as_topology(topology: Any, n: int) -> Any:
    from .graph import Digraph
    from .topology import FixedTopology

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
            f"the topology has {topology.n} vertices but the fleet has {n} robots",
            value=topology.n,
            valid=n,
        )
    return topology


def simulate(
    robots: Sequence[Any],
    controller: DynamicFeedbackConsensus,
    topology: Any,
    q0: Any,
    *,
    v0: Any = None,
    t_final: float,
    dt: float,
    delays: Any = None,
    record_every: int = 1,
    external_torque: ExternalTorque | None = None,
    progress: Progress = None,
    z0: Any = None,
    theta_hat0: Any = None,
    initial_history: Callable[[float], np.ndarray] | None = None,
    step_check: Literal["error", "warn", "off"] = "error",
) -> Trajectory:
    """Simulate the fleet under the dynamic-feedback consensus controller.

    Parameters
    ----------
    robots:
        n robots (``lagcons.Robot``) with the same dof m; they may differ
        otherwise (different URDFs and parameter counts).
    controller:
        The gains (:class:`DynamicFeedbackConsensus`).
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
        robot i receives xi_j(t - T_ij). Positive delays must be >= dt.
    record_every:
        Record one step in ``record_every`` (and always the last).
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` torque added to robot i's plant.
    progress:
        ``None`` (a bar on stderr when it is a terminal), ``True``,
        ``False``, or a callable ``(t, t_final)``.
    z0, theta_hat0:
        Initial z (n, m) (default 0) and parameter estimates: ``None``
        (zeros, the paper's), ``"nominal"`` (each robot's nominal
        parameters) or one array (p_i,) per robot.
    initial_history:
        xi for t < 0 with delays: ``phi(t) -> (n, m)``; default the constant
        xi(0) = v0 + alpha q0.
    step_check:
        What to do when dt exceeds the estimated RK4 stability limit:
        ``"error"`` (raise :class:`StepSizeError`), ``"warn"``, ``"off"``.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationDiverged
        When the state becomes non-finite or explodes; names the time and robot.
    """
    robots = list(robots)
    m = _fleet_dofs(robots)
    n = len(robots)
    if not isinstance(controller, DynamicFeedbackConsensus):
        raise InvalidArgumentError(
            f"controller must be a DynamicFeedbackConsensus, got {type(controller).__name__}",
            value=controller,
            valid="DynamicFeedbackConsensus(alpha, K, Gamma)",
        )
    topology = _as_topology(topology, n)
    t_final = _check_positive("t_final", t_final)
    dt = _check_positive("dt", dt)
    if not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise InvalidArgumentError(
            f"record_every must be a positive integer, got {record_every!r}",
            value=record_every,
            valid="1, 2, 3, ...",
        )
    if step_check not in ("error", "warn", "off"):
        raise InvalidArgumentError(
            f"step_check={step_check!r}", value=step_check, valid="'error', 'warn' or 'off'"
        )
    q0a = _as_fleet_array("q0", q0, n, m)
    v0a = np.zeros((n, m)) if v0 is None else _as_fleet_array("v0", v0, n, m)
    z0a = np.zeros((n, m)) if z0 is None else _as_fleet_array("z0", z0, n, m)
    theta0 = _initial_theta(theta_hat0, robots)
    gains = controller.bind([r.dof for r in robots], [r.n_parameters for r in robots])

    delay_matrix = None
    if delays is not None:
        from .delays import validate_delays

        delay_matrix = np.array(validate_delays(delays, topology), dtype=float)
        positive = delay_matrix[delay_matrix > 0]
        if positive.size and positive.min() < dt * (1 - 1e-9):
            raise DelayError(
                f"the smallest positive delay ({positive.min():.6g} s) is shorter than dt "
                f"({dt:.6g} s): the delayed signal would be needed inside the current step",
                value=float(positive.min()),
                valid=f"delays of 0 or >= dt; choose dt <= {positive.min():.6g} s",
            )

    limits = stability_step_limit(robots, gains)
    if step_check != "off" and dt > limits.min():
        worst = int(np.argmin(limits))
        msg = (
            f"dt = {dt:.6g} s is above the estimated explicit RK4 stability limit "
            f"{limits[worst]:.4g} s of robot {worst} ({robots[worst].name}): "
            f"2.785 * lambda_min(M) / lambda_max(K). Choose dt <= {0.8 * limits[worst]:.3g} s"
        )
        if step_check == "error":
            raise StepSizeError(msg, value=dt, valid=f"dt <= {limits[worst]:.4g}")
        import warnings

        warnings.warn(msg, RuntimeWarning, stacklevel=2)

    dyn = NetworkDynamics(
        robots,
        gains,
        topology.graphs,
        delays=delay_matrix,
        external_torque=external_torque,
        initial_history=initial_history,
    )
    x = dyn.pack(q0a, v0a, z0a, theta0)

    n_steps = max(int(math.ceil(t_final / dt - 1e-9)), 1)
    switches = np.asarray(topology.switch_times(t_final), dtype=float)
    n_rec = n_steps // record_every + (1 if n_steps % record_every else 0) + 1
    rec = _Recorder(n_rec, n, m, dyn.p)
    callback = _progress_callback(progress, t_final)

    wall0 = _time.perf_counter()
    sw = 0  # next switch to consider
    tol = 1e-9 * dt
    g_prev: int | None = None
    t = 0.0
    hist = dyn.history
    if hist is not None:
        hist.start(dyn.xi(x))
    for k in range(n_steps):
        t = k * dt
        t_end = min((k + 1) * dt, t_final)
        # sub-steps split at the switch instants strictly inside (t, t_end)
        cuts = [t]
        while sw < switches.size and switches[sw] < t_end - tol:
            if switches[sw] > t + tol:
                cuts.append(float(switches[sw]))
            sw += 1
        cuts.append(t_end)
        for a, b in zip(cuts[:-1], cuts[1:]):
            g = int(topology.index_at(0.5 * (a + b)))
            if hist is not None and g_prev is not None and g != g_prev:
                # the left derivative at this switch instant, with the old graph
                d_left = dyn.xi_dot(x, dyn.derivative(a, x, g_prev))
            else:
                d_left = None
            k1 = dyn.derivative(a, x, g)
            if a == t and k % record_every == 0:
                rec.record(a, x, dyn, g, robots)
            if hist is not None:
                d_right = dyn.xi_dot(x, k1)
                hist.push(a, dyn.xi(x), d_right if d_left is None else d_left, d_right)
            x = rk4_step(dyn, a, x, b - a, g, k1=k1)
            g_prev = g
        if not (np.abs(x).max() < 1e10):
            _raise_diverged(dyn, x, t_end)
        if callback is not None:
            callback(t_end, t_final)
    # the final state
    g = int(topology.index_at(t_final))
    dyn.derivative(t_final, x, g)
    rec.record(t_final, x, dyn, g, robots)
    wall = _time.perf_counter() - wall0

    settings = {
        "controller": controller.to_dict(),
        "dt": dt,
        "t_final": t_final,
        "n_steps": n_steps,
        "record_every": int(record_every),
        "topology": topology.to_dict() if hasattr(topology, "to_dict") else repr(topology),
        "delays": None if delay_matrix is None else delay_matrix.tolist(),
        "robots": [getattr(r, "name", f"robot{i}") for i, r in enumerate(robots)],
        "step_limit": float(limits.min()),
        "theta_hat0": theta_hat0 if isinstance(theta_hat0, str) or theta_hat0 is None else "given",
        "wall_time": wall,
        "versions": _versions(),
    }
    return rec.finish(dyn, robots, topology, gains, settings)


def _raise_diverged(dyn: NetworkDynamics, x: np.ndarray, t: float) -> None:
    q, v, z, theta = dyn.split(x)
    for i in range(dyn.n):
        block = np.concatenate(
            [q[i], v[i], z[i], theta[dyn.theta_offsets[i] : dyn.theta_offsets[i + 1]]]
        )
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
    """Preallocated storage for the recorded samples."""

    def __init__(self, capacity: int, n: int, m: int, p: list[int]) -> None:
        self.k = 0
        self.t = np.empty(capacity)
        self.q = np.empty((capacity, n, m))
        self.v = np.empty((capacity, n, m))
        self.z = np.empty((capacity, n, m))
        self.s = np.empty((capacity, n, m))
        self.tau = np.empty((capacity, n, m))
        self.g = np.empty(capacity, dtype=np.int64)
        self.energy = np.empty((capacity, n))
        self.theta = np.empty((capacity, int(sum(p))))

    def record(self, t: float, x: np.ndarray, dyn: NetworkDynamics, g: int, robots: Any) -> None:
        k = self.k
        q, v, z, theta = dyn.split(x)
        self.t[k] = t
        self.q[k] = q
        self.v[k] = v
        self.z[k] = z
        self.s[k] = dyn.s
        self.tau[k] = dyn.tau
        self.g[k] = g
        self.theta[k] = theta
        for i, r in enumerate(robots):
            si = dyn.s[i]
            self.energy[k, i] = 0.5 * si @ (r.mass_matrix(q[i]) @ si)
        self.k = k + 1

    def finish(
        self,
        dyn: NetworkDynamics,
        robots: Any,
        topology: Any,
        gains: BoundGains,
        settings: dict[str, Any],
    ) -> Trajectory:
        k = self.k
        off = dyn.theta_offsets
        thetas = [self.theta[:k, off[i] : off[i + 1]].copy() for i in range(dyn.n)]
        theta_hat: Any = np.stack(thetas, axis=1) if len(set(dyn.p)) == 1 else thetas
        return Trajectory(
            t=self.t[:k].copy(),
            q=self.q[:k].copy(),
            v=self.v[:k].copy(),
            z=self.z[:k].copy(),
            s=self.s[:k].copy(),
            tau=self.tau[:k].copy(),
            theta_hat=theta_hat,
            graph_index=self.g[:k].copy(),
            graph_adjacency=np.stack([np.asarray(g.adjacency) for g in topology.graphs]),
            s_energy=self.energy[:k].copy(),
            theta_true=[np.array(r.parameters, dtype=float) for r in robots],
            gamma_inverse=list(gains.Gamma_inverse()),
            robot_names=[str(getattr(r, "name", f"robot{i}")) for i, r in enumerate(robots)],
            settings=settings,
        )
