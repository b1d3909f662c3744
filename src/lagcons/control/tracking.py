"""Distributed adaptive tracking of a moving leader (Mei, Ren and Ma, 2011).

J. Mei, W. Ren, G. Ma, "Distributed coordinated tracking with a dynamic leader for
multiple Euler-Lagrange systems", IEEE Trans. Automatic Control 56(6), 2011. Each
robot estimates the leader's velocity with a distributed sliding-mode estimator and
builds a Slotine-Li reference velocity on it. Robot i sends
y_i = (q_i - b_i, v_i - b_i', v_hat_i) (k = 3m; b_i the formation offset, 0 without
one); a leader sends (q_0, q_0', q_0'). With the disagreement
e_i = sum_j w_ij [y_i - y_j] over the robots and the leader (:mod:`lagcons.network.leader`),
split into (e_q, e_v, e_w):

    v_hat_i'     = -beta sat(e_w / epsilon)        (the sliding-mode estimate of q_0')
    q_r'         = b_i' + v_hat_i - alpha e_q
    q_r''        = b_i'' + v_hat_i' - alpha e_v
    s_i          = v_i - q_r'
    tau_i        = -K_i s_i + Y_i(q_i, v_i, q_r', q_r'') theta_hat_i
    theta_hat_i' = -Gamma_i Y_i^T s_i

``sat`` is sign(.) with ``boundary_layer`` epsilon = 0 (the published law) and the
saturation min(1, max(-1, x / epsilon)) with epsilon > 0 (a boundary layer).

**Assumptions** (Mei, Ren and Ma's theorem; :meth:`DistributedTracking.check_network`
checks what it can before a run):

1. a leader, heard by every robot through the graph (refused otherwise, by
   :func:`lagcons.simulate`);
2. the leader's acceleration is bounded and beta exceeds the bound,
   beta > sup_t |q_0,c''(t)| for every joint c (refused when the motion declares a
   bound that beta does not exceed; warned when it declares none);
3. a fixed, undirected graph among the robots (w_ij = w_ji) and no communication
   delays (warned, :class:`~lagcons.errors.AssumptionWarning`: the law runs, without
   the guarantee).

Under them v_hat_i reaches q_0' in finite time and q_i - b_i -> q_0 with q_i' - b_i' ->
q_0': zero steady error for any bounded-acceleration leader. The boundary layer trades
that for smoothness: inside it the estimator is linear, a leader at constant velocity is
still tracked with zero steady error (its fixed point has e_w = 0), an accelerating one
with an error of order epsilon / beta times its acceleration. Without it (epsilon = 0)
the estimate chatters by about beta dt in a simulation of step dt, and q_r'' with it,
so the torque chatters by about M beta: the reason for the boundary layer.

The per-robot methods here are the definition; the fleet form is
:mod:`lagcons.loops.laws.tracking` (numpy; no compiled form yet).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._validation import positive_number
from ..errors import AssumptionWarning, ControllerError
from ..motions import Motion
from .adaptive import AdaptiveConsensus
from .estimates import ThetaHat0, initial_theta_hat
from .formation import Offsets, as_offsets
from .gains import Gain, gain_repr
from .protocol import StatePart

if TYPE_CHECKING:  # pragma: no cover
    from ..loops.protocol import LoopSpec
    from ..models.robot import Robot

__all__ = ["DistributedTracking", "saturate", "check_tracking_network"]


def saturate(x: np.ndarray, epsilon: float) -> np.ndarray:
    """sign(x) when epsilon = 0, else the boundary layer clip(x / epsilon, -1, 1)."""
    if epsilon == 0.0:
        return np.sign(x)
    return np.clip(x / epsilon, -1.0, 1.0)


class DistributedTracking(AdaptiveConsensus):
    """Mei, Ren and Ma's adaptive tracking of a moving leader (module docstring).

    Parameters
    ----------
    alpha:
        Gain of the reference velocity [1/s], > 0.
    K, Gamma, theta_hat0:
        As :class:`lagcons.StaticFeedbackConsensus` (feedback gain [N m s/rad],
        adaptation gain, initial estimates).
    beta:
        The estimator's sliding-mode gain [rad/s^2]: it must exceed the leader's
        acceleration bound, sup_t |q_0''|, on every joint.
    boundary_layer:
        epsilon >= 0 [rad/s]: 0 is the published sign function; > 0 a saturation of
        that width (less chattering, an error of order epsilon for an accelerating
        leader).
    offsets:
        Formation offsets b_i (an (n, m) array [rad] or one Motion per robot;
        :class:`~lagcons.control.formation.Offsets`), or None.

    Signal (q_i - b_i, v_i - b_i', v_hat_i) (k = 3m); state (v_hat_i (m), theta_hat_i (p_i)),
    v_hat_i(0) = 0.
    """

    kind = "distributed_tracking"
    allow_zero_gamma = True  # Gamma = 0: the same law with fixed estimates (a known model)

    def __init__(
        self,
        alpha: float,
        K: Gain,
        Gamma: Gain,
        beta: float,
        *,
        boundary_layer: float = 0.0,
        theta_hat0: ThetaHat0 = None,
        offsets: Offsets | npt.ArrayLike | Sequence[Motion] | None = None,
    ) -> None:
        super().__init__(alpha, K, Gamma, theta_hat0)
        self.beta = positive_number(beta, "beta", unit="rad/s^2", error=ControllerError)
        self.boundary_layer = positive_number(
            boundary_layer, "boundary_layer", unit="rad/s", error=ControllerError, allow_zero=True
        )
        self.offsets = as_offsets(offsets)
        #: (beta / epsilon) rho(H): the estimator's fastest rate inside the boundary layer
        #: [1/s] on the run's graphs (set by check_network)
        self._estimator_rate = 0.0

    def __repr__(self) -> str:
        return (
            f"DistributedTracking(alpha={self.alpha}, K={gain_repr(self.K)}, "
            f"Gamma={gain_repr(self.Gamma)}, beta={self.beta}, "
            f"boundary_layer={self.boundary_layer})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Kind, gains, beta, the boundary layer and the offsets."""
        out = super().to_dict()
        out.update(beta=self.beta, boundary_layer=self.boundary_layer)
        out["offsets"] = None if self.offsets is None else self.offsets.to_dict()
        return out

    def bind(self, robots: Sequence[Robot]) -> None:
        """Expand the gains and check the offsets against the fleet."""
        self._bind_gains(
            [int(r.dof) for r in robots], [int(r.n_parameters) for r in robots], robots
        )
        if self.offsets is not None:
            self.offsets.check(len(robots), int(robots[0].dof), "the joints")

    def check_network(self, spec: LoopSpec) -> None:
        """The assumptions of the module docstring: refuse what makes a run meaningless
        (no leader; beta at or below the leader's declared acceleration bound), warn what
        voids the guarantee (a directed or switching graph, delays, no declared bound)."""
        check_tracking_network(spec, self.beta, type(self).__name__)
        if self.boundary_layer == 0.0:
            warnings.warn(
                f"{type(self).__name__}(boundary_layer=0): the sign function switches at the "
                "integration step, so the estimate and q_r'' chatter there and, with "
                "adaptation, the estimates can drift (the theorem is about continuous-time "
                "sliding); a boundary layer > 0 avoids it",
                AssumptionWarning,
                stacklevel=4,
            )
        self._estimator_rate = (
            0.0
            if self.boundary_layer == 0.0
            else self.beta / self.boundary_layer * graph_radius(spec)
        )

    def stiffness(self, i: int, robot: Robot) -> float:
        """For the RK4 step check: the larger of lambda_max(K_i) and the estimator's
        equivalent, lambda_min(M_i) (beta / epsilon) rho(H) (inside the boundary layer the
        estimator is v_hat' = -(beta / epsilon) H (v_hat - q_0'), H the graph's Laplacian
        with the leader's weights)."""
        return max(super().stiffness(i, robot), estimator_stiffness(robot, self._estimator_rate))

    def backends(self) -> dict[str, Any]:
        """Numpy (the fleet form, :mod:`lagcons.loops.laws.tracking`) and per-robot (these
        methods); the compiled kernel does not run it yet (it says so in one line)."""
        from ..loops.laws.tracking import backends

        return backends(self)

    # -- sizes -------------------------------------------------------------------------
    def signal_size(self, robot: Robot) -> int:
        """k = 3m: (q_i - b_i, v_i - b_i', v_hat_i)."""
        return 3 * int(robot.dof)

    def state_size(self, robot: Robot) -> int:
        """r_i = m + p_i: v_hat_i and theta_hat_i."""
        return int(robot.dof) + int(robot.n_parameters)

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """``("v_hat", m)`` then ``("theta_hat", p_i)``."""
        return [("v_hat", int(robot.dof)), ("theta_hat", int(robot.n_parameters))]

    # -- the law -----------------------------------------------------------------------
    def _offset(self, i: int, t: float, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.offsets is None:
            return np.zeros(m), np.zeros(m), np.zeros(m)
        return self.offsets.of(i, t)

    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """v_hat_i(0) = 0 and theta_hat_i(0)."""
        return np.concatenate(
            [np.zeros(int(robot.dof)), initial_theta_hat(self.theta_hat0, i, robot)]
        )

    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i at t = 0 (:meth:`signal_at` is the signal at any time)."""
        return self.signal_at(i, robot, 0.0, q, v, x)

    def signal_at(
        self, i: int, robot: Robot, t: float, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i = (q_i - b_i, v_i - b_i', v_hat_i)."""
        m = int(robot.dof)
        b, db, _ = self._offset(i, t, m)
        return np.concatenate([q - b, v - db, x[:m]])

    def signal_rate_at(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        a: np.ndarray,
        x_dot: np.ndarray,
    ) -> np.ndarray:
        """(v_i - b_i', a_i - b_i'', v_hat_i'), exact."""
        m = int(robot.dof)
        _, db, ddb = self._offset(i, t, m)
        return np.concatenate([v - db, a - ddb, x_dot[:m]])

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends (q_0, q_0', q_0'): its velocity is its own estimate."""
        return np.concatenate([q0, v0, v0])

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """(q_0', q_0'', q_0'')."""
        return np.concatenate([v0, a0, a0])

    def control(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        e: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau_i, (v_hat_i', theta_hat_i')) from e_i = (e_q, e_v, e_w)."""
        gains = self.gains
        m = int(robot.dof)
        v_hat, theta_hat = x[:m], x[m:]
        e_q, e_v, e_w = e[:m], e[m : 2 * m], e[2 * m :]
        _, db, ddb = self._offset(i, t, m)
        v_hat_dot = -self.beta * saturate(e_w, self.boundary_layer)  # the estimator
        qr_dot = db + v_hat - self.alpha * e_q
        qr_ddot = ddb + v_hat_dot - self.alpha * e_v
        s = v - qr_dot
        Y = robot.regressor(q, v, qr_dot, qr_ddot)
        tau = -gains.K[i] @ s + Y @ theta_hat
        theta_hat_dot = -gains.Gamma[i] @ (Y.T @ s)
        return tau, np.concatenate([v_hat_dot, theta_hat_dot])

    def outputs(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        e: np.ndarray,
    ) -> dict[str, np.ndarray | float]:
        """s_i, s_i^T M s_i / 2 [J], and the offset b_i when the law has offsets."""
        m = int(robot.dof)
        b, db, _ = self._offset(i, t, m)
        s = v - (db + x[:m] - self.alpha * e[:m])
        out: dict[str, np.ndarray | float] = {
            "s": s,
            "s_energy": 0.5 * float(s @ robot.mass_matrix(q) @ s),
        }
        if self.offsets is not None:
            out["offset"] = b
        return out


def graph_radius(spec: LoopSpec) -> float:
    """max over the run's graphs of the spectral radius of H = L + diag(w_{i,leader}), the
    robots' rows of the Laplacian on n + L vertices (the estimator's coupling)."""
    n = spec.fleet.n
    radius = 0.0
    for g in spec.graphs:
        lap = np.asarray(g.laplacian)[:n, :n]
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(lap)))))
    return radius


def estimator_stiffness(robot: Robot, rate: float) -> float:
    """lambda_min(M) rate [N m s/rad]: a gain whose mode is as fast as the estimator's."""
    if rate == 0.0:
        return 0.0
    return float(robot.mass_matrix_min_eigenvalue()) * rate


def check_tracking_network(spec: LoopSpec, beta: float, law: str) -> None:
    """The tracking law's assumptions on a run (see the module docstring)."""
    if not spec.leaders:
        raise ControllerError(
            f"{law} tracks a leader: give simulate(..., leader=lagcons.Leader(motion)) and a "
            "topology with the leader's vertex (lagcons.with_leader)",
            value=None,
            valid="a run with a leader",
        )
    for leader in spec.leaders:
        bound = leader.motion.acceleration_bound()
        if bound is None:
            warnings.warn(
                f"{law}: leader {leader.name!r} declares no acceleration bound, so beta = "
                f"{beta:g} cannot be checked against it (FunctionMotion(..., "
                "acceleration_bound=...) declares one)",
                AssumptionWarning,
                stacklevel=5,
            )
            continue
        worst = float(np.max(bound))
        if not beta > worst:
            c = int(np.argmax(bound))
            raise ControllerError(
                f"{law}: beta = {beta:g} rad/s^2 does not exceed leader {leader.name!r}'s "
                f"acceleration bound {worst:.6g} (coordinate {c}): the velocity estimate "
                "cannot keep up with the leader",
                value=beta,
                valid=f"beta > {worst:.6g}",
            )
    n = spec.fleet.n
    notes = []
    if len(spec.graphs) > 1:
        notes.append(f"the graph switches ({len(spec.graphs)} graphs)")
    directed = [
        k
        for k, g in enumerate(spec.graphs)
        if not np.array_equal(np.asarray(g.adjacency)[:n, :n], np.asarray(g.adjacency)[:n, :n].T)
    ]
    if directed:
        notes.append(f"the robots' graph {directed[0]} is directed")
    if spec.delays is not None and float(np.max(spec.delays)) > 0:
        notes.append(f"messages are delayed (up to {float(np.max(spec.delays)):g} s)")
    if notes:
        warnings.warn(
            f"{law} assumes a fixed, undirected graph among the robots and no delays; here "
            + ", ".join(notes)
            + ": it runs without the finite-time velocity estimate's guarantee",
            AssumptionWarning,
            stacklevel=5,
        )
