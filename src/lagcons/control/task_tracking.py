"""Distributed adaptive tracking of a moving leader in task space: Mei, Ren and Ma's law
(:mod:`lagcons.control.tracking`) on the frames' positions, for unlike robots.

Robot i sends y_i = (x_i, x_i', v_hat_i) with x_i = p_i - d_i (9 numbers); a leader sends
(p_0, p_0', p_0'). With e_i = (e_x, e_v, e_w) (:mod:`lagcons.network.leader`):

    v_hat_i'  = -beta sat(e_w / epsilon)             (the estimate of p_0' [m/s])
    r_i       = d_i' + v_hat_i - alpha e_x           (the task velocity wanted of p_i)
    r_i'      = d_i'' + v_hat_i' - alpha e_v

then the joint reference zeta_i, the adaptive torque and update exactly as the
task-space dynamic feedback (:mod:`lagcons.control.task_space`: zeta_i follows J#_i r_i
through the damped pseudo-inverse, with null-space damping; V_i' = -s^T K s). Where
J_i J#_i = I the frame's velocity p_i' -> r_i and x_i -> p_0 with zero steady error for
any leader whose acceleration beta bounds, under the assumptions of
:class:`~lagcons.control.tracking.DistributedTracking` (a fixed undirected graph, no
delays: warned otherwise; beta > the leader's acceleration bound: refused otherwise).
In the boundary layer the estimator is linear, so on directed graphs whose union has a
spanning tree rooted at the leader it still converges, and a constant-velocity leader is
tracked exactly; with delays T the robots follow the leader's delayed signal (a lag of
about p_0' T). The per-robot methods are the definition; the fleet form is
:mod:`lagcons.loops.laws.task_space`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._validation import positive_number
from ..errors import AssumptionWarning, ControllerError
from ..motions import Motion
from .estimates import ThetaHat0
from .formation import Offsets
from .gains import Gain
from .task_space import TaskSlotineLi
from .tracking import check_tracking_network, estimator_stiffness, graph_radius, saturate

if TYPE_CHECKING:  # pragma: no cover
    from ..loops.protocol import LoopSpec
    from ..models.robot import Robot

__all__ = ["TaskSpaceTracking"]


class TaskSpaceTracking(TaskSlotineLi):
    """Adaptive tracking of a moving leader's position by unlike robots (module docstring).

    Parameters
    ----------
    alpha, K, Gamma, frames, reference_gain, null_space_damping, pinv_threshold,
    pinv_damping, theta_hat0, offsets:
        As :class:`~lagcons.control.task_space.TaskSpaceDynamicFeedback`.
    beta:
        The estimator's sliding-mode gain [m/s^2], above the leader's acceleration bound
        on every axis.
    boundary_layer:
        epsilon >= 0 [m/s] (0: the sign function; > 0: a saturation of that width).

    Signal (x_i, x_i', v_hat_i) (9,); state v_hat_i (3), zeta_i (m_i), theta_hat_i (p_i).
    """

    kind = "task_tracking"
    reference_part = "v_hat"

    def __init__(
        self,
        alpha: float,
        K: Gain,
        Gamma: Gain,
        frames: str | Sequence[str],
        beta: float,
        *,
        boundary_layer: float = 0.0,
        reference_gain: float = 10.0,
        null_space_damping: float = 1.0,
        pinv_threshold: float = 0.05,
        pinv_damping: float = 0.02,
        theta_hat0: ThetaHat0 = None,
        offsets: Offsets | npt.ArrayLike | Sequence[Motion] | None = None,
    ) -> None:
        super().__init__(
            alpha,
            K,
            Gamma,
            frames,
            reference_gain=reference_gain,
            null_space_damping=null_space_damping,
            pinv_threshold=pinv_threshold,
            pinv_damping=pinv_damping,
            theta_hat0=theta_hat0,
            offsets=offsets,
        )
        self.beta = positive_number(beta, "beta", unit="m/s^2", error=ControllerError)
        self.boundary_layer = positive_number(
            boundary_layer, "boundary_layer", unit="m/s", error=ControllerError, allow_zero=True
        )
        self._estimator_rate = 0.0

    def to_dict(self) -> dict[str, Any]:
        """As the task-space dynamic feedback's, with beta and the boundary layer."""
        out = super().to_dict()
        out.update(beta=self.beta, boundary_layer=self.boundary_layer)
        return out

    def check_network(self, spec: LoopSpec) -> None:
        """The tracking law's assumptions (refused or warned, as
        :class:`~lagcons.control.tracking.DistributedTracking`'s)."""
        name = type(self).__name__
        check_tracking_network(spec, self.beta, name)
        if self.boundary_layer == 0.0:
            warnings.warn(
                f"{name}(boundary_layer=0): the sign function switches at the integration "
                "step, so the estimate chatters there and, with adaptation, the estimates can "
                "drift; a boundary layer > 0 avoids it",
                AssumptionWarning,
                stacklevel=4,
            )
        rate = graph_radius(spec)
        self._estimator_rate = (
            0.0 if self.boundary_layer == 0.0 else self.beta / self.boundary_layer * rate
        )

    def stiffness(self, i: int, robot: Robot) -> float:
        """The larger of lambda_max(K_i) and the estimator's equivalent (as the joint-space
        tracking law's, :meth:`lagcons.control.tracking.DistributedTracking.stiffness`)."""
        return max(super().stiffness(i, robot), estimator_stiffness(robot, self._estimator_rate))

    def backends(self) -> dict[str, Any]:
        """Numpy (:mod:`lagcons.loops.laws.task_space`) and per-robot (these methods); the
        compiled kernel does not run it yet (one line says so)."""
        from ..loops.laws.task_space import tracking_backends

        return tracking_backends(self)

    def signal_size(self, robot: Robot) -> int:
        """k = 9: (x_i, x_i', v_hat_i)."""
        return 9

    def signal_at(
        self, i: int, robot: Robot, t: float, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """(p - d, J v - d', v_hat)."""
        kin = self.kinematics(i)
        d, dd, _ = self._offset(i, t)
        p, _ = kin.pose(q)
        return np.concatenate([p - d, kin.jacobian(q)[:3] @ v - dd, x[:3]])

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
        """(J v - d', J a + J' v - d'', v_hat'), exact."""
        kin = self.kinematics(i)
        _, dd, ddd = self._offset(i, t)
        J = kin.jacobian(q)[:3]
        return np.concatenate([J @ v - dd, J @ a + kin.bias(q, v)[:3] - ddd, x_dot[:3]])

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends (p_0, p_0', p_0')."""
        return np.concatenate([q0, v0, v0])

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """(p_0', p_0'', p_0'')."""
        return np.concatenate([v0, a0, a0])

    def task_reference(
        self, i: int, t: float, task_rate: np.ndarray, ref: np.ndarray, e: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """v_hat' = -beta sat(e_w / epsilon); r = d' + v_hat - alpha e_x;
        r' = d'' + v_hat' - alpha e_v."""
        _, dd, ddd = self._offset(i, t)
        v_hat_dot = -self.beta * saturate(e[6:9], self.boundary_layer)
        r = dd + ref - self.alpha * e[:3]
        r_dot = ddd + v_hat_dot - self.alpha * e[3:6]
        return r, r_dot, v_hat_dot
