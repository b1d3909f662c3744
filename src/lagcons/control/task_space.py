"""Task-space consensus: agreement on a frame's position in the world, across unlike robots.

Each robot i names a frame (its end effector, ``frames[i]``); p_i(q_i) is that frame's
origin in the world [m] (the robot's base placement applied, :class:`lagcons.Fleet`),
J_i(q_i) (3, m_i) its linear Jacobian, world-aligned. The laws seek
p_i - d_i = p_j - d_j (formation offsets d_i [m], :mod:`lagcons.control.formation`) and,
with a leader, p_i - d_i = p_0(t): a 7-dof panda, a 6-dof UR5 and a planar arm can share
one network (``mixed_dof``), since what they send is 3 numbers each.

:class:`TaskSpaceDynamicFeedback` is the paper's law in task space, adaptive, with the
Slotine-Li reference velocity taken through the Jacobian. With x_i = p_i - d_i,
x_i' = J_i v_i - d_i', robot i sends xi_i = x_i' + alpha x_i (3 numbers; a leader sends
p_0' + alpha p_0) and, from e_i = sum_j w_ij [xi_i - xi_j(t - T_ij)]:

    z_i'         = -alpha x_i' - e_i                  (the paper's eq. (3), in task space)
    r_i          = z_i + d_i'                         (the task velocity wanted of p_i)
    zeta_i'      = J#_i [r_i' - J_i'(q_i, v_i) zeta_i + lambda_r (r_i - J_i zeta_i)]
                   - k_n (I - J#_i J_i) zeta_i
    s_i          = v_i - zeta_i
    tau_i        = -K_i s_i + Y_i(q_i, v_i, zeta_i, zeta_i') theta_hat_i
    theta_hat_i' = -Gamma_i Y_i^T s_i

The joint reference velocity zeta_i is a state (dynamic feedback, as the paper's z_i):
it follows J#_i r_i through a first-order filter of rate lambda_r = ``reference_gain``
instead of being J#_i r_i itself, so its rate zeta_i' is computed, never differentiated
(no derivative of the pseudo-inverse), and the Slotine-Li identity
M s' + C s = -K s + Y (theta_hat - theta) holds exactly: V_i = s^T M s / 2 +
dtheta^T Gamma^-1 dtheta / 2 has V_i' = -s^T K s, as in the proof of Theorem 1.
Where J_i J#_i = I (away from singularities, for a robot whose frame can move in 3D),
J_i zeta_i -> r_i at the rate lambda_r, p_i' = J_i zeta_i + J_i s_i, and the paper's
argument goes through with s_i replaced by J_i s_i + (J_i zeta_i - r_i).
J_i'(q, v) zeta is exact: the position Jacobian is a gradient, so J'(q, v) zeta is the
symmetric Hessian of p at (v, zeta), (b(v + zeta) - b(v - zeta)) / 4 with b(u) the
frame's acceleration at zero joint acceleration and velocity u.

**Singularities** (the damped pseudo-inverse, :func:`damped_pinv`): J# = J^T h(J J^T)
with h(mu) = 1 / (mu + lambda^2(mu)) on the eigenvalues mu = sigma^2 of J J^T, and
lambda^2 = lambda_0^2 (1 - sigma^2 / sigma_0^2) below the threshold sigma < sigma_0
(``pinv_threshold`` [m/rad]), 0 above it (Nakamura's variable damping): the exact
pseudo-inverse where the arm is well conditioned, a bounded gain 1 / lambda_0
(``pinv_damping``) along directions that vanish. A direction the frame cannot move in
at all (the planar arm's out-of-plane axis: sigma = 0) gets no command: J^T kills it;
the planar arm agrees in its plane and keeps the height its base gives it. Near a
singularity J J# < I: the task error along the weak direction decays more slowly, and
the guarantee above is lost there. **Null space** (redundant arms): zeta's motion that
moves no frame, (I - J# J) zeta, decays at the rate k_n = ``null_space_damping``, and
with it (through s -> 0) the self-motion; the posture is not otherwise controlled.

:class:`~lagcons.control.task_pd.TaskSpacePD` is the baseline (Jacobian-transpose PD
with gravity compensation). The per-robot methods here are the definitions; their fleet
forms are :mod:`lagcons.loops.laws.task_space` (numpy; no compiled form yet).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._validation import positive_number
from ..errors import ControllerError, JointNotFoundError
from ..motions import Motion
from .adaptive import AdaptiveConsensus
from .estimates import ThetaHat0, initial_theta_hat
from .formation import Offsets, as_offsets
from .gains import Gain, gain_repr
from .protocol import StatePart

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet
    from ..models.robot import Robot

__all__ = [
    "TaskSpaceDynamicFeedback",
    "TaskSlotineLi",
    "FrameKinematics",
    "damped_pinv",
    "frame_names",
    "check_frames",
    "TaskSpaceMixin",
]


def damped_pinv(J: np.ndarray, threshold: float, damping: float) -> np.ndarray:
    """J# = J^T h(J J^T) of one (3, m) or a stack (n, 3, m) of Jacobians (module docstring):
    h(mu) = 1 / mu above the threshold sigma_0^2, 1 / (mu + lambda_0^2 (1 - mu / sigma_0^2))
    below it; shape (m, 3) or (n, m, 3)."""
    JJt = J @ np.swapaxes(J, -1, -2)
    mu, U = np.linalg.eigh(JJt)
    mu = np.maximum(mu, 0.0)
    s0 = threshold * threshold
    lam2 = np.where(mu < s0, damping * damping * (1.0 - mu / s0), 0.0)
    h = 1.0 / (mu + lam2)
    inner = (U * h[..., None, :]) @ np.swapaxes(U, -1, -2)
    return np.swapaxes(J, -1, -2) @ inner


def frame_names(frames: str | Sequence[str], n: int, law: str) -> tuple[str, ...]:
    """One frame name per robot (a single name is every robot's), checked for shape."""
    names = [frames] * n if isinstance(frames, str) else list(frames)
    if len(names) != n or not all(isinstance(f, str) and f for f in names):
        raise ControllerError(
            f"{law}: frames = {frames!r} for {n} robots: one frame name, or one per robot",
            value=frames,
            valid=f"a frame name, or {n} of them",
        )
    return tuple(names)


def check_frames(frames: Any, law: str) -> str | tuple[str, ...]:
    """``frames`` as given (a name, or a tuple of names), refusing anything else."""
    if isinstance(frames, str) and frames:
        return frames
    if isinstance(frames, Sequence) and frames and all(isinstance(f, str) and f for f in frames):
        return tuple(frames)
    raise ControllerError(
        f"{law}: frames = {frames!r} is not a frame name nor a list of them",
        value=frames,
        valid="a frame name (every robot's), or one per robot",
    )


class FrameKinematics:
    """One robot's frame in the world, from its Pinocchio model (the per-robot definitions
    use it; the fleet forms use :class:`lagcons.Fleet`): position, rotation, the
    world-aligned Jacobian (6, m) (linear then angular) and the frame's classical
    acceleration at zero joint acceleration (6,)."""

    def __init__(self, robot: Robot, frame: str, base: np.ndarray) -> None:
        import pinocchio as pin

        self.pin = pin
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fid = int(robot.model.getFrameId(frame))
        self.R = np.asarray(base, dtype=float)[:3, :3].copy()
        self.t = np.asarray(base, dtype=float)[:3, 3].copy()
        self._frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p (3,) [m], R (3, 3)) of the frame in the world."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, self.robot.to_pinocchio_q(q))
        oMf = self.data.oMf[self.fid]
        return self.R @ oMf.translation + self.t, self.R @ oMf.rotation

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, m): rows 0-2 the linear velocity, 3-5 the angular, in the world's axes."""
        J = self.pin.computeFrameJacobian(
            self.model, self.data, self.robot.to_pinocchio_q(q), self.fid, self._frame
        )
        return np.vstack([self.R @ J[:3], self.R @ J[3:]])

    def bias(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(6,) J'(q, u) u: the frame's acceleration at joint velocity u and zero joint
        acceleration, linear then angular, in the world's axes."""
        pin = self.pin
        pin.forwardKinematics(
            self.model,
            self.data,
            self.robot.to_pinocchio_q(q),
            np.asarray(u, float),
            np.zeros(len(u)),
        )
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.fid, self._frame).vector
        return np.concatenate([self.R @ acc[:3], self.R @ acc[3:]])


