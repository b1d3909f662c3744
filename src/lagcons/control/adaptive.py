"""What the two adaptive consensus laws share: gains (alpha, K, Gamma), initial estimates,
their validation and expansion for a fleet, the step-size stiffness and the Lyapunov terms.

:class:`~lagcons.control.dynamic_feedback.DynamicFeedbackConsensus` (the paper's) and
:class:`~lagcons.control.static_feedback.StaticFeedbackConsensus` (the design it replaces)
differ only in the signal they send and the law that uses it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import blame, positive_number
from ..errors import ControllerError
from .estimates import ThetaHat0, check_theta_hat0, expand_theta_hat0, theta_hat0_json
from .gains import (
    BoundGains,
    Gain,
    check_gain_form,
    common_scalar,
    expand_gain,
    gain_json,
    not_bound,
)
from .protocol import Controller

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["AdaptiveConsensus"]


class AdaptiveConsensus(Controller):
    """Base of the adaptive laws: alpha [1/s], K_i, Gamma_i (scalar, SPD matrix or one per
    robot; ``Gamma = 0`` freezes the estimates when ``allow_zero_gamma``) and theta_hat0
    (None: zeros; "nominal"; or one array (p_i,) per robot)."""

    #: Whether Gamma = 0 (no adaptation, an ablation) is accepted.
    allow_zero_gamma = False

    def __init__(self, alpha: float, K: Gain, Gamma: Gain, theta_hat0: ThetaHat0 = None) -> None:
        with blame("alpha"):
            self.alpha = positive_number(alpha, "alpha", unit="1/s", error=ControllerError)
        with blame("K"):
            self.K = check_gain_form("K", K)
        with blame("Gamma"):
            self.Gamma = check_gain_form("Gamma", Gamma, allow_zero=self.allow_zero_gamma)
        with blame("theta_hat0"):
            self.theta_hat0 = check_theta_hat0(theta_hat0)
        self._bound: BoundGains | None = None

    def to_dict(self) -> dict[str, Any]:
        """Kind, gains and theta_hat0 as plain JSON-able values (for a run's settings)."""
        return {
            "kind": self.kind,
            "alpha": self.alpha,
            "K": gain_json(self.K),
            "Gamma": gain_json(self.Gamma),
            "theta_hat0": theta_hat0_json(self.theta_hat0),
        }

    def _bind_gains(
        self, dofs: Sequence[int], n_parameters: Sequence[int], robots: Sequence[Robot] | None
    ) -> BoundGains:
        """K_i (m_i, m_i) and Gamma_i (p_i, p_i) for each robot; theta_hat0 checked against
        the robots when given. Keeps the result for the per-robot methods."""
        n = len(dofs)
        with blame("K"):
            K = expand_gain("K", self.K, list(dofs), n, "the robot's dof m")
        with blame("Gamma"):
            G = expand_gain(
                "Gamma", self.Gamma, list(n_parameters), n, "the robot's parameter count p"
            )
        if robots is not None:
            with blame("theta_hat0"):
                expand_theta_hat0(self.theta_hat0, robots)
        self._bound = BoundGains(
            alpha=self.alpha,
            K=K,
            Gamma=G,
            K_scalar=common_scalar(self.K, n),
            Gamma_scalar=common_scalar(self.Gamma, n),
        )
        return self._bound

    @property
    def gains(self) -> BoundGains:
        """The gains expanded by ``bind`` (ControllerError before it)."""
        if self._bound is None:
            raise not_bound(self)
        return self._bound

    def stiffness(self, i: int, robot: Robot) -> float:
        """lambda_max(K_i) [N m s/rad]: the fast mode is s' ~ -M^-1 K s."""
        return float(np.linalg.eigvalsh(self.gains.K[i])[-1])

    def lyapunov_terms(
        self, robots: Sequence[Robot]
    ) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """(theta_i, Gamma_i^-1) of V_i = s^T M s / 2 + dtheta^T Gamma^-1 dtheta / 2 (the
        proof of Theorem 1); None when Gamma = 0 (no adaptation: no such V_i)."""
        if self._bound is None:
            self.bind(robots)
        gains = self.gains
        if not gains.adaptive:
            return None
        return [np.array(r.parameters, dtype=float) for r in robots], list(gains.Gamma_inverse())
