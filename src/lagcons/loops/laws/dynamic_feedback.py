"""The paper's law, eqs. (3)-(5), for the whole fleet (numpy) and its compiled form.

Per stage, for every robot at once (the per-robot definition, one line per equation,
is :class:`lagcons.DynamicFeedbackConsensus`):

    xi      = v + alpha q                                   (14), the signal
    z'      = -alpha v - e,   e_i = sum_j w_ij [xi_i - xi_j(t - T_ij)]   (3), (21), (25)
    s       = v - z                                         (4)
    tau     = -K s + Y(q, v, z, z') theta_hat               (5)
    theta_hat' = -Gamma Y^T s                               (5)

Y theta_hat and Y^T s come from :meth:`lagcons.Fleet.slotine_li` (the O(n) pass in the
compiled physics).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetPart
from .adaptive import AdaptiveFleet, adaptive_native
from .table import law_table

if TYPE_CHECKING:  # pragma: no cover
    from ...fleet import Fleet

__all__ = ["backends", "DynamicFeedbackFleet"]


class DynamicFeedbackFleet(AdaptiveFleet):
    """The fleet form of :class:`lagcons.DynamicFeedbackConsensus` (module docstring)."""

    def signal_size(self, fleet: Fleet) -> int:
        return fleet.m

    def state_parts(self, fleet: Fleet) -> list[FleetPart]:
        return [("z", fleet.m), ("theta_hat", [int(p) for p in fleet.n_parameters])]

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
        return {"z": np.zeros((fleet.n, fleet.m)), "theta_hat": self.initial_theta(fleet)}

    def signal(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: Mapping[str, np.ndarray]
    ) -> np.ndarray:
        return v + self.alpha * q  # (14)

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        return a + self.alpha * v

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return v0 + self.alpha * q0  # xi_0 = q_0' + alpha q_0

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return a0 + self.alpha * v0

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        z, theta = x["z"], x["theta_hat"]
        z_dot = -self.alpha * v - e  # (3), (21), (25)
        s = v - z  # (4)
        tau, theta_dot = self.adaptive_torque(fleet, q, v, z, z_dot, theta, s)  # (5)
        return tau, {"z": z_dot, "theta_hat": theta_dot}

    def outputs(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        return self.recorded(fleet, q, v - x["z"])


def backends(law: Any) -> dict[str, Any]:
    """The backend table of the law: compiled, numpy (:class:`DynamicFeedbackFleet`), per-robot."""
    return law_table(
        law, DynamicFeedbackFleet, adaptive_native("dynamic_feedback"), ("s", "s_energy")
    )
