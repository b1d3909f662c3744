"""PD consensus with optional gravity compensation for the whole fleet (numpy) and compiled.

Per stage (the per-robot definition is :class:`lagcons.PDConsensus`): y = q,
tau = g_hat(q) - Kd v - Kp e, no state; g_hat from a fleet of the gravity models
(:meth:`lagcons.Fleet.gravity`), or 0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetController
from ...control.gains import FleetGain
from .table import law_table

if TYPE_CHECKING:  # pragma: no cover
    from ...control.pd import PDConsensus
    from ...fleet import Fleet

__all__ = ["backends", "PDFleet", "gravity_fleet"]


def gravity_fleet(law: PDConsensus, fleet: Fleet) -> Fleet | None:
    """The fleet of ``law``'s gravity models, with ``fleet``'s physics (None: no model)."""
    from ...fleet import Fleet

    if law.gravity_model is None:
        return None
    physics = "numpy" if fleet.physics == "numpy" else "auto"
    return Fleet(law.gravity_model, physics=physics)  # type: ignore[arg-type]


class PDFleet(FleetController):
    """The fleet form of :class:`lagcons.PDConsensus` (module docstring)."""

    trusted = True
    leader_smoothness = 1

    def __init__(self, law: PDConsensus, fleet: Fleet) -> None:
        self.law = law
        self.kind = law.kind
        law.bind(list(fleet.robots))
        Kp, Kd = law._gains()
        self.Kp = FleetGain(Kp, None, fleet.dofs, fleet.m)
        self.Kd = FleetGain(Kd, None, fleet.dofs, fleet.m)
        self.models = gravity_fleet(law, fleet)

    def signal_size(self, fleet: Fleet) -> int:
        return fleet.m

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        return q.copy()

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        return v.copy()

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.array(q0, dtype=float)

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.array(v0, dtype=float)

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        tau = self.Kd.apply(v)
        np.negative(tau, out=tau)
        tau -= self.Kp.apply(e)
        if self.models is not None:
            tau += self.models.gravity(q)
        return tau, {}

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        return self.Kd.max_eigenvalues()

    def to_dict(self) -> dict[str, Any]:
        return self.law.to_dict()


def backends(law: Any) -> dict[str, Any]:
    """The backend table of the law: compiled, numpy (:class:`PDFleet`), per-robot."""
    from ... import kernel
    from ..compiled import gain_spec

    def native_law(native: Any, form: PDFleet) -> Any:
        return kernel.module().pd(
            fleet=native,
            Kp=gain_spec(form.Kp),
            Kd=gain_spec(form.Kd),
            gravity=None if form.models is None else form.models.native_model(),
        )

    return law_table(law, PDFleet, native_law)
