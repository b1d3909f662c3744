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

This module holds the gains and their validation. The equations are evaluated
for the whole fleet at once by :class:`lagcons.simulator.NetworkDynamics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .._validation import blame, positive_number
from ..errors import ControllerError
from .gains import (
    BoundGains,
    Gain,
    check_gain_form,
    common_scalar,
    expand_gain,
    gain_json,
    gain_repr,
)

__all__ = ["DynamicFeedbackConsensus", "BoundGains", "Gain"]


class DynamicFeedbackConsensus:
    """Gains of the paper's controller.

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

    The sizes are checked against the fleet by :meth:`bind`.

    Examples
    --------
    The paper's gains: ``DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)``.
    """

    def __init__(self, alpha: float, K: Gain, Gamma: Gain) -> None:
        with blame("alpha"):
            self.alpha = positive_number(alpha, "alpha", unit="1/s", error=ControllerError)
        with blame("K"):
            self.K = check_gain_form("K", K)
        with blame("Gamma"):
            self.Gamma = check_gain_form("Gamma", Gamma)

    def __repr__(self) -> str:
        return (
            f"DynamicFeedbackConsensus(alpha={self.alpha}, K={gain_repr(self.K)}, "
            f"Gamma={gain_repr(self.Gamma)})"
        )

    def to_dict(self) -> dict[str, Any]:
        """The gains as plain JSON-able values (for a trajectory's settings)."""
        return {"alpha": self.alpha, "K": gain_json(self.K), "Gamma": gain_json(self.Gamma)}

    def bind(self, dofs: Sequence[int], n_parameters: Sequence[int]) -> BoundGains:
        """Expand and validate the gains for a fleet.

        Parameters
        ----------
        dofs:
            m_i of each robot.
        n_parameters:
            p_i of each robot.
        """
        n = len(dofs)
        with blame("K"):
            K = expand_gain("K", self.K, list(dofs), n, "the robot's dof m")
        with blame("Gamma"):
            G = expand_gain(
                "Gamma", self.Gamma, list(n_parameters), n, "the robot's parameter count p"
            )
        return BoundGains(
            alpha=self.alpha,
            K=K,
            Gamma=G,
            K_scalar=common_scalar(self.K, n),
            Gamma_scalar=common_scalar(self.Gamma, n),
        )
