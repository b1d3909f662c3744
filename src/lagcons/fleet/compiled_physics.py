"""A fleet's physics in lagcons's C++ kernel: one call for the fleet, robots across threads.

:func:`build_native` turns a :class:`~lagcons.fleet.Fleet` into the kernel's
``FleetModel`` (one ``RobotSpec`` per robot: its serialized Pinocchio model, regressor
layout, friction and base placement); :class:`CompiledPhysics` is the batched physics of
the Fleet on it, and the compiled closed loops (:mod:`lagcons.loops.compiled`) run on the
same object.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..models.regressor_layout import LAYOUT_INDEX_FIELDS
from .numpy_physics import pinocchio_leaves_out_armature

if TYPE_CHECKING:  # pragma: no cover
    from . import Fleet

__all__ = ["CompiledPhysics", "build_native", "robot_spec"]


def robot_spec(robot: Any, theta_offset: int, base_placement: np.ndarray, text: str) -> Any:
    """The kernel's RobotSpec of one robot (its model serialized as ``text``)."""
    from .. import kernel

    lay = robot.layout
    spec = kernel.module().RobotSpec()
    spec.model_text = text
    spec.dof = int(robot.dof)
    spec.p = int(robot.n_parameters)
    spec.theta_offset = int(theta_offset)
    spec.n_body = int(lay.n_body)
    spec.p_full = int(lay.p_full)
    for name in LAYOUT_INDEX_FIELDS:
        setattr(spec, name, [int(k) for k in getattr(lay, name)])
    spec.term_friction_velocity = float(lay.friction_velocity)
    spec.D = [float(d) for d in robot.damping]
    spec.Fc = [float(f) for f in robot.coulomb_friction]
    spec.inv_vf = [1.0 / float(robot.friction_velocity)] * int(robot.dof)
    armature = robot.armature if pinocchio_leaves_out_armature(robot) else np.zeros(robot.dof)
    spec.armature_energy = [float(a) for a in armature]
    spec.base_placement = [float(v) for v in np.asarray(base_placement, dtype=float).ravel()]
    return spec


def build_native(fleet: Fleet) -> Any:
    """The kernel's FleetModel of ``fleet`` (robots of one model share it)."""
    from .. import kernel

    texts: dict[int, str] = {}
    specs = []
    for i, r in enumerate(fleet.robots):
        text = texts.get(id(r.model))
        if text is None:
            text = texts[id(r.model)] = r.model.saveToString()
        specs.append(robot_spec(r, int(fleet.theta_offsets[i]), fleet.base_placements[i], text))
    return kernel.module().FleetModel(robots=specs, stride=fleet.m)


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


class CompiledPhysics:
    """The batched physics of :class:`~lagcons.fleet.Fleet` on the kernel's FleetModel."""

    name = "compiled"

    def __init__(self, fleet: Fleet, threads: int = 1) -> None:
        self.fleet = fleet
        self.native = build_native(fleet)
        if threads > 1:
            self.native.set_threads(int(threads))

    def friction(self, v: np.ndarray) -> np.ndarray:
        f = self.fleet
        out = np.zeros((f.n, f.m))
        for i, r in enumerate(f.robots):
            d = int(f.dofs[i])
            out[i, :d] = r.friction_torque(np.ascontiguousarray(v[i, :d], dtype=float))
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return self.native.mass_matrix(_c(q))

    def mass_solve(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.native.mass_solve(_c(q), _c(b))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.native.gravity(_c(q))

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.native.coriolis(_c(q), _c(v))

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return self.native.inverse_dynamics(_c(q), _c(v), _c(a))

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        if out is not None and out.flags.c_contiguous and out.dtype == np.float64:
            return self.native.forward_dynamics(q, v, tau, out)
        result = self.native.forward_dynamics(q, v, tau)
        if out is None:
            return result
        out[...] = result
        return out

    def slotine_li(
        self,
        q: np.ndarray,
        v: np.ndarray,
        zeta: np.ndarray,
        zeta_dot: np.ndarray,
        theta: np.ndarray | None,
        s: np.ndarray | None,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        return self.native.slotine_li(q, v, zeta, zeta_dot, theta, s)

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.native.kinetic_energy(_c(q), _c(v))

    def frame_placements(self, q: np.ndarray, frame_ids: Sequence[int]) -> np.ndarray:
        return self.native.frame_placements(_c(q), list(frame_ids))

    def frame_jacobians(self, q: np.ndarray, frame_ids: Sequence[int]) -> np.ndarray:
        return self.native.frame_jacobians(_c(q), list(frame_ids))

    def frame_bias_accelerations(
        self, q: np.ndarray, v: np.ndarray, frame_ids: Sequence[int]
    ) -> np.ndarray:
        return self.native.frame_bias_accelerations(_c(q), _c(v), list(frame_ids))
