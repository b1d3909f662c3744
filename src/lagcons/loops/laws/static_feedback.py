"""The static Slotine-Li consensus design for the whole fleet (numpy) and compiled.

Per stage (the per-robot definition is :class:`lagcons.StaticFeedbackConsensus`):
y = (q, v); with e = (e_q, e_v), q_r' = -alpha e_q, q_r'' = -alpha e_v, s = v - q_r',
tau = -K s + Y(q, v, q_r', q_r'') theta_hat, theta_hat' = -Gamma Y^T s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetPart
from .adaptive import AdaptiveFleet, adaptive_native
from .table import law_table

if TYPE_CHECKING:  # pragma: no cover
    from ...fleet import Fleet

__all__ = ["backends", "StaticFeedbackFleet"]


class StaticFeedbackFleet(AdaptiveFleet):
    """The fleet form of :class:`lagcons.StaticFeedbackConsensus` (module docstring)."""

    def signal_size(self, fleet: Fleet) -> int:
        return 2 * fleet.m

    def state_parts(self, fleet: Fleet) -> list[FleetPart]:
        return [("theta_hat", [int(p) for p in fleet.n_parameters])]

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
        return {"theta_hat": self.initial_theta(fleet)}

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        return np.concatenate([q, v], axis=1)

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        return np.concatenate([v, a], axis=1)

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([q0, v0])

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([v0, a0])

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        m = fleet.m
        qr_dot = -self.alpha * e[:, :m]
        qr_ddot = -self.alpha * e[:, m:]
        s = v - qr_dot
        tau, theta_dot = self.adaptive_torque(fleet, q, v, qr_dot, qr_ddot, x["theta_hat"], s)
        return tau, {"theta_hat": theta_dot}

    def outputs(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        return self.recorded(fleet, q, v + self.alpha * e[:, : fleet.m])


def backends(law: Any) -> dict[str, Any]:
    """The backend table of the law: compiled, numpy (:class:`StaticFeedbackFleet`), per-robot."""
    return law_table(
        law, StaticFeedbackFleet, adaptive_native("static_feedback"), ("s", "s_energy")
    )
