"""The Slotine-Li adaptive consensus design with a neighbour-built reference velocity.

This is the *static* feedback design that the paper's dynamic feedback
(:mod:`lagcons.control.dynamic_feedback`) replaces. Robot i sends
y_i = (q_i, v_i) (k = 2m values: more than the paper's xi_i) and, with the
disagreement e_i = sum_j w_ij(t) [y_i - y_j(t - T_ij)] split into its position
part e_q (first m entries) and velocity part e_v (last m entries), applies

    q_r'         = -alpha e_q
    q_r''        = -alpha e_v
    s_i          = v_i - q_r'
    tau_i        = -K_i s_i + Y_i(q_i, v_i, q_r', q_r'') theta_hat_i
    theta_hat_i' = -Gamma_i Y_i(q_i, v_i, q_r', q_r'')^T s_i

The true q_r'' also contains -alpha sum_j w_ij'(t) (q_i - q_j): under switching
the weights jump, so this term is a Dirac impulse at every switch and cannot be
realised (the paper's Remark 1: the static design needs the derivative of the
switching weights). It is dropped here; on a fixed graph the law is exact, and
under switching the reference velocity q_r', hence s_i, jumps at every switch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .adaptive import AdaptiveConsensus
from .estimates import ThetaHat0, initial_theta_hat, theta_hat0_json
from .gains import gain_repr
from .protocol import StatePart

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["StaticFeedbackConsensus", "ThetaHat0"]


class StaticFeedbackConsensus(AdaptiveConsensus):
    """Slotine-Li adaptive consensus with reference velocity q_r' = -alpha e_q (module docstring).

    Parameters
    ----------
    alpha:
        Gain of the reference velocity [1/s], > 0.
    K:
        Feedback gain K_i [N m s/rad]: a scalar (times I_m), an (m, m) symmetric
        positive definite matrix, or a list with one per robot.
    Gamma:
        Adaptation gain Gamma_i: a scalar (times I_p), a (p, p) symmetric positive
        definite matrix, or a list with one per robot.
    theta_hat0:
        Initial parameter estimates: ``None`` (zeros), ``"nominal"`` (each robot's
        ``nominal_parameters``) or one array (p_i,) per robot.

    Signal y_i = (q_i, v_i), shape (2m,); state x_i = theta_hat_i, shape (p_i,).
    Sizes are checked against the fleet by :meth:`bind`.
    """

    kind = "static_feedback"

    def __repr__(self) -> str:
        th = self.theta_hat0
        theta = f"[{len(th)} arrays]" if isinstance(th, tuple) else repr(theta_hat0_json(th))
        return (
            f"StaticFeedbackConsensus(alpha={self.alpha}, K={gain_repr(self.K)}, "
            f"Gamma={gain_repr(self.Gamma)}, theta_hat0={theta})"
        )

    def bind(self, robots: Sequence[Robot]) -> None:
        """Expand the gains for this fleet; ControllerError on a size that does not fit."""
        self._bind_gains(
            [int(r.dof) for r in robots], [int(r.n_parameters) for r in robots], robots
        )

    def backends(self) -> dict[str, Any]:
        """Compiled (C++), numpy (the fleet form, :mod:`lagcons.loops.laws.static_feedback`) and
        per-robot (these methods): the three paths the tests hold equal."""
        from ..loops.laws.static_feedback import backends

        return backends(self)

    # -- sizes -------------------------------------------------------------------------
    def signal_size(self, robot: Robot) -> int:
        """k = 2m: y_i = (q_i, v_i)."""
        return 2 * robot.dof

    def state_size(self, robot: Robot) -> int:
        """r_i = p_i (theta_hat_i)."""
        return robot.n_parameters

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """``[("theta_hat", p_i)]``."""
        return [("theta_hat", robot.n_parameters)]

    # -- the law -----------------------------------------------------------------------
    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """theta_hat_i(0), shape (p_i,)."""
        return initial_theta_hat(self.theta_hat0, i, robot)

    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i = (q_i, v_i), shape (2m,) [rad, rad/s]."""
        return np.concatenate([q, v])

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
        """dy_i/dt = (v_i, a_i), exact."""
        return np.concatenate([v, a])

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends (q_0, q_0')."""
        return np.concatenate([q0, v0])

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """(q_0', q_0'')."""
        return np.concatenate([v0, a0])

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
        """(tau_i (m,) [N m], theta_hat_i' (p_i,)) from the disagreement e_i = (e_q, e_v)."""
        gains = self.gains
        m = robot.dof
        qr_dot = -self.alpha * e[:m]
        qr_ddot = -self.alpha * e[m:]
        s = v - qr_dot
        Y = robot.regressor(q, v, qr_dot, qr_ddot)
        tau = -gains.K[i] @ s + Y @ x
        theta_dot = -gains.Gamma[i] @ (Y.T @ s)
        return tau, theta_dot

    def stiffness(self, i: int, robot: Robot) -> float:
        """lambda_max(K_i) [N m s/rad].

        A lower bound for this design: its q_r'' = -alpha e_v feeds the neighbours'
        velocities back through Y(q, v, q_r', q_r'') theta_hat, whose implied inertia
        grows with the estimates, so the fast mode stiffens while theta_hat
        overshoots. Measured with the paper's gains on its six arms: RK4 diverges
        at dt = 5 ms and 2.5 ms on a fixed graph although this bound allows 10.6 ms;
        1 ms and 0.5 ms agree to ~1 % (``examples/controller_comparison.py``).
        """
        return super().stiffness(i, robot)

    # -- what is recorded --------------------------------------------------------------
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
        """s_i = v_i - q_r' (m,) and s_i^T M_i(q_i) s_i / 2 [J] (for the Lyapunov function)."""
        s = v + self.alpha * e[: robot.dof]
        return {"s": s, "s_energy": 0.5 * float(s @ robot.mass_matrix(q) @ s)}
