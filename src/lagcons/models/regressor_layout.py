"""How a robot's Slotine-Li regressor is assembled, as the batched simulators need it.

:class:`RegressorLayout` says where each piece of a robot's full regressor comes from (two
Pinocchio joint-torque regressors, then one column per joint term) and how its
configuration maps to Pinocchio's; :class:`JointTermColumns` fills the joint-term columns
of one regressor or of a stack of them, in one place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .robot_checks import read_only

__all__ = ["LAYOUT_INDEX_FIELDS", "RegressorLayout", "TermIndices", "JointTermColumns"]


#: The index arrays of a :class:`RegressorLayout` (what the compiled kernel copies too).
LAYOUT_INDEX_FIELDS = (
    "columns",
    "damping_rows",
    "damping_flat",
    "coulomb_rows",
    "coulomb_flat",
    "armature_rows",
    "armature_flat",
    "plain_q",
    "plain_v",
    "cos_q",
    "sin_q",
    "cont_v",
)


@dataclasses.dataclass(frozen=True)
class RegressorLayout:
    """How a robot's regressor is assembled: what a batched simulator needs to build it.

    The full regressor (m, p_full) is ``R(q, (v + zeta)/2, zeta_dot)`` on
    :attr:`model` minus ``R(q, (v - zeta)/2, 0)`` on :attr:`model0` (gravity
    off) in its first ``n_body`` columns (10 per body, Pinocchio's order),
    followed by the joint-term columns: entry ``flat`` of the row-major
    (m, p_full) array is ``v[rows]`` (damping), ``tanh(v[rows] / v_f)``
    (Coulomb) or ``zeta_dot[rows]`` (armature). The robot's own
    parameterisation keeps the full columns ``columns``.

    Pinocchio configuration: ``q_pin[plain_q] = q[plain_v]``;
    ``q_pin[cos_q], q_pin[sin_q] = cos(q[cont_v]), sin(q[cont_v])`` for the
    continuous joints. All index arrays are read-only ``intp``.
    """

    model: pin.Model
    data: pin.Data
    model0: pin.Model
    data0: pin.Data
    n_body: int
    p_full: int
    columns: np.ndarray
    damping_rows: np.ndarray
    damping_flat: np.ndarray
    coulomb_rows: np.ndarray
    coulomb_flat: np.ndarray
    armature_rows: np.ndarray
    armature_flat: np.ndarray
    friction_velocity: float
    plain_q: np.ndarray
    plain_v: np.ndarray
    cos_q: np.ndarray
    sin_q: np.ndarray
    cont_v: np.ndarray

    @property
    def has_continuous(self) -> bool:
        """Whether some joint is continuous (stored as cos, sin by Pinocchio)."""
        return bool(self.cos_q.size)

    def group_key(self) -> tuple[object, ...]:
        """Robots with equal keys have regressors of one shape and one coordinate layout."""
        return (
            self.p_full,
            self.n_body,
            int(self.model.nq),
            tuple(self.plain_q.tolist()),
            tuple(self.cos_q.tolist()),
        )


class TermIndices(NamedTuple):
    """Where one robot's joint terms go in its (m, p_full) regressor (see RegressorLayout)."""

    damping_rows: np.ndarray
    damping_flat: np.ndarray
    coulomb_rows: np.ndarray
    coulomb_flat: np.ndarray
    armature_rows: np.ndarray
    armature_flat: np.ndarray
    friction_velocity: float


@dataclasses.dataclass(frozen=True)
class JointTermColumns:
    """The joint-term columns of regressors held in one flat row-major buffer.

    Entry ``damping_pos[k]`` of the buffer is ``v[damping_src[k]]``, entry
    ``coulomb_pos[k]`` is ``tanh(v[coulomb_src[k]] * coulomb_inv_vf[k])`` and entry
    ``armature_pos[k]`` is ``zeta_dot[armature_src[k]]`` (v and zeta_dot flat too).
    One robot's (used by :meth:`Robot.regressor`) and a stack of robots'
    (:meth:`stacked`, used by the batched simulator) are filled by the same
    :meth:`fill`: the columns are assembled in one place.
    """

    damping_pos: np.ndarray
    damping_src: np.ndarray
    coulomb_pos: np.ndarray
    coulomb_src: np.ndarray
    coulomb_inv_vf: np.ndarray
    armature_pos: np.ndarray
    armature_src: np.ndarray

    @classmethod
    def stacked(
        cls, members: Sequence[tuple[RegressorLayout | TermIndices, int, int]]
    ) -> JointTermColumns:
        """Columns of several regressors stacked in one buffer: for each member, its layout,
        the offset of its (m, p_full) block in the buffer and the offset of its joints in
        the flat v and zeta_dot."""
        parts: dict[str, list[np.ndarray]] = {
            k: [] for k in ("dp", "ds", "cp", "cs", "cv", "ap", "as")
        }
        for lay, block, joints in members:
            parts["dp"].append(block + lay.damping_flat)
            parts["ds"].append(joints + lay.damping_rows)
            parts["cp"].append(block + lay.coulomb_flat)
            parts["cs"].append(joints + lay.coulomb_rows)
            parts["cv"].append(np.full(lay.coulomb_rows.size, 1.0 / lay.friction_velocity))
            parts["ap"].append(block + lay.armature_flat)
            parts["as"].append(joints + lay.armature_rows)
        cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
        idx = {k: read_only(cat[k].astype(np.intp)) for k in ("dp", "ds", "cp", "cs", "ap", "as")}
        return cls(
            damping_pos=idx["dp"],
            damping_src=idx["ds"],
            coulomb_pos=idx["cp"],
            coulomb_src=idx["cs"],
            coulomb_inv_vf=read_only(cat["cv"].astype(float)),
            armature_pos=idx["ap"],
            armature_src=idx["as"],
        )

    def fill(self, flat: np.ndarray, v: np.ndarray, zeta_dot: np.ndarray) -> None:
        """Write v (damping), tanh(v / v_f) (Coulomb) and zeta_dot (armature) into ``flat``."""
        if self.damping_pos.size:
            flat[self.damping_pos] = v[self.damping_src]
        if self.coulomb_pos.size:
            flat[self.coulomb_pos] = np.tanh(v[self.coulomb_src] * self.coulomb_inv_vf)
        if self.armature_pos.size:
            flat[self.armature_pos] = zeta_dot[self.armature_src]
