"""The task-space laws for the whole fleet (numpy, on :class:`lagcons.Fleet`'s batched frame
kinematics); no compiled form yet.

Per stage, for every robot at once (the per-robot definitions, with the equations and
the singularity handling, are :class:`~lagcons.control.task_space.TaskSpaceDynamicFeedback`
and :class:`~lagcons.control.task_pd.TaskSpacePD`): the frames' placements P (n, 4, 4),
Jacobians J (n, 6, m) and accelerations at zero joint acceleration b(q, u) (n, 6), the
damped pseudo-inverse of the stack J_p (n, 3, m), then the law. Robots of different dof
share the padded layout (their Jacobians are 0 in the padded columns, so are their
torques and reference velocities); the joint reference zeta is kept ragged (m_i per robot)
in the state, as the per-robot definition keeps it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.batched import FleetController, FleetPart
from ...control.gains import FleetGain
from ...control.task_pd import skew, vee
from ...control.task_space import damped_pinv
from ...control.tracking import estimator_stiffness, saturate
from .adaptive import AdaptiveFleet
from .pd import gravity_fleet
from .table import law_table

if TYPE_CHECKING:  # pragma: no cover
    from ...control.formation import Offsets
    from ...control.task_pd import TaskSpacePD
    from ...control.task_space import TaskSlotineLi
    from ...control.task_tracking import TaskSpaceTracking
    from ...fleet import Fleet

__all__ = [
    "TaskAdaptiveFleet",
    "TaskDynamicFeedbackFleet",
    "TaskTrackingFleet",
    "tracking_backends",
    "TaskPDFleet",
    "dynamic_feedback_backends",
    "pd_backends",
]


def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A_i x_i for stacks A (n, a, b), x (n, b): (n, a)."""
    return np.matmul(A, x[:, :, None])[:, :, 0]


class _Frames:
    """A task law's frames on a fleet and its offsets d (n, 3) at time t."""

    def __init__(self, fleet: Fleet, frames: tuple[str, ...], offsets: Offsets | None) -> None:
        self.ids = fleet.frame_ids(frames)
        self.frames = frames
        self.offsets = offsets
        self._zero = np.zeros((fleet.n, 3))

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.offsets is None:
            return self._zero, self._zero, self._zero
        return self.offsets.at(t)

    def recorded(self, fleet: Fleet, t: float, q: np.ndarray) -> dict[str, np.ndarray]:
        """``p`` (n, 3) [m], and ``offset`` with offsets."""
        out = {"p": fleet.frame_placements(q, self.frames)[:, :3, 3].copy()}
        if self.offsets is not None:
            out["offset"] = self.offset(t)[0].copy()
        return out


