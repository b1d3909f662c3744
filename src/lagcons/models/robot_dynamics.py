"""The dynamics of a :class:`~lagcons.models.robot.Robot`: its coordinates (lagcons's q, one
angle per joint, and Pinocchio's, cos and sin for a continuous joint), the check of q, v and
the other joint vectors, M, C, g, the joint friction, inverse and forward dynamics, and the
Slotine-Li regressor (the formulas are in :mod:`lagcons.models.robot`).

A mixin of :class:`~lagcons.models.robot.Robot`, kept apart so that the class file holds its
construction; the methods use the model, data, index maps and work buffers the robot sets up
(robot.py and :mod:`lagcons.models.robot_parameters`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import real_array
from .regressor_layout import JointTermColumns

__all__ = ["RobotDynamics"]


class RobotDynamics:
    """The dynamics part of :class:`~lagcons.models.robot.Robot` (module docstring)."""

    # what the mixin reads of the Robot it is part of
    model: Any
    data: Any
    _model0: Any
    _data0: Any
    name: str
    dof: int
    joint_names: tuple[str, ...]
    damping: np.ndarray
    coulomb_friction: np.ndarray
    friction_velocity: float
    _has_continuous: bool
    _has_friction: bool
    _has_terms: bool
    _q_pin: np.ndarray
    _plain_q: np.ndarray
    _plain_v: np.ndarray
    _cos_q: np.ndarray
    _sin_q: np.ndarray
    _cont_v: np.ndarray
    _tau: np.ndarray
    _half_sum: np.ndarray
    _half_diff: np.ndarray
    _zeros: np.ndarray
    _full: np.ndarray
    _full_flat: np.ndarray
    _full_body: np.ndarray
    _joint_terms: JointTermColumns
    _take_columns: bool
    _flat_columns: np.ndarray
    _shape: tuple[int, int]

    # ------------------------------------------------------------------ coordinates
    def to_pinocchio_q(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration (nq,) from joint positions q (m,) (angle -> cos, sin)."""
        return self._to_pin(self._vector(q, "q")).copy()

    def from_pinocchio_q(self, q_pin: np.ndarray) -> np.ndarray:
        """Joint positions q (m,) from a Pinocchio configuration (nq,) (cos, sin -> angle)."""
        q_pin = real_array(q_pin, "q_pin", shape=(self.model.nq,), hint=" (Pinocchio's nq)")
        q = np.empty(self.dof)
        q[self._plain_v] = q_pin[self._plain_q]
        q[self._cont_v] = np.arctan2(q_pin[self._sin_q], q_pin[self._cos_q])
        return q

    def _to_pin(self, q: np.ndarray) -> np.ndarray:
        if not self._has_continuous:
            return q
        out = self._q_pin
        out[self._plain_q] = q[self._plain_v]
        angles = q[self._cont_v]
        out[self._cos_q] = np.cos(angles)
        out[self._sin_q] = np.sin(angles)
        return out

    def _vector(self, x: object, name: str) -> np.ndarray:
        """x as a contiguous, finite float64 vector of shape (dof,), or a clear error."""
        if (
            type(x) is np.ndarray
            and x.dtype == np.float64
            and x.shape == (self.dof,)
            and x.flags.c_contiguous
            and all(map(math.isfinite, x.tolist()))  # 8x cheaper than np.isfinite for m ~ 6
        ):
            return x
        array = real_array(
            x,
            name,
            shape=(self.dof,),
            hint=f": one entry per joint of {self.name} ({', '.join(self.joint_names)})",
        )
        return np.ascontiguousarray(array)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg m^2], shape (m, m), symmetric positive definite (armature included)."""
        upper = pin.crba(self.model, self.data, self._to_pin(self._vector(q, "q")))
        return np.triu(upper) + np.triu(upper, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v), shape (m, m), Pinocchio's (Christoffel) one: dM/dt - 2C is skew-symmetric."""
        qp = self._to_pin(self._vector(q, "q"))
        return pin.computeCoriolisMatrix(self.model, self.data, qp, self._vector(v, "v"))

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N m], shape (m,)."""
        qp = self._to_pin(self._vector(q, "q"))
        return pin.computeGeneralizedGravity(self.model, self.data, qp)

    def friction_torque(self, v: np.ndarray) -> np.ndarray:
        """Joint friction D v + F_c tanh(v / v_f) [N m], shape (m,)."""
        v = self._vector(v, "v")
        return self.damping * v + self.coulomb_friction * np.tanh(v / self.friction_velocity)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """tau = M a + C v + g + D v + F_c tanh(v / v_f) [N m], shape (m,)."""
        qp = self._to_pin(self._vector(q, "q"))
        v = self._vector(v, "v")
        tau = pin.rnea(self.model, self.data, qp, v, self._vector(a, "a"))
        if self._has_friction:
            tau += self.friction_torque(v)
        return tau

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations a (m,) [rad/s^2] under torques tau (m,) [N m]."""
        return self._forward_dynamics_unchecked(
            self._vector(q, "q"), self._vector(v, "v"), self._vector(tau, "tau")
        )

    def _forward_dynamics_unchecked(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> np.ndarray:
        """:meth:`forward_dynamics` without checks: contiguous float64 arrays of shape (m,)."""
        if self._has_friction:
            effective = self._tau
            np.divide(v, self.friction_velocity, out=effective)
            np.tanh(effective, out=effective)
            effective *= self.coulomb_friction
            effective += self.damping * v
            np.subtract(tau, effective, out=effective)
            tau = effective
        return pin.aba(self.model, self.data, self._to_pin(q), v, tau)

    def regressor(
        self, q: np.ndarray, v: np.ndarray, zeta: np.ndarray, zeta_dot: np.ndarray
    ) -> np.ndarray:
        """The Slotine-Li regressor Y (m, p).

        ``Y @ parameters == M(q) zeta_dot + C(q, v) zeta + g(q) + D v + F_c tanh(v / v_f)``,
        with C Pinocchio's Coriolis matrix. q [rad], v [rad/s], zeta [rad/s],
        zeta_dot [rad/s^2], each shape (m,).
        """
        return self._regressor_unchecked(
            self._vector(q, "q"),
            self._vector(v, "v"),
            self._vector(zeta, "zeta"),
            self._vector(zeta_dot, "zeta_dot"),
        )

    def _regressor_unchecked(
        self,
        q: np.ndarray,
        v: np.ndarray,
        zeta: np.ndarray,
        zeta_dot: np.ndarray,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """:meth:`regressor` without checks: contiguous float64 arrays of shape (m,).

        Writes into ``out`` (C-contiguous, shape (m, p)) when given, and returns it;
        otherwise returns a new array.
        """
        full = self._full_regressor(q, v, zeta, zeta_dot)
        if self._take_columns:  # a flat take is ~2x cheaper than take(axis=1)
            if out is None:
                return full.ravel().take(self._flat_columns).reshape(self._shape)
            full.ravel().take(self._flat_columns, out=out.reshape(-1))
            return out
        if out is not None:
            out[...] = full
            return out
        return full.copy() if full is self._full else full

    def _full_regressor(
        self, q: np.ndarray, v: np.ndarray, zeta: np.ndarray, zeta_dot: np.ndarray
    ) -> np.ndarray:
        """The full regressor (m, p_full): a new array, or the internal buffer with joint terms."""
        qp = self._to_pin(q)
        half_sum, half_diff = self._half_sum, self._half_diff
        np.add(v, zeta, out=half_sum)
        half_sum *= 0.5
        np.subtract(v, zeta, out=half_diff)
        half_diff *= 0.5
        r_g = pin.computeJointTorqueRegressor(self.model, self.data, qp, half_sum, zeta_dot)
        r_0 = pin.computeJointTorqueRegressor(self._model0, self._data0, qp, half_diff, self._zeros)
        if not self._has_terms:
            r_g -= r_0
            return r_g
        np.subtract(r_g, r_0, out=self._full_body)
        self._joint_terms.fill(self._full_flat, v, zeta_dot)
        return self._full
