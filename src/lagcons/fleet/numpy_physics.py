"""A fleet's physics on Pinocchio's Python bindings, robot by robot (the reference form).

Every method takes and returns padded (n, m) joint arrays (see :mod:`lagcons.fleet`).
The per-robot Pinocchio calls go through ``map`` over preallocated argument columns
(no Python frame per robot); robots whose regressors have one layout form a group
whose regressors fill one (n_g, m_g, p_full) buffer, on which Y theta and Y^T s are
two batched products (theta scattered into the full columns, Y^T s gathered back).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..models.regressor_layout import JointTermColumns

if TYPE_CHECKING:  # pragma: no cover
    from . import Fleet

__all__ = ["NumpyPhysics", "pinocchio_leaves_out_armature"]

_regressor = pin.computeJointTorqueRegressor
_aba = pin.aba
_gravity = pin.computeGeneralizedGravity
_kinetic = pin.computeKineticEnergy
_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _as_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when ``idx`` is a contiguous increasing range (views instead of copies)."""
    idx = np.asarray(idx, dtype=np.intp)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def pinocchio_leaves_out_armature(robot: Any) -> bool:
    """Whether Pinocchio's kinetic energy leaves out the rotor term 0.5 armature v^2 for
    this robot (versions differ; checked on the robot at v = 1)."""
    if not np.any(robot.armature):
        return False
    m = int(robot.dof)
    ones = np.ones(m)
    q_pin = robot.to_pinocchio_q(np.zeros(m))
    links_only = _kinetic(robot.model, robot.data, q_pin, ones)
    full = 0.5 * ones @ robot.mass_matrix(np.zeros(m)) @ ones
    return bool(abs(full - links_only) > 1e-9 * max(1.0, abs(full)))


class _Group:
    """Robots whose regressors stack into one (n_g, d, p_full) buffer: one dof d, one
    full parameter count, one coordinate layout (models, base columns and joint terms may
    differ)."""

    def __init__(
        self, members: list[int], fleet: Fleet, physics: NumpyPhysics, q_pin: np.ndarray | None
    ) -> None:
        robots = fleet.robots
        first = robots[members[0]]
        d = self.d = int(first.dof)
        ng = len(members)
        lay = first.layout
        self.members = members
        self.rows = _as_index(np.array(members))
        self.p_full = p_full = lay.p_full
        self.n_body = lay.n_body
        self.Y = np.zeros((ng, d, p_full))
        self.Y_body = self.Y[:, :, : self.n_body]
        self.Y_flat = self.Y.reshape(-1)
        self.theta_full = np.zeros((ng, p_full))
        self.theta_full_flat = self.theta_full.reshape(-1)
        theta_idx, full_idx = [], []
        for a, i in enumerate(members):
            theta_idx.append(np.arange(fleet.theta_offsets[i], fleet.theta_offsets[i + 1]))
            full_idx.append(a * p_full + robots[i].layout.columns)
        self.theta_pos = _as_index(np.concatenate(theta_idx))
        self.full_pos = np.concatenate(full_idx).astype(np.intp)
        # the joint-term columns, assembled as Robot.regressor assembles its own
        self.terms = JointTermColumns.stacked(
            [(robots[i].layout, a * d * p_full, a * d) for a, i in enumerate(members)]
        )
        self.has_terms = p_full > self.n_body
        # continuous joints: the members' Pinocchio q rows live in q_pin (n_g, nq)
        self.continuous = q_pin is not None
        if q_pin is not None:
            self.q_pin = q_pin
            self._plain_q, self._plain_v = lay.plain_q, lay.plain_v
            self._cos_q, self._sin_q, self._cont_v = lay.cos_q, lay.sin_q, lay.cont_v
        # the joint terms' inputs, gathered per group
        self.v = np.zeros((ng, d))
        self.zd = np.zeros((ng, d))
        z = np.zeros(d)
        qp, hs, hd, zd = physics.q_pin_rows, physics.hs, physics.hd, physics.zd_rows
        self.calls_g = tuple(
            zip(*[(robots[i].model, robots[i].data, qp[i], hs[i], zd[i]) for i in members])
        )
        self.calls_0 = tuple(
            zip(
                *[
                    (robots[i].layout.model0, robots[i].layout.data0, qp[i], hd[i], z)
                    for i in members
                ]
            )
        )
        self.outs = tuple(self.Y_body[a] for a in range(ng))

    def fill_q_pin(self, q: np.ndarray) -> None:
        """The members' Pinocchio configurations from joint positions q (n, m)."""
        qg = q[self.rows, : self.d]
        self.q_pin[:, self._plain_q] = qg[:, self._plain_v]
        angles = qg[:, self._cont_v]
        self.q_pin[:, self._cos_q] = np.cos(angles)
        self.q_pin[:, self._sin_q] = np.sin(angles)

    def regressors(self, v: np.ndarray, zeta_dot: np.ndarray) -> None:
        """Fill :attr:`Y` (the members' full regressors) from the physics' stage inputs."""
        list(
            map(
                np.subtract,
                map(_regressor, *self.calls_g),
                map(_regressor, *self.calls_0),
                self.outs,
            )
        )
        if self.has_terms:
            self.v[...] = v[self.rows, : self.d]
            self.zd[...] = zeta_dot[self.rows, : self.d]
            self.terms.fill(self.Y_flat, self.v.reshape(-1), self.zd.reshape(-1))


