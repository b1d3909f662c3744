"""The dynamic-feedback adaptive consensus controller, equations (3)-(5) of the paper.

For robot i (0-based), with xi = v + alpha q the only quantity sent over the
network (Remark 4) and N_i(t) the robots i receives from at time t:

    z_i'         = -alpha v_i - sum_{j in N_i(t)} w_ij(t) [xi_i - xi_j(t - T_ij)]
    s_i          = v_i - z_i
    tau_i        = -K_i s_i + Y_i(q_i, v_i, z_i, z_i') theta_hat_i
    theta_hat_i' = -Gamma_i Y_i(q_i, v_i, z_i, z_i')^T s_i

with T_ij = 0 when there is no delay (Theorem 1). The controller reads only
its own robot's q_i, v_i and the received xi_j; it never differentiates the
switching weights w_ij(t) (Remark 1): z_i' is computed, not differentiated.

The per-robot methods of :class:`DynamicFeedbackConsensus` (``signal``,
``control``) are the law as written in the paper, one line per equation, each
tagged with its number; they are the definition. The same equations for the whole
fleet at once are its fleet form (:mod:`lagcons.loops.laws.dynamic_feedback`,
numpy) and its compiled form (``src/kernel/laws.hpp``); the test suite holds the
three equal (``tests/test_laws.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .adaptive import AdaptiveConsensus
from .estimates import (
    initial_theta_hat,
)
from .gains import (
    BoundGains,
    Gain,
    gain_for,
    gain_repr,
)
from .protocol import StatePart

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["DynamicFeedbackConsensus", "BoundGains", "Gain"]


class DynamicFeedbackConsensus(AdaptiveConsensus):
    """The paper's dynamic-feedback adaptive consensus controller, eqs. (3)-(5), (25).

    Signal y_i = xi_i = v_i + alpha q_i (k = m, eq. (14)); state x_i = (z_i,
    theta_hat_i) (parts ``"z"`` (m) and ``"theta_hat"`` (p_i)), z_i(0) = 0 and
    theta_hat_i(0) = 0 as in the paper.

    Parameters
    ----------
    alpha:
        The positive constant of the dynamic system (3) [1/s].
    K:
        Feedback gain K_i: a scalar k (meaning k I_m), an (m, m) symmetric
        positive definite matrix used for every robot, or a list with one
        scalar/matrix per robot. [N m s/rad]
    Gamma:
        Adaptation gain Gamma_i: a scalar (times I_p), a (p, p) symmetric
        positive definite matrix, or a list with one per robot (needed when
        robots have different parameter counts p_i and a matrix is wanted).
        ``Gamma = 0`` freezes the estimates at theta_hat0 (an ablation: the
        same feedback without adaptation); the run then has no V_i.
    theta_hat0:
        Initial estimates: ``None`` (zeros, the paper's), ``"nominal"`` (each
        robot's nominal parameters) or one array (p_i,) per robot.
        ``simulate(..., theta_hat0=...)`` overrides it for one run.

    The sizes are checked against the fleet by :meth:`bind`.

    Examples
    --------
    The paper's gains: ``DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)``.
    """

    kind = "dynamic_feedback"

    allow_zero_gamma = True  # Gamma = 0: the same feedback without adaptation

    def __repr__(self) -> str:
        return (
            f"DynamicFeedbackConsensus(alpha={self.alpha}, K={gain_repr(self.K)}, "
            f"Gamma={gain_repr(self.Gamma)})"
        )

    def backends(self) -> dict[str, Any]:
        """Compiled (C++), numpy (the fleet form, :mod:`lagcons.loops.laws.dynamic_feedback`) and
        per-robot (these methods): the three paths the tests hold equal."""
        from ..loops.laws.dynamic_feedback import backends

        return backends(self)

    # -- the protocol: the law for robot i, as in the paper ------------------------------
    def signal_size(self, robot: Robot) -> int:
        """k = m: xi_i has one entry per joint."""
        return int(robot.dof)

    def state_size(self, robot: Robot) -> int:
        """r_i = m + p_i: z_i and theta_hat_i."""
        return int(robot.dof) + int(robot.n_parameters)

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """``("z", m)`` then ``("theta_hat", p_i)``."""
        return [("z", int(robot.dof)), ("theta_hat", int(robot.n_parameters))]

    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """z_i(0) = 0 and theta_hat_i(0) (zeros in the paper's Simulation 1)."""
        theta = initial_theta_hat(self.theta_hat0, i, robot)
        return np.concatenate([np.zeros(int(robot.dof)), theta])

    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """xi_i = v_i + alpha q_i, eq. (14): the only quantity sent (Remark 4)."""
        return v + self.alpha * q  # (14)

    def signal_rate(
        self,
        i: int,
        robot: Robot,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        a: np.ndarray,
        x_dot: np.ndarray,
    ) -> np.ndarray:
        """xi_i' = a_i + alpha v_i."""
        return a + self.alpha * v

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends xi_0 = q_0' + alpha q_0 (eq. (14) applied to its motion)."""
        return v0 + self.alpha * q0

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """xi_0' = q_0'' + alpha q_0'."""
        return a0 + self.alpha * v0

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
        """tau_i and (z_i', theta_hat_i') from e_i = sum_j w_ij(t) [xi_i - xi_j(t - T_ij)]."""
        m = int(robot.dof)
        z, theta_hat = x[:m], x[m:]
        K = gain_for("K", self.K, i, m)
        Gamma = gain_for("Gamma", self.Gamma, i, int(robot.n_parameters))
        z_dot = -self.alpha * v - e  # (3), (21), (25)
        s = v - z  # (4)
        Y = robot.regressor(q, v, z, z_dot)  # Property 3: Y_i(q_i, v_i, z_i, z_i')
        tau = -K @ s + Y @ theta_hat  # (5), first line
        theta_hat_dot = -Gamma @ (Y.T @ s)  # (5), second line
        return tau, np.concatenate([z_dot, theta_hat_dot])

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
        """s_i = v_i - z_i (4) and s_i^T M_i(q_i) s_i / 2 [J], the first term of V_i."""
        s = v - x[: int(robot.dof)]
        return {"s": s, "s_energy": 0.5 * float(s @ robot.mass_matrix(q) @ s)}

    # -- the fleet -----------------------------------------------------------------------
    def bind(  # type: ignore[override]  # also takes (dofs, n_parameters), the older form
        self,
        robots_or_dofs: Sequence[Robot] | Sequence[int],
        n_parameters: Sequence[int] | None = None,
    ) -> BoundGains:
        """Expand and validate the gains for a fleet.

        Parameters
        ----------
        robots_or_dofs:
            The robots, or m_i of each robot (then ``n_parameters`` gives p_i).
        n_parameters:
            p_i of each robot, with ``dofs``.
        """
        if n_parameters is None:
            robots: list[Any] = list(robots_or_dofs)
            return self._bind_gains(
                [int(r.dof) for r in robots], [int(r.n_parameters) for r in robots], robots
            )
        return self._bind_gains([int(d) for d in robots_or_dofs], n_parameters, None)  # type: ignore[arg-type]
