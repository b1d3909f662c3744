"""What the fleet forms of the two adaptive laws share: gains, estimates, s energy, V_i."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetController
from ...control.estimates import initial_theta_hat
from ...control.gains import FleetGain

if TYPE_CHECKING:  # pragma: no cover
    from ...control.adaptive import AdaptiveConsensus
    from ...fleet import Fleet

__all__ = ["AdaptiveFleet", "adaptive_native"]


class AdaptiveFleet(FleetController):
    """Base of the adaptive laws' fleet forms: alpha, K_i (on the joints), Gamma_i (on the
    flat theta_hat), theta_hat(0), the recorded s and s^T M s / 2, and V_i's terms."""

    trusted = True

    def __init__(self, law: AdaptiveConsensus, fleet: Fleet) -> None:
        self.law = law
        self.kind = law.kind
        law.bind(list(fleet.robots))
        gains = law.gains
        self.alpha = float(gains.alpha)
        self.K = FleetGain(gains.K, gains.K_scalar, fleet.dofs, fleet.m)
        self.Gamma = FleetGain(gains.Gamma, gains.Gamma_scalar, fleet.n_parameters, None)

    def initial_theta(self, fleet: Fleet) -> np.ndarray:
        """theta_hat(0), flat (n_theta,)."""
        form = self.law.theta_hat0
        parts = [initial_theta_hat(form, i, r) for i, r in enumerate(fleet.robots)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def adaptive_torque(
        self,
        fleet: Fleet,
        q: np.ndarray,
        v: np.ndarray,
        zeta: np.ndarray,
        zeta_dot: np.ndarray,
        theta: np.ndarray,
        s: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau, theta_hat') = (-K s + Y theta_hat, -Gamma Y^T s), Y = Y(q, v, zeta, zeta'):
        the adaptive Slotine-Li torque and update (the paper's eq. (5)) on a reference
        velocity zeta (n, m) and its rate."""
        y_theta, y_s = fleet.slotine_li(q, v, zeta, zeta_dot, theta, s)
        assert y_theta is not None and y_s is not None  # both inputs were given
        tau = self.K.apply(s)
        np.subtract(y_theta, tau, out=tau)  # -K s + Y theta_hat
        theta_dot = self.Gamma.apply(y_s)
        np.negative(theta_dot, out=theta_dot)  # -Gamma Y^T s
        return tau, theta_dot

    def recorded(self, fleet: Fleet, q: np.ndarray, s: np.ndarray) -> Mapping[str, np.ndarray]:
        """s (n, m) and s^T M(q) s / 2 (n,) [J], the first term of V_i."""
        return {"s": s, "s_energy": fleet.kinetic_energy(q, s)}

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        return self.K.max_eigenvalues()

    def lyapunov_terms(self, fleet: Fleet) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        return self.law.lyapunov_terms(list(fleet.robots))

    def to_dict(self) -> dict[str, Any]:
        return self.law.to_dict()


def adaptive_native(name: str) -> Any:
    """The C++ form of an adaptive law for its backend table: the kernel's law ``name``
    (``"dynamic_feedback"`` or ``"static_feedback"``) with the fleet form's alpha, K, Gamma."""

    def native_law(native: Any, form: AdaptiveFleet) -> Any:
        from ... import kernel
        from ..compiled import gain_spec

        law = getattr(kernel.module(), name)
        return law(fleet=native, alpha=form.alpha, K=gain_spec(form.K), Gamma=gain_spec(form.Gamma))

    return native_law