class TaskAdaptiveFleet(AdaptiveFleet):
    """The fleet form of :class:`~lagcons.control.task_space.TaskSlotineLi`: the joint
    reference zeta through the damped pseudo-inverse and the adaptive torque, on a task
    reference r (and r') the subclass builds (:meth:`task_reference`)."""

    space = "task"
    mixed_dof = True

    def __init__(self, law: TaskSlotineLi, fleet: Fleet) -> None:
        super().__init__(law, fleet)
        law.bind_fleet(fleet)
        self.task = law
        self.part = law.reference_part
        self.on = _Frames(fleet, law.frame_list, law.offsets)
        self.mask = fleet.mask

    def leader_size(self, fleet: Fleet) -> int:
        return 3

    def state_parts(self, fleet: Fleet) -> list[FleetPart]:
        return [
            (self.part, 3),
            ("zeta", [int(d) for d in fleet.dofs]),
            ("theta_hat", [int(p) for p in fleet.n_parameters]),
        ]

    def _pinv(self, J: np.ndarray) -> np.ndarray:
        return damped_pinv(J, self.task.pinv_threshold, self.task.pinv_damping)

    def _padded(self, fleet: Fleet, flat: np.ndarray) -> np.ndarray:
        out = np.zeros((fleet.n, fleet.m))
        out[self.mask] = flat
        return out

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
        J = fleet.frame_jacobians(q0, self.on.frames)[:, :3]
        zeta = _matvec(self._pinv(J), self.on.offset(0.0)[1])
        return {
            self.part: np.zeros((fleet.n, 3)),
            "zeta": zeta[self.mask],
            "theta_hat": self.initial_theta(fleet),
        }

    def task_reference(
        self, fleet: Fleet, t: float, task_rate: np.ndarray, ref: np.ndarray, e: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, r', the reference part's rate), each (n, 3)."""
        raise NotImplementedError

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        law, frames = self.task, self.on.frames
        _, dd, _ = self.on.offset(t)
        theta = x["theta_hat"]
        zeta = self._padded(fleet, x["zeta"])
        J = fleet.frame_jacobians(q, frames)[:, :3]
        r, r_dot, ref_dot = self.task_reference(fleet, t, _matvec(J, v) - dd, x[self.part], e)
        b_plus = fleet.frame_bias_accelerations(q, v + zeta, frames)[:, :3]
        b_minus = fleet.frame_bias_accelerations(q, v - zeta, frames)[:, :3]
        Jdot_zeta = 0.25 * (b_plus - b_minus)
        Jp = self._pinv(J)
        J_zeta = _matvec(J, zeta)
        zeta_dot = _matvec(Jp, r_dot - Jdot_zeta + law.reference_gain * (r - J_zeta))
        zeta_dot -= law.null_space_damping * (zeta - _matvec(Jp, J_zeta))
        s = v - zeta
        tau, theta_dot = self.adaptive_torque(fleet, q, v, zeta, zeta_dot, theta, s)
        return tau, {self.part: ref_dot, "zeta": zeta_dot[self.mask], "theta_hat": theta_dot}

    def outputs(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        s = v - self._padded(fleet, x["zeta"])
        return {**self.recorded(fleet, q, s), **self.on.recorded(fleet, t, q)}

    def _task_rates(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x' = J v - d', x'' = J a + J' v - d''), each (n, 3)."""
        _, dd, ddd = self.on.offset(t)
        J = fleet.frame_jacobians(q, self.on.frames)[:, :3]
        bias = fleet.frame_bias_accelerations(q, v, self.on.frames)[:, :3]
        return _matvec(J, v) - dd, _matvec(J, a) + bias - ddd

    def _task_state(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x = p - d, x' = J v - d'), each (n, 3)."""
        d, dd, _ = self.on.offset(t)
        p = fleet.frame_placements(q, self.on.frames)[:, :3, 3]
        J = fleet.frame_jacobians(q, self.on.frames)[:, :3]
        return p - d, _matvec(J, v) - dd


class TaskDynamicFeedbackFleet(TaskAdaptiveFleet):
    """The fleet form of :class:`~lagcons.control.task_space.TaskSpaceDynamicFeedback`."""

    def signal_size(self, fleet: Fleet) -> int:
        return 3

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        pos, rate = self._task_state(fleet, t, q, v)
        return rate + self.alpha * pos

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        rate, accel = self._task_rates(fleet, t, q, v, a)
        return accel + self.alpha * rate

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return v0 + self.alpha * q0

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return a0 + self.alpha * v0

    def task_reference(self, fleet, t, task_rate, ref, e):  # type: ignore[no-untyped-def]
        _, dd, ddd = self.on.offset(t)
        z_dot = -self.alpha * task_rate - e  # (3) in task space
        return ref + dd, z_dot + ddd, z_dot


class TaskTrackingFleet(TaskAdaptiveFleet):
    """The fleet form of :class:`~lagcons.control.task_tracking.TaskSpaceTracking`."""

    def __init__(self, law: TaskSpaceTracking, fleet: Fleet) -> None:
        super().__init__(law, fleet)
        self.tracking = law

    def signal_size(self, fleet: Fleet) -> int:
        return 9

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        pos, rate = self._task_state(fleet, t, q, v)
        return np.concatenate([pos, rate, x["v_hat"]], axis=1)

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        rate, accel = self._task_rates(fleet, t, q, v, a)
        return np.concatenate([rate, accel, x_dot["v_hat"]], axis=1)

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([q0, v0, v0])

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.concatenate([v0, a0, a0])

    def check_network(self, spec: Any) -> None:
        self.tracking.check_network(spec)

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        rate = self.tracking._estimator_rate
        return np.array(
            [
                max(float(k), estimator_stiffness(r, rate))
                for k, r in zip(self.K.max_eigenvalues(), fleet.robots)
            ]
        )

    def task_reference(self, fleet, t, task_rate, ref, e):  # type: ignore[no-untyped-def]
        _, dd, ddd = self.on.offset(t)
        law = self.tracking
        v_hat_dot = -law.beta * saturate(e[:, 6:9], law.boundary_layer)
        r = dd + ref - self.alpha * e[:, :3]
        r_dot = ddd + v_hat_dot - self.alpha * e[:, 3:6]
        return r, r_dot, v_hat_dot


class TaskPDFleet(FleetController):
    """The fleet form of :class:`~lagcons.control.task_pd.TaskSpacePD`."""

    trusted = True
    space = "task"
    mixed_dof = True
    leader_smoothness = 1

    def __init__(self, law: TaskSpacePD, fleet: Fleet) -> None:
        self.law = law
        self.kind = law.kind
        law.bind_fleet(fleet)
        Kp, Kd, Kr = law.gains()
        n = fleet.n
        self.Kp = FleetGain(Kp, None, [3] * n, 3)
        self.Kd = FleetGain(Kd, None, fleet.dofs, fleet.m)
        self.Kr = FleetGain(Kr, None, [3] * n, 3) if law.orientation else None
        self.models = gravity_fleet(law, fleet)  # type: ignore[arg-type]
        self.on = _Frames(fleet, law.frame_list, law.offsets)

    def leader_size(self, fleet: Fleet) -> int:
        return 3

    def signal_size(self, fleet: Fleet) -> int:
        return 12 if self.Kr is not None else 3

    def check_network(self, spec: Any) -> None:
        self.law.check_network(spec)

    def signal(self, fleet, t, q, v, x):  # type: ignore[no-untyped-def]
        P = fleet.frame_placements(q, self.on.frames)
        y = P[:, :3, 3] - self.on.offset(t)[0]
        if self.Kr is None:
            return y
        return np.concatenate([y, P[:, :3, :3].reshape(fleet.n, 9)], axis=1)

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        J = fleet.frame_jacobians(q, self.on.frames)
        rate = _matvec(J[:, :3], v) - self.on.offset(t)[1]
        if self.Kr is None:
            return rate
        R = fleet.frame_placements(q, self.on.frames)[:, :3, :3]
        dR = skew(_matvec(J[:, 3:], v)) @ R
        return np.concatenate([rate, dR.reshape(fleet.n, 9)], axis=1)

    def leader_signal(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.array(q0, dtype=float)

    def leader_signal_rate(self, fleet, t, q0, v0, a0):  # type: ignore[no-untyped-def]
        return np.array(v0, dtype=float)

    def control(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        J = fleet.frame_jacobians(q, self.on.frames)
        force = self.Kp.apply(e[:, :3])
        tau = self.Kd.apply(v)
        np.negative(tau, out=tau)
        tau -= _matvec(np.swapaxes(J[:, :3], 1, 2), force)
        if self.Kr is not None:
            R = fleet.frame_placements(q, self.on.frames)[:, :3, :3]
            E = e[:, 3:].reshape(fleet.n, 3, 3)
            Rt = np.swapaxes(R, 1, 2)
            e_rot = _matvec(R, vee(Rt @ E - np.swapaxes(E, 1, 2) @ R))
            tau -= _matvec(np.swapaxes(J[:, 3:], 1, 2), self.Kr.apply(e_rot))
        if self.models is not None:
            tau += self.models.gravity(q)
        return tau, {}

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        return self.Kd.max_eigenvalues()

    def outputs(self, fleet, t, q, v, x, e):  # type: ignore[no-untyped-def]
        return self.on.recorded(fleet, t, q)

    def to_dict(self) -> dict[str, Any]:
        return self.law.to_dict()


def dynamic_feedback_backends(law: Any) -> dict[str, Any]:
    """Numpy (:class:`TaskDynamicFeedbackFleet`) and per-robot; "compiled" says in one
    line that the kernel does not run this law yet."""
    return law_table(law, TaskDynamicFeedbackFleet)


def tracking_backends(law: Any) -> dict[str, Any]:
    """Numpy (:class:`TaskTrackingFleet`) and per-robot; "compiled" refused in one line."""
    return law_table(law, TaskTrackingFleet)


def pd_backends(law: Any) -> dict[str, Any]:
    """Numpy (:class:`TaskPDFleet`) and per-robot; "compiled" refused in one line."""
    return law_table(law, TaskPDFleet)
