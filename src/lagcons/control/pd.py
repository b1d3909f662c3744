"""Non-adaptive PD consensus with optional gravity compensation.

Robot i sends y_i = q_i (k = m) and, with the disagreement
e_i = sum_j w_ij(t) [q_i - q_j(t - T_ij)], applies

    tau_i = g_hat_i(q_i) - Kd_i v_i - Kp_i e_i

with no controller state. ``g_hat_i`` is zero (no compensation) or the gravity
torque of a model of robot i: its nominal model (when the plant is perturbed)
or the plant itself (exact compensation). Without exact compensation the
fleet settles where Kp_i e_i balances the gravity error, so the consensus
error does not vanish.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import blame, plural
from ..errors import ControllerError
from .gains import Gain, check_gain_form, expand_gain, gain_json, gain_repr, not_bound
from .protocol import Controller, StatePart

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["PDConsensus", "gravity_models", "check_gravity_models"]


def gravity_models(value: Any) -> tuple[Robot, ...] | None:
    """``gravity_model`` (None, or one Robot per robot) checked; ControllerError (argument
    ``gravity_model``) otherwise."""
    from ..models.robot import Robot

    if value is None:
        return None
    with blame("gravity_model"):
        if isinstance(value, Robot) or not isinstance(value, Sequence):
            raise ControllerError(
                f"gravity_model must be None or a list of Robot (one per robot), got "
                f"{type(value).__name__}",
                value=value,
                valid="None or a list of lagcons.Robot, one per robot",
            )
        for k, model in enumerate(value):
            if not isinstance(model, Robot):
                raise ControllerError(
                    f"gravity_model[{k}] is a {type(model).__name__}, not a Robot",
                    value=model,
                    valid="a lagcons.Robot",
                )
    return tuple(value)


def check_gravity_models(models: Sequence[Robot] | None, robots: Sequence[Robot]) -> None:
    """One gravity model per robot, each with its robot's dof (ControllerError otherwise)."""
    if models is None:
        return
    n = len(robots)
    with blame("gravity_model"):
        if len(models) != n:
            raise ControllerError(
                f"gravity_model lists {plural(len(models), 'robot')} for a fleet of "
                f"{plural(n, 'robot')}",
                value=len(models),
                valid=f"{plural(n, 'robot')} (one model per robot)",
            )
        for i, (model, robot) in enumerate(zip(models, robots)):
            if model.dof != robot.dof:
                raise ControllerError(
                    f"gravity_model[{i}] ({model.name!r}) has {plural(model.dof, 'joint')}, "
                    f"but robot {i} ({robot.name!r}) has {robot.dof}",
                    value=model.dof,
                    valid=robot.dof,
                )


class PDConsensus(Controller):
    """PD consensus tau_i = g_hat_i(q_i) - Kd_i v_i - Kp_i e_i (module docstring).

    Parameters
    ----------
    Kp:
        Position gain Kp_i [N m/rad]: a scalar (times I_m), an (m, m) symmetric
        positive definite matrix, or a list with one per robot.
    Kd:
        Velocity gain Kd_i [N m s/rad], same forms.
    gravity_model:
        ``None`` (g_hat = 0) or one ``Robot`` per robot of the fleet whose
        ``gravity_torque(q)`` is the compensation (each robot's nominal model, or
        the plant robots themselves for exact compensation); same dof as the plant.

    Signal y_i = q_i, shape (m,); no controller state.
    """

    kind = "pd"

    def __init__(self, Kp: Gain, Kd: Gain, gravity_model: Sequence[Robot] | None = None) -> None:

        with blame("Kp"):
            self.Kp = check_gain_form("Kp", Kp)
        with blame("Kd"):
            self.Kd = check_gain_form("Kd", Kd)
        self.gravity_model = gravity_models(gravity_model)
        self._bound: tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]] | None = None

    def __repr__(self) -> str:
        g = "None" if self.gravity_model is None else f"[{len(self.gravity_model)} robots]"
        return f"PDConsensus(Kp={gain_repr(self.Kp)}, Kd={gain_repr(self.Kd)}, gravity_model={g})"

    def to_dict(self) -> dict[str, Any]:
        """Kind, gains and the names of the gravity models (None: no compensation)."""
        return {
            "kind": self.kind,
            "Kp": gain_json(self.Kp),
            "Kd": gain_json(self.Kd),
            "gravity_model": None
            if self.gravity_model is None
            else [r.name for r in self.gravity_model],
        }

    def bind(self, robots: Sequence[Robot]) -> None:
        """Expand the gains and check the gravity models against the fleet."""
        n = len(robots)
        dofs = [r.dof for r in robots]
        with blame("Kp"):
            Kp = expand_gain("Kp", self.Kp, dofs, n, "the robot's dof m")
        with blame("Kd"):
            Kd = expand_gain("Kd", self.Kd, dofs, n, "the robot's dof m")
        check_gravity_models(self.gravity_model, robots)
        self._bound = (Kp, Kd)

    def _gains(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        if self._bound is None:
            raise not_bound(self)
        return self._bound

    def backends(self) -> dict[str, Any]:
        """Compiled (C++), numpy (the fleet form, :mod:`lagcons.loops.laws.pd`) and
        per-robot (these methods): the three paths the tests hold equal."""
        from ..loops.laws.pd import backends

        return backends(self)

    # -- sizes -------------------------------------------------------------------------
    def signal_size(self, robot: Robot) -> int:
        """k = m: y_i = q_i."""
        return robot.dof

    def state_size(self, robot: Robot) -> int:
        """0: the law has no state."""
        return 0

    def state_parts(self, robot: Robot) -> Sequence[StatePart]:
        """No parts."""
        return []

    # -- the law -----------------------------------------------------------------------
    def initial_state(self, i: int, robot: Robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """An empty state, shape (0,)."""
        return np.zeros(0)

    def signal(
        self, i: int, robot: Robot, q: np.ndarray, v: np.ndarray, x: np.ndarray
    ) -> np.ndarray:
        """y_i = q_i, shape (m,) [rad]."""
        return np.array(q, dtype=float)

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
        """dy_i/dt = v_i, exact."""
        return np.array(v, dtype=float)

    def leader_signal(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """A leader sends q_0 [rad]."""
        return np.array(q0, dtype=float)

    def leader_signal_rate(
        self, robot: Robot, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        """q_0'."""
        return np.array(v0, dtype=float)

    #: A leader's q_0 is sent; its rate q_0' feeds the delay history.
    leader_smoothness = 1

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
        """(tau_i = g_hat_i(q_i) - Kd_i v_i - Kp_i e_i (m,) [N m], an empty x_i')."""
        Kp, Kd = self._gains()
        tau = -Kd[i] @ v - Kp[i] @ e
        if self.gravity_model is not None:
            tau = tau + self.gravity_model[i].gravity_torque(q)
        return tau, np.zeros(0)

    def stiffness(self, i: int, robot: Robot) -> float:
        """lambda_max(Kd_i) [N m s/rad]."""
        return float(np.linalg.eigvalsh(self._gains()[1][i])[-1])
