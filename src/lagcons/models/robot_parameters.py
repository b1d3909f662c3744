"""What a :class:`~lagcons.models.robot.Robot` knows of its parameters: the full ones (10 per
body, then the joint terms), the identifiable base set (structural zeros dropped), the basis
its adaptive gains are written in, and the checks and samples that build them (the
inertias' physical consistency, regressors at random states, lambda_min(M)).

A mixin of :class:`~lagcons.models.robot.Robot`, kept apart from its construction (robot.py)
and its dynamics (:mod:`lagcons.models.robot_dynamics`); the methods use the robot's model,
joints and joint terms.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .._validation import blame
from ..errors import InertiaError, InvalidArgumentError
from .base_parameters import BaseParameters, find_base_parameters
from .basis import BoundBasis, ParameterBasis
from .regressor_layout import JointTermColumns, TermIndices
from .robot_checks import read_only

if TYPE_CHECKING:  # pragma: no cover
    from .robot import Robot

__all__ = ["RobotParameters", "BODY_PARAMETER_NAMES"]

BODY_PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class RobotParameters:
    """The parameterisation part of :class:`~lagcons.models.robot.Robot` (module docstring)."""

    # what the mixin reads of the Robot it is part of
    model: Any
    name: str
    dof: int
    friction_velocity: float
    joint_names: tuple[str, ...]
    link_names: tuple[str, ...]
    damping: np.ndarray
    coulomb_friction: np.ndarray
    armature: np.ndarray
    lower_limits: np.ndarray
    upper_limits: np.ndarray
    mass_matrix: Callable[[np.ndarray], np.ndarray]
    _full_regressor: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]

    def _set_full_parameterisation(self, joint_terms: str) -> None:
        """Full parameters: 10 per body, then the joint terms; their names and work buffers."""
        everywhere = joint_terms == "all"
        m = self.dof
        coulomb = self.coulomb_friction
        rows = np.arange(m)
        self._damping_rows = rows[(self.damping != 0.0) | everywhere]
        self._coulomb_rows = rows[(coulomb != 0.0) | everywhere]
        self._armature_rows = rows[(self.armature != 0.0) | everywhere]
        self._n_body = 10 * (self.model.njoints - 1)
        names = [f"{link}.{p}" for link in self.link_names for p in BODY_PARAMETER_NAMES]
        names += [f"{self.joint_names[k]}.damping" for k in self._damping_rows]
        names += [f"{self.joint_names[k]}.coulomb" for k in self._coulomb_rows]
        names += [f"{self.joint_names[k]}.armature" for k in self._armature_rows]
        self.full_parameter_names = tuple(names)
        p_full = len(names)
        start = self._n_body
        flat: list[np.ndarray] = []
        for term_rows in (self._damping_rows, self._coulomb_rows, self._armature_rows):
            cols = start + np.arange(term_rows.size)
            flat.append(term_rows * p_full + cols)
            start += term_rows.size
        self._damping_flat, self._coulomb_flat, self._armature_flat = flat
        self._joint_terms = JointTermColumns.stacked(
            [
                (
                    TermIndices(
                        self._damping_rows,
                        self._damping_flat,
                        self._coulomb_rows,
                        self._coulomb_flat,
                        self._armature_rows,
                        self._armature_flat,
                        float(self.friction_velocity),
                    ),
                    0,
                    0,
                )
            ]
        )
        self._full = np.zeros((m, p_full))
        self._full_flat = self._full.reshape(-1)
        self._full_body = self._full[:, : self._n_body]
        self._has_terms = p_full > self._n_body
        self._half_sum = np.zeros(m)
        self._half_diff = np.zeros(m)
        self._zeros = np.zeros(m)
        self._tau = np.zeros(m)

    def _set_structural_zeros(self, structural_zeros: Sequence[str]) -> None:
        """Check the full parameters declared zero by construction: known names, value 0."""
        with blame("structural_zeros"):
            if isinstance(structural_zeros, str) or not all(
                isinstance(z, str) for z in structural_zeros
            ):
                raise InvalidArgumentError(
                    f"{self.name}: structural_zeros={structural_zeros!r} is not a list of "
                    "full parameter names",
                    value=structural_zeros,
                    valid=f"names from {list(self.full_parameter_names)}",
                )
            values = dict(zip(self.full_parameter_names, self._current_full_parameters()))
            for z in structural_zeros:
                if z not in values:
                    raise InvalidArgumentError(
                        f"{self.name}: structural_zeros names {z!r}, not a full parameter",
                        value=z,
                        valid=f"names from {list(self.full_parameter_names)}",
                    )
                if abs(values[z]) > 1e-12:
                    raise InvalidArgumentError(
                        f"{self.name}: {z} = {values[z]:.6g} in the model, so it is not a "
                        "structural zero (e.g. a centre of mass off the link's axis)",
                        value=z,
                        valid="parameters whose value in the model is 0",
                    )
        #: Full parameters declared zero by construction (dropped from the base set).
        self.structural_zeros = tuple(structural_zeros)

    def _set_parameterisation(
        self,
        parameterization: str,
        base: BaseParameters | None,
        nominal_full_parameters: np.ndarray | None,
    ) -> None:
        """The parameterisation used ("base" or "full"), its columns and the parameter values."""
        full_parameters = self._current_full_parameters()
        if nominal_full_parameters is None:
            nominal_full_parameters = full_parameters
        p_full = len(self.full_parameter_names)
        m = self.dof
        if parameterization == "base":
            if base is None:
                base = find_base_parameters(
                    self._sample_full_regressors(),
                    self.full_parameter_names,
                    structural_zeros=self.structural_zeros,
                )
            self._base: BaseParameters | None = base
            self._columns = np.ascontiguousarray(base.columns)
            self.full_to_base = base.full_to_base
            self.parameter_names = base.names
        else:
            self._base = None
            self._columns = np.arange(p_full)
            self.full_to_base = read_only(np.eye(p_full))
            self.parameter_names = self.full_parameter_names
        self.n_parameters = len(self.parameter_names)
        self.full_parameters = read_only(full_parameters)
        self.parameters = read_only(self.full_to_base @ full_parameters)
        self.nominal_full_parameters = read_only(np.array(nominal_full_parameters))
        self.nominal_parameters = read_only(self.full_to_base @ nominal_full_parameters)
        self._take_columns = parameterization == "base"
        self._shape = (m, self.n_parameters)
        self._flat_columns = (np.arange(m)[:, None] * p_full + self._columns[None, :]).ravel()

    def _set_basis(self, basis: ParameterBasis | str | None) -> None:
        """The user's basis of the identifiable parameters (checked to span them), or None."""
        from .basis import ParameterBasis, basis_by_name

        robot = cast("Robot", self)  # this mixin is only ever part of a Robot
        with blame("basis"):
            if isinstance(basis, str):
                basis = basis_by_name(basis, robot)
            if basis is not None and not isinstance(basis, ParameterBasis):
                raise InvalidArgumentError(
                    f"{self.name}: basis = {basis!r} is not a ParameterBasis nor a basis name",
                    value=basis,
                    valid="None, a lagcons.models.basis.ParameterBasis or a name ('slotine_li')",
                )
        #: The basis the adaptive gain is written in (:mod:`lagcons.models.basis`), checked
        #: against this robot; None: the structural base parameters themselves.
        self.basis: BoundBasis | None = None if basis is None else basis.bind(robot)

    @property
    def parameters_in_basis(self) -> np.ndarray:
        """The true parameters in :attr:`basis` (theta = T theta_full); :attr:`parameters`
        when there is none."""
        if self.basis is None:
            return self.parameters
        return read_only(self.basis.from_base(self.parameters))

    # ------------------------------------------------------------------ checks and samples
    def mass_matrix_min_eigenvalue(self, n_samples: int = 64, seed: int = 0) -> float:
        """Smallest eigenvalue of M(q) [kg m^2] over ``n_samples`` random q in the joint range.

        q is uniform within the joint limits (clipped to [-pi, pi] rad for
        revolute joints, [-1, 1] m for unbounded prismatic ones); the neutral
        q = 0 is included. An estimate (an upper bound of the true minimum).
        """
        if not (
            isinstance(n_samples, (int, np.integer))
            and not isinstance(n_samples, bool)
            and n_samples >= 1
        ):
            raise InvalidArgumentError(
                f"n_samples={n_samples!r} must be a positive integer", value=n_samples, valid=">= 1"
            )
        rng = np.random.default_rng(seed)
        smallest = math.inf
        for q in self._sample_positions(rng, n_samples):
            smallest = min(smallest, float(np.linalg.eigvalsh(self.mass_matrix(q))[0]))
        return smallest

    def _position_box(self) -> tuple[np.ndarray, np.ndarray]:
        prismatic = np.array(
            [
                self.model.joints[j].shortname().startswith("JointModelP")
                for j in range(1, self.model.njoints)
            ]
        )
        reach = np.where(prismatic, 1.0, math.pi)
        low = np.clip(self.lower_limits, -reach, reach)
        high = np.clip(self.upper_limits, -reach, reach)
        return low, np.maximum(high, low)

    def _sample_positions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        low, high = self._position_box()
        samples = rng.uniform(low, high, size=(n, self.dof))
        samples[0] = np.clip(0.0, low, high)
        return samples

    def _sample_full_regressors(self) -> np.ndarray:
        """Full regressors at random states, stacked: shape (N m, p_full)."""
        rng = np.random.default_rng(20240611)
        n = max(30, math.ceil(4 * self._full.shape[1] / self.dof))
        blocks = []
        for q in self._sample_positions(rng, n):
            v, zeta, zeta_dot = rng.standard_normal((3, self.dof))
            blocks.append(np.array(self._full_regressor(q, v, zeta, zeta_dot)))
        return np.vstack(blocks)

    def _current_full_parameters(self) -> np.ndarray:
        body = [self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)]
        return np.concatenate(
            [
                *body,
                self.damping[self._damping_rows],
                self.coulomb_friction[self._coulomb_rows],
                self.armature[self._armature_rows],
            ]
        )

    def _check_inertias(self) -> None:
        """Refuse a link whose inertia is unphysical or makes M singular (name the link)."""
        for j in range(1, self.model.njoints):
            inertia = self.model.inertias[j]
            link = self.link_names[j - 1]
            rotational = np.asarray(inertia.inertia)
            eigenvalues = np.linalg.eigvalsh(0.5 * (rotational + rotational.T))
            scale = max(1e-12, float(np.max(np.abs(eigenvalues))))
            problem = None
            if not inertia.mass >= 0.0:
                problem = f"mass {inertia.mass:g} kg is negative"
            elif eigenvalues[0] < -1e-9 * scale:
                problem = (
                    f"rotational inertia has a negative eigenvalue ({eigenvalues[0]:.3g} kg m^2)"
                )
            elif eigenvalues[2] > eigenvalues[0] + eigenvalues[1] + 1e-9 * scale:
                problem = (
                    "principal moments violate the triangle inequality "
                    f"({', '.join(f'{e:.3g}' for e in eigenvalues)} kg m^2)"
                )
            if problem:
                raise InertiaError(
                    f"{self.name}: link '{link}' (with the links fixed to it): {problem}",
                    value=link,
                    valid="mass >= 0 and a physically consistent, positive semi-definite inertia",
                )
        rng = np.random.default_rng(7)
        for q in self._sample_positions(rng, 8):
            mass = self.mass_matrix(q)
            eigenvalues, vectors = np.linalg.eigh(mass)
            if not eigenvalues[0] > 1e-12 * max(1.0, float(eigenvalues[-1])):
                k = int(np.argmax(np.abs(vectors[:, 0])))
                link = self.link_names[k]
                raise InertiaError(
                    f"{self.name}: the mass matrix is singular or not positive definite "
                    f"(smallest eigenvalue {eigenvalues[0]:.3g} at q={np.round(q, 3).tolist()}); "
                    f"link '{link}' moved by joint '{self.joint_names[k]}' has (nearly) no mass or "
                    "inertia about the joint axis",
                    value=link,
                    valid="links whose inertia makes M positive definite",
                )
