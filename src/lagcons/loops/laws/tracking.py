"""Mei, Ren and Ma's distributed tracking law for the whole fleet (numpy); no compiled form.

Per stage, for every robot at once (the per-robot definition, with its assumptions, is
:class:`lagcons.control.tracking.DistributedTracking`): y = (q - b, v - b', v_hat);
e = (e_q, e_v, e_w); v_hat' = -beta sat(e_w / epsilon); q_r' = b' + v_hat - alpha e_q;
q_r'' = b'' + v_hat' - alpha e_v; s = v - q_r'; tau = -K s + Y theta_hat;
theta_hat' = -Gamma Y^T s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetPart
from ...control.tracking import estimator_stiffness, saturate
from .adaptive import AdaptiveFleet
from .table import law_table

if TYPE_CHECKING:  # pragma: no cover
    from ...control.tracking import DistributedTracking
    from ...fleet import Fleet

__all__ = ["backends", "TrackingFleet"]


class TrackingFleet(AdaptiveFleet):
    """The fleet form of :class:`~lagcons.control.tracking.DistributedTracking`."""

    def __init__(self, law: DistributedTracking, fleet: Fleet) -> None:
        super().__init__(law, fleet)
        self.tracking = law
        self.beta = law.beta
        self.epsilon = law.boundary_layer
        self.offsets = law.offsets
        self._zero = np.zeros((fleet.n, fleet.m))

    def _offsets(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.offsets is None:
            return self._zero, self._zero, self._zero
        return self.offsets.at(t)

    def signal_size(self, fleet: Fleet) -> int:
        return 3 * fleet.m

    def state_parts(self, fleet: Fleet) -> list[FleetPart]:
        return [("v_hat", fleet.m), ("theta_hat", [int(p) for p in fleet.n_parameters])]

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
        return {"v_hat": np.zeros((fleet.n, fleet.m)), "theta_hat": self.initial_theta(fleet)}

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        b, db, _ = self._offsets(t)
        return np.concatenate([q - b, v - db, x["v_hat"]], axis=1)

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        _, db, ddb = self._offsets(t)
        return np.concatenate([v - db, a - ddb, x_dot["v_hat"]], axis=1)

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([q0, v0, v0])

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([v0, a0, a0])

    def check_network(self, spec: Any) -> None:
        self.law.check_network(spec)

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        rate = self.tracking._estimator_rate
        gains = self.K.max_eigenvalues()
        return np.array(
            [max(float(k), estimator_stiffness(r, rate)) for k, r in zip(gains, fleet.robots)]
        )

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        m = fleet.m
        e_q, e_v, e_w = e[:, :m], e[:, m : 2 * m], e[:, 2 * m :]
        _, db, ddb = self._offsets(t)
        v_hat_dot = -self.beta * saturate(e_w, self.epsilon)
        qr_dot = db + x["v_hat"] - self.alpha * e_q
        qr_ddot = ddb + v_hat_dot - self.alpha * e_v
        s = v - qr_dot
        tau, theta_dot = self.adaptive_torque(fleet, q, v, qr_dot, qr_ddot, x["theta_hat"], s)
        return tau, {"v_hat": v_hat_dot, "theta_hat": theta_dot}

    def outputs(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        b, db, _ = self._offsets(t)
        s = v - (db + x["v_hat"] - self.alpha * e[:, : fleet.m])
        out = dict(self.recorded(fleet, q, s))
        if self.offsets is not None:
            out["offset"] = b.copy()
        return out


def backends(law: Any) -> dict[str, Any]:
    """Numpy (:class:`TrackingFleet`) and per-robot; "compiled" says in one line that the
    kernel does not run this law yet."""
    return law_table(law, TrackingFleet)