class NumpyPhysics:
    """The batched physics of :class:`~lagcons.fleet.Fleet` on Pinocchio's Python bindings."""

    name = "numpy"
    #: One ``pin.abaInParallel`` call (one thread) when every robot is the same model.
    USE_ABA_IN_PARALLEL = True

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        robots = fleet.robots
        n, m = fleet.n, fleet.m
        self.n, self.m = n, m
        self.dofs = [int(d) for d in fleet.dofs]
        # stage inputs: q (its Pinocchio form per robot), (v + zeta)/2, (v - zeta)/2, zeta'
        self.q = np.zeros((n, m))
        self.hs_full = np.zeros((n, m))
        self.hd_full = np.zeros((n, m))
        self.zd_full = np.zeros((n, m))
        self.hs = [self.hs_full[i, : self.dofs[i]] for i in range(n)]
        self.hd = [self.hd_full[i, : self.dofs[i]] for i in range(n)]
        self.zd_rows = [self.zd_full[i, : self.dofs[i]] for i in range(n)]
        self.q_rows = [self.q[i, : self.dofs[i]] for i in range(n)]
        self.q_pin_rows: list[np.ndarray] = list(self.q_rows)
        keyed: dict[tuple[Any, ...], list[int]] = {}
        for i, r in enumerate(robots):
            keyed.setdefault((int(r.dof), *r.layout.group_key()), []).append(i)
        # the continuous robots' Pinocchio q rows live in their group's buffer
        self.groups: list[_Group] = []
        for members in keyed.values():
            first = robots[members[0]]
            q_pin = None
            if first.layout.has_continuous:
                q_pin = np.zeros((len(members), int(first.model.nq)))
                for a, i in enumerate(members):
                    self.q_pin_rows[i] = q_pin[a]
            self.groups.append(_Group(members, fleet, self, q_pin))
        self.continuous = any(g.continuous for g in self.groups)
        self.models = tuple(r.model for r in robots)
        self.datas = tuple(r.data for r in robots)
        # joint friction D v + F_c tanh(v / v_f), padded with zeros
        self.D = np.zeros((n, m))
        self.Fc = np.zeros((n, m))
        self.inv_vf = np.ones((n, m))
        for i, r in enumerate(robots):
            d = self.dofs[i]
            self.D[i, :d] = r.damping
            self.Fc[i, :d] = r.coulomb_friction
            self.inv_vf[i, :d] = 1.0 / r.friction_velocity
        self.has_friction = bool(np.any(self.D) or np.any(self.Fc))
        self.armature = np.zeros((n, m))
        for i, r in enumerate(robots):
            if pinocchio_leaves_out_armature(r):
                self.armature[i, : self.dofs[i]] = r.armature
        self.has_armature_term = bool(np.any(self.armature))
        # one abaInParallel call (one thread) for fleets of one model, uniform and plain
        first = robots[0]
        self.pool = None
        same_model = all(r.model is first.model for r in robots)
        if self.USE_ABA_IN_PARALLEL and fleet.uniform and not self.continuous and same_model:
            self.pool = pin.ModelPool(first.model, 1)
        self._v = np.zeros((n, m))
        self._tau = np.zeros((n, m))
        self._v_rows = [self._v[i, : self.dofs[i]] for i in range(n)]
        self._tau_rows = [self._tau[i, : self.dofs[i]] for i in range(n)]
        self._aba_calls = (self.models, self.datas, self.q_pin_rows, self._v_rows, self._tau_rows)

    # -- inputs ------------------------------------------------------------------------
    def load_q(self, q: np.ndarray) -> None:
        """Copy q (n, m) in and form every robot's Pinocchio configuration."""
        np.copyto(self.q, q)
        if self.continuous:
            for grp in self.groups:
                if grp.continuous:
                    grp.fill_q_pin(self.q)

    def _rows_out(self, rows: Sequence[np.ndarray]) -> np.ndarray:
        out = np.zeros((self.n, self.m))
        if self.fleet.uniform:
            np.concatenate(rows, out=out.reshape(-1))
        else:
            for i, row in enumerate(rows):
                out[i, : self.dofs[i]] = row
        return out

    # -- dynamics ----------------------------------------------------------------------
    def friction(self, v: np.ndarray) -> np.ndarray:
        """D v + F_c tanh(v / v_f), (n, m)."""
        out = np.multiply(v, self.inv_vf)
        np.tanh(out, out=out)
        out *= self.Fc
        out += self.D * v
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        self.load_q(q)
        out = np.zeros((self.n, self.m, self.m))
        for i, (model, data, qp) in enumerate(zip(self.models, self.datas, self.q_pin_rows)):
            d = self.dofs[i]
            upper = pin.crba(model, data, qp)
            out[i, :d, :d] = np.triu(upper) + np.triu(upper, 1).T
        return out

    def mass_solve(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        M = self.mass_matrix(q)
        out = np.zeros((self.n, self.m))
        if self.fleet.uniform:
            out[...] = np.linalg.solve(M, b[:, :, None])[:, :, 0]
        else:
            for i, d in enumerate(self.dofs):
                out[i, :d] = np.linalg.solve(M[i, :d, :d], b[i, :d])
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        self.load_q(q)
        return self._rows_out(list(map(_gravity, self.models, self.datas, self.q_pin_rows)))

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        self.load_q(q)
        np.copyto(self._v, v)
        rows = []
        for i, (model, data, qp) in enumerate(zip(self.models, self.datas, self.q_pin_rows)):
            rows.append(
                pin.nonLinearEffects(model, data, qp, self._v_rows[i]) - _gravity(model, data, qp)
            )
        return self._rows_out(rows)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        self.load_q(q)
        np.copyto(self._v, v)
        np.copyto(self._tau, a)  # the accelerations, in the torque buffer's rows
        rows = list(
            map(pin.rnea, self.models, self.datas, self.q_pin_rows, self._v_rows, self._tau_rows)
        )
        out = self._rows_out(rows)
        if self.has_friction:
            out += self.friction(v)
        return out

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        self.load_q(q)
        np.copyto(self._v, v)
        if self.has_friction:
            np.subtract(tau, self.friction(v), out=self._tau)
        else:
            np.copyto(self._tau, tau)
        result = np.zeros((self.n, self.m)) if out is None else out
        if self.pool is not None:
            # writes a into the transposed (m, n) view of the result (one call for the fleet)
            pin.abaInParallel(1, self.pool, self.q.T, self._v.T, self._tau.T, result.T)
        elif self.fleet.uniform:
            np.concatenate(list(map(_aba, *self._aba_calls)), out=result.reshape(-1))
        else:
            result[...] = 0.0
            for i, a in enumerate(map(_aba, *self._aba_calls)):
                result[i, : self.dofs[i]] = a
        return result

    def slotine_li(
        self,
        q: np.ndarray,
        v: np.ndarray,
        zeta: np.ndarray,
        zeta_dot: np.ndarray,
        theta: np.ndarray | None,
        s: np.ndarray | None,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        self.load_q(q)
        # Y = R(q, (v + zeta)/2, zeta') - R_0(q, (v - zeta)/2, 0), polarized (Robot.regressor)
        np.add(v, zeta, out=self.hs_full)
        self.hs_full *= 0.5
        np.subtract(v, zeta, out=self.hd_full)
        self.hd_full *= 0.5
        np.copyto(self.zd_full, zeta_dot)
        y_theta = None if theta is None else np.zeros((self.n, self.m))
        y_s = None if s is None else np.zeros(self.fleet.n_theta)
        for grp in self.groups:
            grp.regressors(v, zeta_dot)
            if y_theta is not None:
                assert theta is not None
                grp.theta_full_flat[grp.full_pos] = theta[grp.theta_pos]
                y_theta[grp.rows, : grp.d] = np.matmul(grp.Y, grp.theta_full[:, :, None])[:, :, 0]
            if y_s is not None:
                assert s is not None
                ys = np.matmul(s[grp.rows, None, : grp.d], grp.Y).reshape(-1)
                y_s[grp.theta_pos] = ys[grp.full_pos]
        return y_theta, y_s

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        self.load_q(q)
        np.copyto(self._v, v)
        energy = np.fromiter(
            map(_kinetic, self.models, self.datas, self.q_pin_rows, self._v_rows), float, self.n
        )
        if self.has_armature_term:
            energy += 0.5 * np.einsum("ni,ni->n", self.armature, v * v)
        return energy

    # -- kinematics --------------------------------------------------------------------
    def frame_placements(self, q: np.ndarray, frame_ids: Sequence[int]) -> np.ndarray:
        self.load_q(q)
        out = np.empty((self.n, 4, 4))
        base = self.fleet.base_placements
        for i, (model, data, qp, fid) in enumerate(
            zip(self.models, self.datas, self.q_pin_rows, frame_ids)
        ):
            pin.framesForwardKinematics(model, data, qp)
            out[i] = base[i] @ data.oMf[fid].homogeneous
        return out

    def frame_jacobians(self, q: np.ndarray, frame_ids: Sequence[int]) -> np.ndarray:
        self.load_q(q)
        out = np.zeros((self.n, 6, self.m))
        base = self.fleet.base_placements
        for i, (model, data, qp, fid) in enumerate(
            zip(self.models, self.datas, self.q_pin_rows, frame_ids)
        ):
            J = pin.computeFrameJacobian(model, data, qp, fid, _WORLD_ALIGNED)
            R = base[i, :3, :3]
            d = self.dofs[i]
            out[i, :3, :d] = R @ J[:3]
            out[i, 3:, :d] = R @ J[3:]
        return out

    def frame_bias_accelerations(
        self, q: np.ndarray, v: np.ndarray, frame_ids: Sequence[int]
    ) -> np.ndarray:
        self.load_q(q)
        np.copyto(self._v, v)
        out = np.zeros((self.n, 6))
        base = self.fleet.base_placements
        for i, (model, data, qp, fid) in enumerate(
            zip(self.models, self.datas, self.q_pin_rows, frame_ids)
        ):
            d = self.dofs[i]
            pin.forwardKinematics(model, data, qp, self._v_rows[i], np.zeros(d))
            acc = pin.getFrameClassicalAcceleration(model, data, fid, _WORLD_ALIGNED).vector
            R = base[i, :3, :3]
            out[i, :3] = R @ acc[:3]
            out[i, 3:] = R @ acc[3:]
        return out