class TaskSpaceMixin:
    """What the task-space laws share: the frames, the base placements (bound from the
    Fleet), the offsets d_i (n, 3), agreement on a 3-vector, any mix of dofs."""

    space = "task"
    mixed_dof = True
    frames: str | Sequence[str]
    offsets: Offsets | None
    _kinematics: list[FrameKinematics] | None

    def _bind_frames(self, fleet: Fleet) -> None:
        law = type(self).__name__
        names = frame_names(self.frames, fleet.n, law)
        for i, (r, name) in enumerate(zip(fleet.robots, names)):
            if not r.model.existFrame(name):
                available = [f.name for f in r.model.frames][1:]
                raise JointNotFoundError(
                    f"{law}: robot {i} ({r.name}) has no frame {name!r}; its frames: "
                    f"{', '.join(available)} (Robot.with_frame adds a tool point)",
                    value=name,
                    valid=available,
                )
        if self.offsets is not None:
            self.offsets.check(fleet.n, 3, "x, y, z [m]")
        self.frame_list = names
        self._kinematics = [
            FrameKinematics(r, name, fleet.base_placements[i])
            for i, (r, name) in enumerate(zip(fleet.robots, names))
        ]

    def kinematics(self, i: int) -> FrameKinematics:
        """Robot i's frame (after :meth:`bind_fleet`)."""
        if self._kinematics is None:
            raise ControllerError(
                f"{type(self).__name__} is not bound to a fleet: the task-space laws need the "
                "base placements (bind_fleet(lagcons.Fleet(robots, base_placements=...)); "
                "simulate does it)",
                value=None,
                valid="bind_fleet(fleet) first",
            )
        return self._kinematics[i]

    def _offset(self, i: int, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.offsets is None:
            return np.zeros(3), np.zeros(3), np.zeros(3)
        return self.offsets.of(i, t)

    def leader_size(self, robot: Any) -> int:
        """3: a leader's motion is a position in the world [m]."""
        return 3


class TaskSlotineLi(TaskSpaceMixin, AdaptiveConsensus):
    """What the adaptive task-space laws share (module docstring): a task reference r_i
    (and r_i'), built by the subclass from a 3-vector state (``reference_part``) and the
    disagreement; then the joint reference zeta_i (its filter through the damped
    pseudo-inverse, with null-space damping) and the adaptive Slotine-Li torque and
    update on it. The state is (reference part (3), zeta_i (m_i), theta_hat_i (p_i))."""

    allow_zero_gamma = True
    #: The name of the 3-vector state the task reference is built from.
    reference_part = "z"

    def __init__(
        self,
        alpha: float,
        K: Gain,
        Gamma: Gain,
        frames: str | Sequence[str],
        *,
        reference_gain: float = 10.0,
        null_space_damping: float = 1.0,
        pinv_threshold: float = 0.05,
        pinv_damping: float = 0.02,
        theta_hat0: ThetaHat0 = None,
        offsets: Offsets | npt.ArrayLike | Sequence[Motion] | None = None,
    ) -> None:
        super().__init__(alpha, K, Gamma, theta_hat0)
        law = type(self).__name__
        self.frames = check_frames(frames, law)
        self.reference_gain = positive_number(
            reference_gain, "reference_gain", unit="1/s", error=ControllerError
        )
        self.null_space_damping = positive_number(
            null_space_damping,
            "null_space_damping",
            unit="1/s",
            error=ControllerError,
            allow_zero=True,
        )
        self.pinv_threshold = positive_number(
            pinv_threshold, "pinv_threshold", unit="m/rad", error=ControllerError
        )
        self.pinv_damping = positive_number(
            pinv_damping, "pinv_damping", unit="m/rad", error=ControllerError
        )
        if self.pinv_damping > self.pinv_threshold:
            raise ControllerError(
                f"pinv_damping = {self.pinv_damping:g} exceeds pinv_threshold = "
                f"{self.pinv_threshold:g}: the damping must not exceed the threshold",
                value=self.pinv_damping,
                valid=f"pinv_damping <= {self.pinv_threshold:g}",
            )
        self.offsets = as_offsets(offsets)
        self._kinematics = None

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(alpha={self.alpha}, K={gain_repr(self.K)}, "
            f"Gamma={gain_repr(self.Gamma)}, frames={self.frames!r})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Kind, gains, frames, the reference and pseudo-inverse settings, the offsets."""
        out = super().to_dict()
        out.update(
            frames=self.frames if isinstance(self.frames, str) else list(self.frames),
            reference_gain=self.reference_gain,
            null_space_damping=self.null_space_damping,
            pinv_threshold=self.pinv_threshold,
            pinv_damping=self.pinv_damping,
            offsets=None if self.offsets is None else self.offsets.to_dict(),
        )
        return out

    def bind(self, robots: Sequence[Robot]) -> None:
        """Expand the gains for the robots (any dofs)."""
        self._bind_gains(
            [int(r.dof) for r in robots], [int(r.n_parameters) for r in robots], robots
        )

    def bind_fleet(self, fleet: Fleet) -> None:
        """The gains, the frames (each robot must have its frame) and the base placements."""
        self.bind(list(fleet.robots))
        self._bind_frames(fleet)

    # -- sizes ---------------------------------------------------------------------------
    def state_size(self, robot: Robot) -> int:
        """3 + m_i + p_i."""
        return 3 + int(robot.dof) + int(robot.n_parameters)

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """``(reference_part, 3)``, ``("zeta", m_i)``, ``("theta_hat", p_i)``."""
        return [
            (self.reference_part, 3),
            ("zeta", int(robot.dof)),
            ("theta_hat", int(robot.n_parameters)),
        ]

    # -- the law -------------------------------------------------------------------------
    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """The reference part 0, zeta_i(0) = J#(q0) d_i'(0) (the task velocity wanted at
        rest) and theta_hat_i(0)."""
        _, db, _ = self._offset(i, 0.0)
        J = self.kinematics(i).jacobian(q0)[:3]
        zeta = damped_pinv(J, self.pinv_threshold, self.pinv_damping) @ db
        return np.concatenate([np.zeros(3), zeta, initial_theta_hat(self.theta_hat0, i, robot)])

    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i at t = 0 (:meth:`signal_at` at any time)."""
        return self.signal_at(i, robot, 0.0, q, v, x)

    def task_reference(
        self, i: int, t: float, task_rate: np.ndarray, ref: np.ndarray, e: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r_i, r_i', the reference part's rate) from x_i' = ``task_rate`` (3,), the
        reference part ``ref`` (3,) and the disagreement e_i."""
        raise NotImplementedError

    def control(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        e: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """tau_i and the rates of (reference part, zeta_i, theta_hat_i)."""
        gains = self.gains
        m = int(robot.dof)
        ref, zeta, theta_hat = x[:3], x[3 : 3 + m], x[3 + m :]
        kin = self.kinematics(i)
        _, dd, _ = self._offset(i, t)
        J = kin.jacobian(q)[:3]
        r, r_dot, ref_dot = self.task_reference(i, t, J @ v - dd, ref, e)
        Jdot_zeta = 0.25 * (kin.bias(q, v + zeta)[:3] - kin.bias(q, v - zeta)[:3])
        Jp = damped_pinv(J, self.pinv_threshold, self.pinv_damping)
        null = np.eye(m) - Jp @ J
        zeta_dot = Jp @ (r_dot - Jdot_zeta + self.reference_gain * (r - J @ zeta))
        zeta_dot -= self.null_space_damping * (null @ zeta)
        s = v - zeta
        Y = robot.regressor(q, v, zeta, zeta_dot)
        tau = -gains.K[i] @ s + Y @ theta_hat
        theta_hat_dot = -gains.Gamma[i] @ (Y.T @ s)
        return tau, np.concatenate([ref_dot, zeta_dot, theta_hat_dot])

    def outputs(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        e: np.ndarray,
    ) -> dict[str, np.ndarray | float]:
        """s_i = v_i - zeta_i, s_i^T M s_i / 2 [J], p_i [m], and d_i with offsets."""
        m = int(robot.dof)
        s = v - x[3 : 3 + m]
        out: dict[str, np.ndarray | float] = {
            "s": _padded(s, self._width),
            "s_energy": 0.5 * float(s @ robot.mass_matrix(q) @ s),
            "p": self.kinematics(i).pose(q)[0],
        }
        if self.offsets is not None:
            out["offset"] = self._offset(i, t)[0]
        return out

    @property
    def _width(self) -> int:
        return max(k.model.nv for k in self._kinematics) if self._kinematics else 0


class TaskSpaceDynamicFeedback(TaskSlotineLi):
    """The paper's dynamic-feedback adaptive law in task space (module docstring).

    Parameters
    ----------
    alpha:
        The dynamic system's constant [1/s], > 0.
    K, Gamma, theta_hat0:
        Feedback gain K_i [N m s/rad] (a scalar, or one per robot: the robots may differ
        in dof), adaptation gain Gamma_i (``0``: fixed estimates), initial estimates.
    frames:
        The frame agreed on: one name for every robot or one per robot.
    reference_gain:
        lambda_r [1/s]: how fast J zeta follows the wanted task velocity.
    null_space_damping:
        k_n [1/s]: how fast a redundant arm's self-motion reference decays.
    pinv_threshold, pinv_damping:
        sigma_0 and lambda_0 [m/rad] of the damped pseudo-inverse (lambda_0 <= sigma_0).
    offsets:
        Formation offsets d_i [m]: an (n, 3) array or one 3-D Motion per robot.

    Signal xi_i (3,); state z_i (3), zeta_i (m_i), theta_hat_i (p_i); outputs ``s``,
    ``s_energy``, ``p`` (the frame's position [m]) and ``offset``. Like the paper's law
    it lags a moving leader (at constant velocity by -(H^-1 1) p_0'); the task-space
    tracking law (:class:`~lagcons.control.task_tracking.TaskSpaceTracking`) does not.
    """

    kind = "task_dynamic_feedback"

    def backends(self) -> dict[str, Any]:
        """Numpy (:mod:`lagcons.loops.laws.task_space`) and per-robot (these methods); the
        compiled kernel does not run it yet (one line says so)."""
        from ..loops.laws.task_space import dynamic_feedback_backends

        return dynamic_feedback_backends(self)

    def signal_size(self, robot: Robot) -> int:
        """k = 3: xi_i = x_i' + alpha x_i in the world [m/s]."""
        return 3

    def signal_at(
        self, i: int, robot: Robot, t: float, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """xi_i = (J v - d') + alpha (p - d)."""
        kin = self.kinematics(i)
        d, dd, _ = self._offset(i, t)
        p, _ = kin.pose(q)
        return kin.jacobian(q)[:3] @ v - dd + self.alpha * (p - d)

    def signal_rate_at(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        a: np.ndarray,
        x_dot: np.ndarray,
    ) -> np.ndarray:
        """xi_i' = (J a + J' v - d'') + alpha (J v - d'), exact."""
        kin = self.kinematics(i)
        _, dd, ddd = self._offset(i, t)
        J = kin.jacobian(q)[:3]
        return J @ a + kin.bias(q, v)[:3] - ddd + self.alpha * (J @ v - dd)

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader at p_0 sends xi_0 = p_0' + alpha p_0."""
        return v0 + self.alpha * q0

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """p_0'' + alpha p_0'."""
        return a0 + self.alpha * v0

    def task_reference(
        self, i: int, t: float, task_rate: np.ndarray, ref: np.ndarray, e: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """z' = -alpha x' - e (the paper's eq. (3) in task space); r = z + d', r' = z' + d''."""
        _, dd, ddd = self._offset(i, t)
        z_dot = -self.alpha * task_rate - e
        return ref + dd, z_dot + ddd, z_dot


def _padded(a: np.ndarray, width: int) -> np.ndarray:
    """``a`` (m_i,) padded with zeros to the fleet's width (outputs must share a shape)."""
    out = np.zeros(max(width, a.size))
    out[: a.size] = a
    return out
