"""The controller protocol: what any consensus law on the network must provide.

A controller runs on every robot i. It keeps its own state x_i (r_i values:
for the paper's law, z_i and theta_hat_i), sends one signal y_i (k values; for
the paper's law xi_i = v_i + alpha q_i, Remark 4) over the network, and gets
back from the simulator the *disagreement*

    e_i(t) = sum_j w_ij(t) [y_i(t) - y_j(t - T_ij)]

(delays act on the signal only; w_ij(t) is the active graph's weight, zero
when j is not a neighbour). From its own q_i, v_i, x_i and e_i it returns the
torque tau_i and the rate x_i'. The simulator integrates the plant

    M_i(q_i) v_i' + C_i(q_i, v_i) v_i + g_i(q_i) + D_i v_i + F_c,i tanh(v_i / v_f)
        = tau_i + tau_ext,i

together with every x_i by RK4, splits steps at switches and serves delayed
signals from a Hermite history of y.

The per-robot methods are the definition. A controller may also offer faster
paths (its fleet form in numpy, a compiled form) through its backend table
(:meth:`Controller.backends`, :mod:`lagcons.loops.backends`); the simulator
prefers them, and the test suite holds them equal to the per-robot one. A law
can also be written for the whole fleet at once
(:class:`~lagcons.control.batched.FleetController`).

Writing one: subclass :class:`Controller` and implement the five abstract
methods (``signal_size``, ``state_size``, ``initial_state``, ``signal``,
``control``); everything else has a default. See ``examples/user_controller.py``.

A signal that depends on time (a formation's time-varying offsets) overrides
``signal_at`` (and ``signal_rate_at``), which the simulator calls; their defaults call
``signal`` and ``signal_rate``. A law that can follow a leader
(:mod:`lagcons.network.leader`) says what the leader sends (``leader_signal``, default:
what robot 0 would send moving as the leader) and how smooth its motion must be
(``leader_smoothness``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet
    from ..loops.protocol import LoopSpec
    from ..models.robot import Robot

__all__ = ["Controller", "StatePart"]

#: One named part of a controller's state: (name, size for each robot).
StatePart = tuple[str, int]


class Controller(ABC):
    """A consensus controller on the network (see the module docstring).

    Shapes, for robot i with m joints: ``q``, ``v`` (m,) [rad, rad/s];
    ``x`` (r_i,); ``e`` and ``y`` (k,); ``tau`` (m,) [N m].
    """

    #: Short name used in files, summaries and scenario files (``[controller] kind``).
    kind: str = "custom"

    # -- sizes -------------------------------------------------------------------------
    @abstractmethod
    def signal_size(self, robot: Robot) -> int:
        """k, the length of the signal y_i robot i sends (the same for every robot)."""

    @abstractmethod
    def state_size(self, robot: Robot) -> int:
        """r_i, the length of robot i's controller state x_i (may be 0)."""

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """The named parts of x_i, in order, with their sizes (summing to ``state_size``).

        A Trajectory exposes each part by name (``traj.state("z")``). Default: one part
        ``"x"`` holding everything.
        """
        r = self.state_size(robot)
        return [("x", r)] if r else []

    # -- the law -----------------------------------------------------------------------
    @abstractmethod
    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """x_i(0), shape (r_i,), from the robot's initial q0, v0 (m,)."""

    @abstractmethod
    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i, shape (k,): what robot i sends to the robots that listen to it."""

    @abstractmethod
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
        """(tau_i (m,), x_i' (r_i,)) at time t [s] given the disagreement e_i (k,)."""

    def signal_rate(
        self,
        i: int,
        robot: Robot,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        a: np.ndarray,
        x_dot: np.ndarray,
    ) -> np.ndarray:
        """dy_i/dt, shape (k,), given the accelerations a = v' and x' (for the delay history).

        Default: a central difference of :meth:`signal` along (v, a, x'), accurate to
        ~1e-10 relative; controllers whose signal is linear in (q, v, x) override it with
        the exact expression.
        """
        return _central_difference(
            lambda dt, qq, vv, xx: self.signal(i, robot, qq, vv, xx), q, v, x, a, x_dot
        )

    # -- signals that depend on time (optional) -------------------------------------------
    def signal_at(
        self, i: int, robot: Robot, t: float, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i at time t [s] (what the simulator calls). Default: :meth:`signal`, for a signal
        that does not depend on t; override it (and :meth:`signal_rate_at`) when it does."""
        return self.signal(i, robot, q, v, x)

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
        """dy_i/dt at time t. Default: :meth:`signal_rate` when the law overrides it, else a
        central difference of :meth:`signal_at` along (1, v, a, x')."""
        if type(self).signal_rate is not Controller.signal_rate:
            return self.signal_rate(i, robot, q, v, x, a, x_dot)
        return _central_difference(
            lambda dt, qq, vv, xx: self.signal_at(i, robot, t + dt, qq, vv, xx), q, v, x, a, x_dot
        )

    # -- leaders (optional; lagcons.network.leader) ----------------------------------------
    #: How many derivatives of a leader's motion must be continuous for this law: its
    #: signal reads q_0 and q_0' (the paper's xi_0 = q_0' + alpha q_0), and the delay
    #: history and the reference accelerations need the signal's rate, so q_0'' too.
    leader_smoothness: int = 2

    def leader_size(self, robot: Robot) -> int:
        """d, the coordinates of a leader's motion this law reads (default: the joints, m)."""
        return int(robot.dof)

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """y_0 (k,), what a leader at (q0, q0', q0'') sends at time t [s].

        Default, for joint-space laws: what robot 0 (``robot``) would send if it moved as
        the leader, with the controller state it would start from there. A law whose
        signal depends on its state or on per-robot offsets overrides it.
        """
        x0 = np.asarray(self.initial_state(0, robot, q0.copy(), v0.copy()), dtype=float)
        return self.signal_at(0, robot, t, q0, v0, x0)

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """dy_0/dt (k,) along the leader's motion (the delay history keeps it). Default:
        :meth:`signal_rate_at` of robot 0 moving as the leader, its state held."""
        x0 = np.asarray(self.initial_state(0, robot, q0.copy(), v0.copy()), dtype=float)
        return self.signal_rate_at(0, robot, t, q0, v0, x0, a0, np.zeros_like(x0))

    # -- fleet-level hooks (all optional) -----------------------------------------------
    def bind(self, robots: Sequence[Robot]) -> None:  # noqa: B027 (optional hook)
        """Check the controller against a fleet before a run (gain sizes, models).

        Raise :class:`~lagcons.errors.ControllerError` naming the robot and the value.
        """

    #: Whether the law runs fleets whose robots differ in dof (task-space laws).
    mixed_dof: bool = False
    #: Where the law seeks agreement: ``"joint"`` (joint positions, rad) or ``"task"`` (a
    #: frame's position in the world, m).
    space: str = "joint"

    def bind_fleet(self, fleet: Fleet) -> None:
        """Check the controller against a :class:`lagcons.Fleet` (its robots, and the base
        placements a task-space law needs). Default: :meth:`bind` on the robots."""
        self.bind(list(fleet.robots))

    def check_network(self, spec: LoopSpec) -> None:  # noqa: B027 (optional hook)
        """Check the law's assumptions on the run's network before it starts (``spec``:
        fleet, graphs, delays, leaders): raise ControllerError where a run is impossible,
        warn (:class:`~lagcons.errors.AssumptionWarning`) where its guarantee is void."""

    def stiffness(self, i: int, robot: Robot) -> float:
        """The largest eigenvalue of the velocity feedback gain on robot i [N m s/rad].

        Used by the RK4 step-size check (the fast mode is v' ~ -M^-1 K v). Default 0:
        the check then only accounts for the plant's own damping.
        """
        return 0.0

    def backends(self) -> dict[str, Any]:
        """The closed loops this law offers, by backend (:mod:`lagcons.loops.backends`):
        ``{"per_robot": ...}`` by default, its per-robot methods in the numpy loop. A law
        that also has a fleet form or a compiled form lists those first."""
        from ..loops.per_robot import per_robot_backend

        return {"per_robot": per_robot_backend(self)}

    # -- what a Trajectory records beyond q, v, tau, y and x (optional) -------------------
    def outputs(
        self,
        i: int,
        robot: Robot,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: np.ndarray,
        e: np.ndarray,
    ) -> Mapping[str, np.ndarray | float]:
        """Extra per-robot quantities to record at each sample, by name (default none).

        Every robot must return the same names and shapes. The adaptive controllers
        return ``"s"`` (m,) and ``"s_energy"`` (s^T M(q) s / 2), which
        :meth:`Trajectory.lyapunov <lagcons.sim.trajectory.Trajectory.lyapunov>` uses.
        """
        return {}

    def lyapunov_terms(
        self, robots: Sequence[Robot]
    ) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """(theta_i, Gamma_i^-1) per robot for an adaptive controller's Lyapunov function
        V_i = s_energy_i + (theta_hat_i - theta_i)^T Gamma_i^-1 (theta_hat_i - theta_i) / 2
        (state part ``"theta_hat"``); None (the default) when there is none."""
        return None

    def to_dict(self) -> dict[str, Any]:
        """The controller as JSON-able settings (kind and gains) for a run's record."""
        return {"kind": self.kind}

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def _central_difference(
    signal: Any, q: np.ndarray, v: np.ndarray, x: np.ndarray, a: np.ndarray, x_dot: np.ndarray
) -> np.ndarray:
    """d/dt of ``signal(dt, q, v, x)`` along (1, v, a, x') by a central difference of step
    h = 1e-6 / max(1, |v|, |a|, |x'|) (about 1e-10 relative)."""
    h = 1e-6 / max(1.0, float(np.max(np.abs(np.concatenate([v, a, x_dot])), initial=0.0)))
    plus = signal(h, q + h * v, v + h * a, x + h * x_dot)
    minus = signal(-h, q - h * v, v - h * a, x - h * x_dot)
    return np.asarray((plus - minus) / (2.0 * h))
