"""Jacobian-transpose PD consensus in task space, with gravity compensation: the baseline.

Robot i sends y_i = p_i - d_i (its frame's position in the world minus its formation
offset, 3 numbers; with ``orientation=True`` also its rotation R_i, 9 more) and, with
e_i = sum_j w_ij [y_i - y_j(t - T_ij)] (a leader sends p_0), applies

    tau_i = g_hat_i(q_i) - Kd_i v_i - J_p,i^T Kp e_p,i  [- J_w,i^T Kr e_R,i]

a spring Kp [N/m] pulling the frame toward its neighbours' (the virtual force J^T Kp e
on the joints), joint damping Kd, and the gravity of a model (None: no compensation;
the plant itself: exact). With orientation, e_R,i = R_i vee(R_i^T E_i - E_i^T R_i) with
E_i = sum_j w_ij [R_i - R_j]: the gradient, in the world's axes, of the chordal
disagreement sum_j w_ij |R_i - R_j|^2 / 2 on SO(3), turned into a torque by the angular
Jacobian J_w (Kr [N m/rad]). A leader prescribes a position only (no orientation).

What to expect: on a fixed graph with exact gravity the frames meet (a leader at rest
is reached); a moving leader is followed with a lag (no feed-forward); without exact
gravity the frames settle where the springs balance the gravity error. Redundant arms'
self-motion is only damped. The per-robot methods here are the definition; the fleet form
is :mod:`lagcons.loops.laws.task_space` (numpy; no compiled form yet).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._validation import blame
from ..errors import ControllerError
from ..motions import Motion
from .formation import Offsets, as_offsets
from .gains import Gain, check_gain_form, expand_gain, gain_json, gain_repr, not_bound
from .pd import check_gravity_models, gravity_models
from .protocol import Controller, StatePart
from .task_space import TaskSpaceMixin, check_frames

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet
    from ..loops.protocol import LoopSpec
    from ..models.robot import Robot

__all__ = ["TaskSpacePD", "skew", "vee"]


def skew(w: np.ndarray) -> np.ndarray:
    """[w]x, (3, 3), or (n, 3, 3) for w (n, 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def vee(S: np.ndarray) -> np.ndarray:
    """The vector of the skew part's entries (S_21... as [S_32, S_13, S_21]), (3,) or (n, 3)."""
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


class TaskSpacePD(TaskSpaceMixin, Controller):
    """Jacobian-transpose PD consensus of a frame, with gravity compensation (module docstring).

    Parameters
    ----------
    Kp:
        Task stiffness [N/m]: a scalar (times I_3), a (3, 3) SPD matrix, or one per robot.
    Kd:
        Joint damping [N m s/rad]: a scalar (times I_m), or one per robot (dofs may differ).
    frames:
        The frame agreed on: one name for every robot or one per robot.
    gravity_model:
        None (no compensation) or one Robot per robot whose gravity compensates (the plant
        robots: exact); same dof as the plant.
    orientation:
        Also agree on the frames' orientations (chordal error on SO(3)); needs ``Kr``.
    Kr:
        Rotational stiffness [N m/rad]: a scalar or a (3, 3) SPD matrix, or one per robot.
    offsets:
        Formation offsets d_i [m]: an (n, 3) array or one 3-D Motion per robot.

    Signal (p_i - d_i) (3,) or (p_i - d_i, R_i row by row) (12,); no state; outputs ``p``
    (and ``offset``).
    """

    kind = "task_pd"
    #: A leader's p_0 is sent; its rate p_0' feeds the delay history.
    leader_smoothness = 1

    def __init__(
        self,
        Kp: Gain,
        Kd: Gain,
        frames: str | Sequence[str],
        *,
        gravity_model: Sequence[Robot] | None = None,
        orientation: bool = False,
        Kr: Gain | None = None,
        offsets: Offsets | npt.ArrayLike | Sequence[Motion] | None = None,
    ) -> None:

        with blame("Kp"):
            self.Kp = check_gain_form("Kp", Kp)
        with blame("Kd"):
            self.Kd = check_gain_form("Kd", Kd)
        if not isinstance(orientation, bool):
            raise ControllerError(
                f"orientation = {orientation!r}", value=orientation, valid="True or False"
            )
        self.orientation = orientation
        if orientation and Kr is None:
            raise ControllerError(
                "orientation=True needs Kr, the rotational stiffness [N m/rad]",
                value=None,
                valid="Kr = a positive scalar or a (3, 3) SPD matrix",
            )
        with blame("Kr"):
            self.Kr = None if Kr is None else check_gain_form("Kr", Kr)
        self.frames = check_frames(frames, type(self).__name__)
        self.gravity_model = gravity_models(gravity_model)
        self.offsets = as_offsets(offsets)
        self._kinematics = None
        self._bound: tuple[tuple[np.ndarray, ...], ...] | None = None

    def __repr__(self) -> str:
        return (
            f"TaskSpacePD(Kp={gain_repr(self.Kp)}, Kd={gain_repr(self.Kd)}, frames={self.frames!r})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Kind, gains, frames, orientation, gravity models and offsets."""
        return {
            "kind": self.kind,
            "Kp": gain_json(self.Kp),
            "Kd": gain_json(self.Kd),
            "Kr": None if self.Kr is None else gain_json(self.Kr),
            "frames": self.frames if isinstance(self.frames, str) else list(self.frames),
            "orientation": self.orientation,
            "gravity_model": None
            if self.gravity_model is None
            else [r.name for r in self.gravity_model],
            "offsets": None if self.offsets is None else self.offsets.to_dict(),
        }

    def bind(self, robots: Sequence[Robot]) -> None:
        """Expand the gains and check the gravity models against the robots."""
        n = len(robots)
        dofs = [int(r.dof) for r in robots]
        with blame("Kp"):
            Kp = expand_gain("Kp", self.Kp, [3] * n, n, "the task space (x, y, z)")
        with blame("Kd"):
            Kd = expand_gain("Kd", self.Kd, dofs, n, "the robot's dof m")
        Kr: tuple[np.ndarray, ...] = ()
        if self.Kr is not None:
            with blame("Kr"):
                Kr = expand_gain("Kr", self.Kr, [3] * n, n, "the rotation axes")
        check_gravity_models(self.gravity_model, robots)
        self._bound = (Kp, Kd, Kr)

    def bind_fleet(self, fleet: Fleet) -> None:
        """The gains, the frames and the base placements."""
        self.bind(list(fleet.robots))
        self._bind_frames(fleet)

    def gains(self) -> tuple[tuple[np.ndarray, ...], ...]:
        """(Kp_i, Kd_i, Kr_i) per robot, after :meth:`bind`."""
        if self._bound is None:
            raise not_bound(self)
        return self._bound

    def check_network(self, spec: LoopSpec) -> None:
        """A leader prescribes a position: with ``orientation=True`` it is refused."""
        if self.orientation and spec.leaders:
            raise ControllerError(
                "TaskSpacePD(orientation=True) with a leader: a leader prescribes a position "
                "only (3 coordinates), not an orientation",
                value="orientation=True",
                valid="orientation=False with a leader",
            )

    def backends(self) -> dict[str, Any]:
        """Numpy (:mod:`lagcons.loops.laws.task_space`) and per-robot (these methods); the
        compiled kernel does not run it yet (one line says so)."""
        from ..loops.laws.task_space import pd_backends

        return pd_backends(self)

    # -- sizes ---------------------------------------------------------------------------
    def signal_size(self, robot: Robot) -> int:
        """k = 3 (the position), or 12 with the orientation."""
        return 12 if self.orientation else 3

    def state_size(self, robot: Robot) -> int:
        """0: no state."""
        return 0

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """No parts."""
        return []

    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """An empty state."""
        return np.zeros(0)

    # -- the law -------------------------------------------------------------------------
    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i at t = 0 (:meth:`signal_at` at any time)."""
        return self.signal_at(i, robot, 0.0, q, v, x)

    def signal_at(
        self, i: int, robot: Robot, t: float, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """p_i - d_i [m] (and R_i, row by row)."""
        p, R = self.kinematics(i).pose(q)
        y = p - self._offset(i, t)[0]
        return np.concatenate([y, R.ravel()]) if self.orientation else y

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
        """J_p v - d' (and [J_w v]x R), exact."""
        kin = self.kinematics(i)
        J = kin.jacobian(q)
        rate = J[:3] @ v - self._offset(i, t)[1]
        if not self.orientation:
            return rate
        _, R = kin.pose(q)
        return np.concatenate([rate, (skew(J[3:] @ v) @ R).ravel()])

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends its position p_0 [m]."""
        return np.array(q0, dtype=float)

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """p_0'."""
        return np.array(v0, dtype=float)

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
        """tau_i = g_hat_i - Kd v - J_p^T Kp e_p [- J_w^T Kr e_R]; no state."""
        Kp, Kd, Kr = self.gains()
        kin = self.kinematics(i)
        J = kin.jacobian(q)
        tau = -Kd[i] @ v - J[:3].T @ (Kp[i] @ e[:3])
        if self.orientation:
            _, R = kin.pose(q)
            E = e[3:].reshape(3, 3)
            e_rot = R @ vee(R.T @ E - E.T @ R)
            tau = tau - J[3:].T @ (Kr[i] @ e_rot)
        if self.gravity_model is not None:
            tau = tau + self.gravity_model[i].gravity_torque(q)
        return tau, np.zeros(0)

    def stiffness(self, i: int, robot: Robot) -> float:
        """lambda_max(Kd_i) [N m s/rad]."""
        return float(np.linalg.eigvalsh(self.gains()[1][i])[-1])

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
        """p_i [m] (and d_i with offsets)."""
        out: dict[str, np.ndarray | float] = {"p": self.kinematics(i).pose(q)[0]}
        if self.offsets is not None:
            out["offset"] = self._offset(i, t)[0]
        return out
