"""A fixed-base robot from a URDF as an uncertain Lagrangian system, with its Slotine-Li regressor.

The plant, for m joints, q and v real vectors of length m (one entry per joint;
a continuous joint's entry is a plain angle)::

    M(q) a + C(q, v) v + g(q) + D v + F_c tanh(v / v_f) = tau

with M the mass matrix (rotor inertia, Pinocchio's ``armature``, included on
its diagonal), C Pinocchio's Coriolis matrix (M' - 2C skew-symmetric), g the
generalised gravity, D the URDF's viscous ``damping`` and F_c its Coulomb
``friction``, smoothed with ``tanh(v / v_f)`` (``friction_velocity`` v_f).

The regressor Y(q, v, zeta, zeta_dot) (m, p) is linear in the parameters::

    Y theta = M(q) zeta_dot + C(q, v) zeta + g(q) + D v + F_c tanh(v / v_f)

It is built from two calls of Pinocchio's joint-torque regressor R (exact,
because the Christoffel C is a symmetric bilinear form)::

    Y_body = R_g(q, (v + zeta) / 2, zeta_dot) - R_0(q, (v - zeta) / 2, 0)

(R_0 on a copy of the model with zero gravity), plus one column per joint
term: ``v_j`` for damping, ``tanh(v_j / v_f)`` for Coulomb friction and
``zeta_dot_j`` for armature.

Parameterisations: ``"full"`` is 10 parameters per body in Pinocchio's order
(m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz; inertia about the
joint frame's origin, fixed links merged into their parent), followed by the
joint terms; ``"base"`` keeps the identifiable combinations only (see
:mod:`lagcons.models.base_parameters`), with ``theta_base = full_to_base @ theta_full``.

The class is in parts: this module holds its construction (the URDF's model, coordinates,
limits and joint terms; the constructors); :mod:`lagcons.models.robot_dynamics` the dynamics
and the regressor, :mod:`lagcons.models.robot_parameters` the parameterisation,
:mod:`lagcons.models.robot_variants` the changed copies (scaled inertias, another basis, one
more frame) and :mod:`lagcons.models.robot_checks` the argument checks they share.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from .._validation import blame, positive_number
from ..errors import RobotModelError, UnsupportedJointError
from .base_parameters import BaseParameters
from .basis import ParameterBasis
from .example_robots import example_robot
from .loading import load_reduced_model
from .regressor_layout import (
    LAYOUT_INDEX_FIELDS,
    JointTermColumns,
    RegressorLayout,
)
from .robot_checks import (
    COULOMB_MODES,
    JOINT_TERMS,
    PARAMETERIZATIONS,
    choice,
    finite_vector,
    read_only,
)
from .robot_dynamics import RobotDynamics
from .robot_parameters import BODY_PARAMETER_NAMES, RobotParameters
from .robot_variants import RobotVariants
from .urdf import UrdfJoint

__all__ = ["Robot", "RegressorLayout", "JointTermColumns", "BODY_PARAMETER_NAMES"]


class Robot(RobotDynamics, RobotVariants, RobotParameters):
    """A fixed-base, fully actuated robot as a Lagrangian system with a linear parameterisation.

    Build it with :meth:`from_urdf` or :meth:`from_example_robot_data`.
    Positions q [rad or m], velocities v [rad/s or m/s], accelerations and
    torques tau [N m or N] are all arrays of shape (m,), m = :attr:`dof`,
    ordered as :attr:`joint_names`.

    ``model``/``data`` (Pinocchio) are the reduced model that is simulated
    (locked joints removed, fixed joints merged); ``data`` is not thread-safe,
    so use one Robot per thread.
    """

    def __init__(
        self,
        *,
        model: pin.Model,
        visual_model: pin.GeometryModel | None,
        collision_model: pin.GeometryModel | None,
        joints: Sequence[UrdfJoint],
        urdf_path: Path | None,
        package_dirs: Sequence[str],
        parameterization: str,
        name: str,
        coulomb_friction: str,
        friction_velocity: float,
        joint_terms: str,
        base: BaseParameters | None = None,
        nominal_full_parameters: np.ndarray | None = None,
        structural_zeros: Sequence[str] = (),
        basis: ParameterBasis | str | None = None,
    ) -> None:
        """Wrap a reduced Pinocchio model (use the ``from_*`` constructors instead)."""
        self.name = name
        self.parameterization = parameterization
        self.friction_velocity = float(friction_velocity)
        self.joint_terms = joint_terms
        self._set_models(model, visual_model, collision_model, urdf_path, package_dirs, joints)
        self._set_coordinates()
        self._set_limits(joints)
        self._set_joint_terms(joints, coulomb_friction)
        self._check_inertias()
        self._set_full_parameterisation(joint_terms)
        self._set_structural_zeros(structural_zeros)
        self._set_parameterisation(parameterization, base, nominal_full_parameters)
        self._set_layout()
        self._set_basis(basis)

    # ------------------------------------------------------------------ construction steps
    def _set_models(
        self,
        model: pin.Model,
        visual_model: pin.GeometryModel | None,
        collision_model: pin.GeometryModel | None,
        urdf_path: Path | None,
        package_dirs: Sequence[str],
        joints: Sequence[UrdfJoint],
    ) -> None:
        """The Pinocchio models and data (with a zero-gravity copy for R_0), names, sizes."""
        self.model = model
        self.data = model.createData()
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self.dof = model.nv
        self.joint_names = tuple(model.names[1:])
        self.link_names = tuple(joint.child for joint in joints)
        self._model0 = model.copy()
        self._model0.gravity.linear = np.zeros(3)
        self._data0 = self._model0.createData()

    def _set_coordinates(self) -> None:
        """Index maps between lagcons's q (one angle per joint) and Pinocchio's (cos, sin)."""
        model = self.model
        plain_q, plain_v, cos_q, cont_v = [], [], [], []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nv != 1 or joint.nq not in (1, 2):
                raise UnsupportedJointError(
                    f"joint '{model.names[j]}' ({joint.shortname()}) has nq={joint.nq}, "
                    f"nv={joint.nv}; lagcons supports one-DOF revolute, continuous and "
                    "prismatic joints",
                    value=model.names[j],
                    valid="one-DOF joints",
                )
            if joint.nq == 1:
                plain_q.append(joint.idx_q)
                plain_v.append(joint.idx_v)
            else:
                cos_q.append(joint.idx_q)
                cont_v.append(joint.idx_v)
        self._plain_q = np.array(plain_q, dtype=np.intp)
        self._plain_v = np.array(plain_v, dtype=np.intp)
        self._cos_q = np.array(cos_q, dtype=np.intp)
        self._sin_q = self._cos_q + 1
        self._cont_v = np.array(cont_v, dtype=np.intp)
        self._has_continuous = bool(cos_q)
        self.continuous_joints = tuple(self.joint_names[k] for k in cont_v)
        self._q_pin = np.zeros(model.nq)

    def _set_limits(self, joints: Sequence[UrdfJoint]) -> None:
        """Position, velocity and effort limits of the URDF (inf where absent)."""
        self.lower_limits = read_only(np.array([j.lower for j in joints], dtype=float))
        self.upper_limits = read_only(np.array([j.upper for j in joints], dtype=float))
        self.velocity_limits = read_only(np.array([j.velocity for j in joints], dtype=float))
        self.effort_limits = read_only(np.array([j.effort for j in joints], dtype=float))

    def _set_joint_terms(self, joints: Sequence[UrdfJoint], coulomb_friction: str) -> None:
        """Damping, Coulomb friction (kept, refused or ignored) and armature of each joint."""
        self.damping = read_only(np.array([j.damping for j in joints], dtype=float))
        coulomb = np.array([j.friction for j in joints], dtype=float)
        with_friction = [n for n, f in zip(self.joint_names, coulomb, strict=True) if f != 0.0]
        if with_friction and coulomb_friction == "refuse":
            named = [f"{n} ({f:g})" for n, f in zip(self.joint_names, coulomb, strict=True) if f]
            raise RobotModelError(
                f"{self.name}: joints with Coulomb friction: {', '.join(named)}; pass "
                "coulomb_friction='smooth' to model it as F_c tanh(v / friction_velocity) "
                "or 'ignore' to drop it",
                value=named,
                valid=COULOMB_MODES,
            )
        if with_friction and coulomb_friction == "ignore":
            warnings.warn(
                f"{self.name}: Coulomb friction of joints {with_friction} is ignored "
                "(coulomb_friction='ignore')",
                UserWarning,
                stacklevel=4,  # the caller of from_urdf
            )
            coulomb[:] = 0.0
        self.coulomb_friction = read_only(coulomb)
        self._joints = tuple(
            dataclasses.replace(j, friction=float(f)) for j, f in zip(joints, coulomb, strict=True)
        )
        self.armature = read_only(np.array(self.model.armature, dtype=float))
        self._has_friction = bool(np.any(self.damping != 0.0) or np.any(coulomb != 0.0))

    def _set_layout(self) -> None:
        """The regressor's assembly (:class:`RegressorLayout`), for batched evaluation."""
        idx = {
            key: read_only(np.asarray(getattr(self, f"_{key}"), dtype=np.intp))
            for key in LAYOUT_INDEX_FIELDS
        }
        #: The regressor's assembly, for batched evaluation (:class:`RegressorLayout`).
        self.layout = RegressorLayout(
            model=self.model,
            data=self.data,
            model0=self._model0,
            data0=self._data0,
            n_body=int(self._n_body),
            p_full=len(self.full_parameter_names),
            friction_velocity=float(self.friction_velocity),
            **idx,
        )

    def _with_model(self, model: pin.Model) -> Robot:
        """This robot on another (changed) Pinocchio model: the same joints, options, base
        parameters, nominal parameters and basis (used by the variants, robot_variants.py)."""
        return Robot(
            model=model,
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            joints=self._joints,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            parameterization=self.parameterization,
            name=self.name,
            coulomb_friction="smooth",
            friction_velocity=self.friction_velocity,
            joint_terms=self.joint_terms,
            base=self._base,
            nominal_full_parameters=self.nominal_full_parameters,
            structural_zeros=self.structural_zeros,
            basis=None if self.basis is None else self.basis.basis,
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(
        cls,
        path_or_xml: str | Path,
        *,
        package_dirs: Sequence[str | Path] | None = None,
        locked_joints: Sequence[str] | Mapping[str, float] = (),
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        parameterization: Literal["base", "full"] = "base",
        name: str | None = None,
        armature: float | Sequence[float] | None = None,
        coulomb_friction: Literal["smooth", "ignore", "refuse"] = "smooth",
        friction_velocity: float = 0.01,
        joint_terms: Literal["present", "all"] = "present",
        load_geometry: bool = True,
        structural_zeros: Sequence[str] = (),
        basis: ParameterBasis | str | None = None,
    ) -> Robot:
        """Load a robot from a URDF file or URDF text.

        Parameters
        ----------
        path_or_xml:
            Path of a ``.urdf`` file, or URDF text (starting with ``<``).
        package_dirs:
            Folders in which ``package://`` mesh paths are resolved (default:
            the URDF's folder and its two parents). Meshes are needed only for
            ``visual_model``/``collision_model``; when they cannot be found a
            ``UserWarning`` is issued and both are ``None``.
        locked_joints:
            Joint names to freeze at their neutral position (0), or a mapping
            name -> position [rad or m] (plain angle for continuous joints).
        gravity:
            Gravity vector in the base frame [m/s^2], shape (3,).
        parameterization:
            ``"base"`` (identifiable combinations) or ``"full"`` (10 per body + joint terms).
        name:
            The robot's name (default: the URDF's ``<robot name>``).
        armature:
            Rotor inertia per joint [kg m^2], scalar or shape (m,) of the
            reduced model, >= 0 (default: none).
        coulomb_friction:
            How a URDF ``<dynamics friction>`` is treated: ``"smooth"``
            models F_c tanh(v / friction_velocity), ``"ignore"`` drops it
            (with a warning), ``"refuse"`` raises.
        friction_velocity:
            v_f [rad/s or m/s] of the smooth sign, > 0. The smoothed friction
            acts like a damping F_c / v_f near v = 0: an explicit integrator's
            step must resolve it.
        joint_terms:
            ``"present"``: regressor columns for damping, Coulomb friction and
            armature only where the model has them; ``"all"``: for every joint,
            so that an adaptive law can estimate terms the model says are 0.
        load_geometry:
            Load the visual and collision geometry (meshes); ``False`` skips
            it (faster; ``visual_model``/``collision_model`` are then ``None``).
        structural_zeros:
            Full parameter names (from :attr:`full_parameter_names`, e.g.
            ``"link2.mcy"``) that are zero by construction, e.g. a link's centre
            of mass on its axis: the base set drops them (``theta_base`` does not
            estimate them). Each must be 0 in the model, or the load is refused.
        basis:
            The basis an adaptive gain Gamma is written in
            (:class:`lagcons.models.basis.ParameterBasis`, or a name of
            :data:`lagcons.models.basis.BASES` such as ``"slotine_li"``); checked to
            span the identifiable parameters (else the load is refused naming the row
            at fault). The robot still simulates in its base parameters:
            :attr:`basis` maps between them and :func:`lagcons.models.basis.gains_in_base`
            gives the gain the controllers take. Default None: Gamma is in the base
            parameters.
        """
        choice(parameterization, "parameterization", PARAMETERIZATIONS)
        choice(coulomb_friction, "coulomb_friction", COULOMB_MODES)
        choice(joint_terms, "joint_terms", JOINT_TERMS)
        with blame("gravity"):
            gravity_vector = finite_vector(gravity, "gravity", 3, "m/s^2", ": (g_x, g_y, g_z)")
        with blame("friction_velocity"):
            friction_velocity = positive_number(
                friction_velocity, "friction_velocity", unit="rad/s or m/s"
            )
        loaded = load_reduced_model(
            path_or_xml,
            package_dirs=package_dirs,
            locked_joints=locked_joints,
            gravity=gravity_vector,
            armature=armature,
            geometry=load_geometry,
        )
        model, visual, collision = loaded.model, loaded.visual, loaded.collision
        joints, dirs, source = loaded.joints, loaded.package_dirs, loaded.source
        return cls(
            model=model,
            visual_model=visual,
            collision_model=collision,
            joints=joints,
            urdf_path=source.path,
            package_dirs=dirs,
            parameterization=parameterization,
            name=name if name is not None else (source.name or "robot"),
            coulomb_friction=coulomb_friction,
            friction_velocity=friction_velocity,
            joint_terms=joint_terms,
            structural_zeros=structural_zeros,
            basis=basis,
        )

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        *,
        package_dirs: Sequence[str | Path] | None = None,
        locked_joints: Sequence[str] | Mapping[str, float] | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        parameterization: Literal["base", "full"] = "base",
        armature: float | Sequence[float] | None = None,
        coulomb_friction: Literal["smooth", "ignore", "refuse"] = "smooth",
        friction_velocity: float = 0.01,
        joint_terms: Literal["present", "all"] = "present",
        load_geometry: bool = True,
        structural_zeros: Sequence[str] = (),
        basis: ParameterBasis | str | None = None,
    ) -> Robot:
        """Load a model of the example-robot-data package by name (ur5, panda, kinova, ...).

        ``locked_joints=None`` uses the model's default (panda: its two
        fingers, making it a 7-DOF arm); other options as :meth:`from_urdf`.
        The valid names are the keys of :data:`lagcons.EXAMPLE_ROBOTS`.
        """
        path, share, default_locked = example_robot(name)
        return cls.from_urdf(
            path,
            package_dirs=[share] if package_dirs is None else package_dirs,
            locked_joints=default_locked if locked_joints is None else locked_joints,
            gravity=gravity,
            parameterization=parameterization,
            name=name,
            armature=armature,
            coulomb_friction=coulomb_friction,
            friction_velocity=friction_velocity,
            joint_terms=joint_terms,
            load_geometry=load_geometry,
            structural_zeros=structural_zeros,
            basis=basis,
        )

    # ------------------------------------------------------------------ properties
    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the base frame [m/s^2], shape (3,) (a copy)."""
        return read_only(np.array(self.model.gravity.linear))

    @property
    def n_full_parameters(self) -> int:
        """Number of parameters of the full parameterisation."""
        return len(self.full_parameter_names)

    def __repr__(self) -> str:
        return (
            f"Robot(name={self.name!r}, dof={self.dof}, parameterization={self.parameterization!r},"
            f" n_parameters={self.n_parameters})"
        )
