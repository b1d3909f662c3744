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
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from .._validation import blame, is_integer, positive_number, real_array
from ..errors import (
    InvalidArgumentError,
    RobotModelError,
    UnsupportedJointError,
)
from .base_parameters import BaseParameters
from .basis import ParameterBasis
from .example_robots import example_robot
from .loading import load_reduced_model
from .regressor_layout import (
    LAYOUT_INDEX_FIELDS,
    JointTermColumns,
    RegressorLayout,
)
from .robot_parameters import BODY_PARAMETER_NAMES, RobotParameters
from .urdf import UrdfJoint

__all__ = ["Robot", "RegressorLayout", "JointTermColumns", "BODY_PARAMETER_NAMES"]

_PARAMETERIZATIONS = ("base", "full")
_COULOMB_MODES = ("smooth", "ignore", "refuse")
_JOINT_TERMS = ("present", "all")


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _choice(value: object, name: str, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise InvalidArgumentError(
            f"{name}={value!r} is not valid; choose one of {', '.join(map(repr, valid))}",
            value=value,
            valid=valid,
        )


def _finite_vector(
    value: object, name: str, size: int, unit: str = "", hint: str = ""
) -> np.ndarray:
    """A finite real vector of shape (size,); a scalar is repeated."""
    return real_array(
        value, name, shape=(size,), broadcast_scalar=True, unit=unit, hint=hint
    ).copy()


class Robot(RobotParameters):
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
        self.lower_limits = _read_only(np.array([j.lower for j in joints], dtype=float))
        self.upper_limits = _read_only(np.array([j.upper for j in joints], dtype=float))
        self.velocity_limits = _read_only(np.array([j.velocity for j in joints], dtype=float))
        self.effort_limits = _read_only(np.array([j.effort for j in joints], dtype=float))

    def _set_joint_terms(self, joints: Sequence[UrdfJoint], coulomb_friction: str) -> None:
        """Damping, Coulomb friction (kept, refused or ignored) and armature of each joint."""
        self.damping = _read_only(np.array([j.damping for j in joints], dtype=float))
        coulomb = np.array([j.friction for j in joints], dtype=float)
        with_friction = [n for n, f in zip(self.joint_names, coulomb, strict=True) if f != 0.0]
        if with_friction and coulomb_friction == "refuse":
            named = [f"{n} ({f:g})" for n, f in zip(self.joint_names, coulomb, strict=True) if f]
            raise RobotModelError(
                f"{self.name}: joints with Coulomb friction: {', '.join(named)}; pass "
                "coulomb_friction='smooth' to model it as F_c tanh(v / friction_velocity) "
                "or 'ignore' to drop it",
                value=named,
                valid=_COULOMB_MODES,
            )
        if with_friction and coulomb_friction == "ignore":
            warnings.warn(
                f"{self.name}: Coulomb friction of joints {with_friction} is ignored "
                "(coulomb_friction='ignore')",
                UserWarning,
                stacklevel=4,  # the caller of from_urdf
            )
            coulomb[:] = 0.0
        self.coulomb_friction = _read_only(coulomb)
        self._joints = tuple(
            dataclasses.replace(j, friction=float(f)) for j, f in zip(joints, coulomb, strict=True)
        )
        self.armature = _read_only(np.array(self.model.armature, dtype=float))
        self._has_friction = bool(np.any(self.damping != 0.0) or np.any(coulomb != 0.0))

    def _set_layout(self) -> None:
        """The regressor's assembly (:class:`RegressorLayout`), for batched evaluation."""
        idx = {
            key: _read_only(np.asarray(getattr(self, f"_{key}"), dtype=np.intp))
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
        _choice(parameterization, "parameterization", _PARAMETERIZATIONS)
        _choice(coulomb_friction, "coulomb_friction", _COULOMB_MODES)
        _choice(joint_terms, "joint_terms", _JOINT_TERMS)
        with blame("gravity"):
            gravity_vector = _finite_vector(gravity, "gravity", 3, "m/s^2", ": (g_x, g_y, g_z)")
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

    def with_parameters_scaled(
        self,
        scale: float | Sequence[float] | None = None,
        *,
        seed: int | None = None,
        spread: float = 0.1,
    ) -> Robot:
        """The same arm built slightly differently: each link's mass and inertia scaled.

        Parameters
        ----------
        scale:
            Factor per link (shape (n_links,), ordered as :attr:`link_names`)
            or one for all, > 0. Default: ``1 + spread * U(-1, 1)`` per link,
            drawn from ``numpy.random.default_rng(seed)``.
        seed:
            Seed of the random factors (reproducible); ignored when ``scale`` is given.
        spread:
            Half-width of the random factors, in [0, 1).

        The centres of mass stay put (all 10 parameters of a body scale by its
        factor); joint damping, friction and armature are unchanged. The new
        robot's :attr:`nominal_parameters` are this robot's nominal ones, so a
        controller can start from theta_hat(0) = nominal.
        """
        n_links = len(self.link_names)
        if scale is None:
            if not (
                isinstance(spread, (int, float))
                and not isinstance(spread, bool)
                and 0.0 <= spread < 1.0
            ):
                raise InvalidArgumentError(
                    f"spread={spread!r} must be in [0, 1)", value=spread, valid="[0, 1)"
                )
            if seed is not None and (not is_integer(seed, 0)):
                raise InvalidArgumentError(
                    f"seed={seed!r} is not a non-negative integer (nor None)",
                    value=seed,
                    valid="None or an integer >= 0",
                )
            rng = np.random.default_rng(seed)
            factors = 1.0 + spread * rng.uniform(-1.0, 1.0, n_links)
        else:
            per_link = f": one factor per link ({', '.join(self.link_names)})"
            factors = _finite_vector(scale, "scale", n_links, hint=per_link)
            if np.any(factors <= 0):
                raise InvalidArgumentError(
                    f"scale={factors.tolist()} must be positive", value=factors, valid="> 0"
                )
        model = self.model.copy()
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            s = float(factors[j - 1])
            model.inertias[j] = pin.Inertia(s * inertia.mass, inertia.lever, s * inertia.inertia)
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

    def with_basis(self, basis: ParameterBasis | str | None) -> Robot:
        """The same robot with another :attr:`basis` (checked, as in :meth:`from_urdf`)."""
        import copy

        out = copy.copy(self)
        out._set_basis(basis)
        return out

    def with_frame(
        self,
        name: str,
        parent: str,
        translation: Sequence[float],
        *,
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> Robot:
        """The same robot with one more frame: ``name``, rigidly attached to frame ``parent``
        at ``translation`` [m] (and roll-pitch-yaw ``rpy`` [rad]) in that frame: a tool point
        for task-space laws on a model that has none (the paper's arms end at ``link2``'s
        origin; their tip is ``with_frame("tip", "link2", [1, 0, 0])``). The dynamics are
        unchanged."""
        from ..errors import JointNotFoundError

        if not isinstance(name, str) or not name or self.model.existFrame(name):
            raise InvalidArgumentError(
                f"frame name {name!r} is empty or already a frame of {self.name}",
                value=name,
                valid="a new, non-empty frame name",
            )
        if not isinstance(parent, str) or not self.model.existFrame(parent):
            available = [f.name for f in self.model.frames][1:]
            raise JointNotFoundError(
                f"{self.name} has no frame {parent!r}; its frames: {', '.join(available)}",
                value=parent,
                valid=available,
            )
        xyz = _finite_vector(translation, "translation", 3, "m")
        angles = _finite_vector(rpy, "rpy", 3, "rad")
        model = self.model.copy()
        parent_id = model.getFrameId(parent)
        frame = model.frames[parent_id]
        placement = frame.placement * pin.SE3(pin.rpy.rpyToMatrix(*angles), xyz)
        model.addFrame(
            pin.Frame(name, frame.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
        )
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

    # ------------------------------------------------------------------ properties
    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the base frame [m/s^2], shape (3,) (a copy)."""
        return _read_only(np.array(self.model.gravity.linear))

    @property
    def n_full_parameters(self) -> int:
        """Number of parameters of the full parameterisation."""
        return len(self.full_parameter_names)

    def __repr__(self) -> str:
        return (
            f"Robot(name={self.name!r}, dof={self.dof}, parameterization={self.parameterization!r},"
            f" n_parameters={self.n_parameters})"
        )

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
