"""A fleet: the robots, their layout, and their physics for every robot in one call.

:class:`Fleet` holds n robots (``lagcons.Robot``, any URDF each) and evaluates
their rigid-body quantities batched, on arrays whose first axis is the robot:

    M(q) (n, m, m), M(q)^-1 b, g(q), C(q, v) v, Y(q, v, zeta, zeta') theta,
    Y^T s, forward and inverse dynamics, kinetic energy, frame placements
    and Jacobians in the world frame.

**Layout.** Joint arrays are padded: shape (n, m) with m = max_i m_i, robot i's
joints in columns ``0 .. m_i - 1`` (``fleet.dofs[i] = m_i``, ``fleet.mask``);
padded entries of inputs are ignored and those of outputs are 0, so robots of
different dof share one fleet (a 7-dof panda, a 6-dof UR5 and a planar arm).
When every robot has the same dof (joint-space consensus needs it) there is no
padding. Parameters are ragged: robot i's p_i base parameters sit at
``theta[fleet.theta_offsets[i]:fleet.theta_offsets[i + 1]]`` of one flat array
(n_theta = sum p_i), as in the simulator's state.

**Physics.** ``physics="compiled"`` evaluates with lagcons's C++ kernel
(:mod:`lagcons.kernel`: one call for the fleet, robots split across threads),
``"numpy"`` with Pinocchio's Python bindings robot by robot (the reference the
tests hold the kernel to), ``"auto"`` (default) compiled when it is built. Both
give the same numbers to rounding. Y theta and Y^T s come from one O(n) pass of
motions and forces per robot in the compiled form (Y is never formed) and from
two ``computeJointTorqueRegressor`` calls in the numpy form.

The robots' bases stand at ``base_placements`` (n, 4, 4) [m] in the world
(default: every base at the origin); frame quantities are in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from .._validation import plural, real_array
from ..errors import InvalidArgumentError, JointNotFoundError

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["Fleet", "as_fleet"]

Physics = Literal["auto", "compiled", "numpy"]
_PHYSICS = ("auto", "compiled", "numpy")


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class Fleet:
    """n robots and their batched physics (see the module docstring).

    Parameters
    ----------
    robots:
        The robots (``lagcons.Robot``); the same object may appear several times.
    physics:
        ``"auto"`` (compiled when the kernel is built), ``"compiled"`` or ``"numpy"``.
    base_placements:
        (n, 4, 4) homogeneous transforms of the bases in the world [m], or None
        (identity).
    threads:
        Compiled physics only: robots split across up to this many threads in one
        call (default 1).

    Attributes: ``robots``, ``n``, ``dofs`` (n,), ``m`` (max dof), ``uniform``
    (every dof equal), ``mask`` (n, m) bool, ``n_parameters`` (n,),
    ``theta_offsets`` (n + 1,), ``n_theta``, ``physics`` (what runs), ``base_placements``.
    """

    def __init__(
        self,
        robots: Sequence[Robot],
        *,
        physics: Physics = "auto",
        base_placements: npt.ArrayLike | None = None,
        threads: int = 1,
    ) -> None:
        from ..models.robot import Robot

        robots = list(robots)
        if not robots:
            raise InvalidArgumentError("the fleet is empty", value=[], valid="at least one robot")
        for i, r in enumerate(robots):
            if not isinstance(r, Robot):
                raise InvalidArgumentError(
                    f"robots[{i}] is a {type(r).__name__}, not a lagcons.Robot",
                    value=type(r).__name__,
                    valid="lagcons.Robot (Robot.from_urdf, Robot.from_example_robot_data)",
                )
        if physics not in _PHYSICS:
            raise InvalidArgumentError(
                f"physics={physics!r} is not one of {', '.join(map(repr, _PHYSICS))}",
                value=physics,
                valid=_PHYSICS,
            )
        self.robots: tuple[Robot, ...] = tuple(robots)
        n = self.n = len(robots)
        self.dofs = _read_only(np.array([int(r.dof) for r in robots], dtype=np.intp))
        self.m = int(self.dofs.max())
        self.uniform = bool(np.all(self.dofs == self.m))
        self.mask = _read_only(np.arange(self.m)[None, :] < self.dofs[:, None])
        self.n_parameters = _read_only(
            np.array([int(r.n_parameters) for r in robots], dtype=np.intp)
        )
        self.theta_offsets = _read_only(
            np.concatenate([[0], np.cumsum(self.n_parameters)]).astype(np.intp)
        )
        self.n_theta = int(self.theta_offsets[-1])
        if base_placements is None:
            placements = np.tile(np.eye(4), (n, 1, 1))
        else:
            placements = real_array(
                base_placements,
                "base_placements",
                shape=(n, 4, 4),
                hint=f": one 4x4 transform per robot ({plural(n, 'robot')})",
                unit="m",
            ).copy()
        self.base_placements = _read_only(placements)
        self.names = tuple(str(r.name) for r in robots)
        self._frame_ids: dict[tuple[str, ...], tuple[int, ...]] = {}
        self._physics = _make_physics(self, physics, threads)
        self.physics: str = self._physics.name

    def __repr__(self) -> str:
        dofs = self.m if self.uniform else self.dofs.tolist()
        return f"Fleet({plural(self.n, 'robot')}, dof={dofs}, physics={self.physics!r})"

    def __len__(self) -> int:
        return self.n

    # -- arrays ----------------------------------------------------------------------
    def zeros(self) -> np.ndarray:
        """A new (n, m) array of zeros (one row per robot, padded)."""
        return np.zeros((self.n, self.m))

    def joint_array(self, value: npt.ArrayLike, name: str, unit: str = "") -> np.ndarray:
        """``value`` checked as a finite (n, m) array [unit], padded entries set to 0."""
        out = real_array(
            value,
            name,
            shape=(self.n, self.m),
            expected=f"(n, m) = ({self.n}, {self.m})",
            hint=f": one row per robot ({plural(self.n, 'robot')}), one column per joint"
            + ("" if self.uniform else " (padded to the largest dof)"),
            unit=unit,
        )
        if not self.uniform:
            out = np.where(self.mask, out, 0.0)
        return out

    def theta_of(self, theta: np.ndarray, i: int) -> np.ndarray:
        """Robot i's p_i parameters in a flat (n_theta,) array (a view)."""
        return theta[self.theta_offsets[i] : self.theta_offsets[i + 1]]

    def parameters(self, which: str = "true") -> np.ndarray:
        """Every robot's base parameters, flat (n_theta,): ``"true"`` (the plant's) or
        ``"nominal"``."""
        attr = {"true": "parameters", "nominal": "nominal_parameters"}.get(which)
        if attr is None:
            raise InvalidArgumentError(f"which={which!r}", value=which, valid="'true' or 'nominal'")
        return np.concatenate([np.asarray(getattr(r, attr), dtype=float) for r in self.robots])

    # -- dynamics (every robot in one call) ---------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M_i(q_i) [kg m^2] for every robot, (n, m, m) (armature included; 0 off the
        robot's block)."""
        return self._physics.mass_matrix(q)

    def mass_solve(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        """M_i(q_i)^-1 b_i for every robot, (n, m) (the inverse action of M)."""
        return self._physics.mass_solve(q, b)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g_i(q_i) [N m], (n, m)."""
        return self._physics.gravity(q)

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C_i(q_i, v_i) v_i [N m], (n, m) (Pinocchio's Christoffel C)."""
        return self._physics.coriolis(q, v)

    def friction(self, v: np.ndarray) -> np.ndarray:
        """Joint friction D_i v_i + F_c,i tanh(v_i / v_f) [N m], (n, m)."""
        return self._physics.friction(v)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """tau = M a + C v + g + friction [N m], (n, m)."""
        return self._physics.inverse_dynamics(q, v, a)

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Joint accelerations a (n, m) [rad/s^2] under torques tau (n, m) [N m]: the
        solution of M a + C v + g + friction = tau. Written into ``out`` when given."""
        return self._physics.forward_dynamics(q, v, tau, out)

    def slotine_li(
        self,
        q: np.ndarray,
        v: np.ndarray,
        zeta: np.ndarray,
        zeta_dot: np.ndarray,
        theta: np.ndarray | None = None,
        s: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(Y theta (n, m), Y^T s (n_theta,)) with Y_i = Y_i(q_i, v_i, zeta_i, zeta_dot_i)
        the Slotine-Li regressor, Y theta = M zeta' + C(q, v) zeta + g + friction terms.

        ``theta`` is flat (n_theta,) in the robots' base parameters; either product is
        None when its input is None. The results are new arrays.
        """
        return self._physics.slotine_li(q, v, zeta, zeta_dot, theta, s)

    def regressors(
        self, q: np.ndarray, v: np.ndarray, zeta: np.ndarray, zeta_dot: np.ndarray
    ) -> list[np.ndarray]:
        """Y_i (m_i, p_i) for every robot (formed, robot by robot; for checks and tests)."""
        out = []
        for i, r in enumerate(self.robots):
            d = int(self.dofs[i])
            out.append(r.regressor(q[i, :d], v[i, :d], zeta[i, :d], zeta_dot[i, :d]))
        return out

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """v_i^T M_i(q_i) v_i / 2 [J] for every robot, (n,) (armature included)."""
        return self._physics.kinetic_energy(q, v)

    # -- kinematics ------------------------------------------------------------------------
    def frame_ids(self, frames: str | Sequence[str]) -> tuple[int, ...]:
        """Pinocchio frame ids of one frame name for every robot, or one name per robot.

        :class:`~lagcons.errors.JointNotFoundError` names an unknown frame and the robot's
        frames.
        """
        names = [frames] * self.n if isinstance(frames, str) else list(frames)
        key = tuple(names) if all(isinstance(name, str) for name in names) else None
        cached = self._frame_ids.get(key) if key is not None else None
        if cached is not None:
            return cached
        if len(names) != self.n:
            raise InvalidArgumentError(
                f"{plural(len(names), 'frame name')} for {plural(self.n, 'robot')}",
                value=len(names),
                valid=f"one name, or {self.n} (one per robot)",
            )
        ids = []
        for i, (r, name) in enumerate(zip(self.robots, names)):
            if not isinstance(name, str) or not r.model.existFrame(name):
                available = [f.name for f in r.model.frames][1:]
                raise JointNotFoundError(
                    f"robot {i} ({r.name}) has no frame {name!r}; its frames: "
                    f"{', '.join(available)}",
                    value=name,
                    valid=available,
                )
            ids.append(int(r.model.getFrameId(name)))
        if key is not None:
            self._frame_ids[key] = tuple(ids)
        return tuple(ids)

    def frame_placements(self, q: np.ndarray, frames: str | Sequence[str]) -> np.ndarray:
        """(n, 4, 4) placement of each robot's frame in the world [m] (base placement
        applied)."""
        return self._physics.frame_placements(q, self.frame_ids(frames))

    def frame_jacobians(self, q: np.ndarray, frames: str | Sequence[str]) -> np.ndarray:
        """(n, 6, m) Jacobian of each robot's frame, world-aligned at the frame's origin:
        rows 0-2 the linear velocity [m/s per rad/s], 3-5 the angular velocity, in the
        world's axes; 0 in padded columns."""
        return self._physics.frame_jacobians(q, self.frame_ids(frames))

    def frame_bias_accelerations(
        self, q: np.ndarray, v: np.ndarray, frames: str | Sequence[str]
    ) -> np.ndarray:
        """(n, 6) J'(q, v) v of each frame (the classical acceleration at zero joint
        acceleration), world-aligned, linear then angular [m/s^2, rad/s^2]."""
        return self._physics.frame_bias_accelerations(q, v, self.frame_ids(frames))

    # -- the compiled kernel's view -----------------------------------------------------
    @property
    def native(self) -> Any:
        """The kernel's fleet object (compiled physics only), else None."""
        return getattr(self._physics, "native", None)

    def native_model(self) -> Any:
        """The kernel's fleet object, built on first use even when this fleet's physics is
        numpy (the compiled closed loops need it); None when the kernel is not built."""
        from .. import kernel

        if self.native is not None:
            return self.native
        if not kernel.available():
            return None
        cached = getattr(self, "_native_model", None)
        if cached is None:
            from .compiled_physics import build_native

            cached = self._native_model = build_native(self)
        return cached


def as_fleet(robots: Sequence[Robot] | Fleet) -> Fleet:
    """``robots`` as a :class:`Fleet` (a Fleet is returned as it is)."""
    return robots if isinstance(robots, Fleet) else Fleet(robots)


def _make_physics(fleet: Fleet, physics: str, threads: int) -> Any:
    from .. import kernel
    from .numpy_physics import NumpyPhysics

    if physics == "numpy" or (physics == "auto" and not kernel.available()):
        return NumpyPhysics(fleet)
    if not kernel.available():
        raise InvalidArgumentError(
            f"physics='compiled': {kernel.missing()}",
            value=physics,
            valid="physics='numpy' or 'auto'",
        )
    from .compiled_physics import CompiledPhysics

    return CompiledPhysics(fleet, threads)
