"""The explicit RK4 step limit of a closed loop, and the check simulate makes of dt."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.gains import BoundGains
from ..control.protocol import Controller
from ..errors import StepSizeError

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = ["RK4_STABILITY_CONSTANT", "stability_step_limit", "step_limits", "check_step_size"]

#: RK4 is stable on s' = -M^-1 K_eff s for h < this * lambda_min(M) / lambda_max(K_eff).
RK4_STABILITY_CONSTANT = 2.785


def step_limits(robots: Sequence[Robot], stiffness: np.ndarray, full: Any = None) -> np.ndarray:
    """h_max,i [s] per robot from each robot's velocity gain lambda_max(K_i) (``stiffness``
    (n,)), or from full gain matrices ``full[i]`` (then lambda_max(K_i + D_i + F_c,i / v_f))."""
    cache: dict[int, float] = {}
    lam_m = np.empty(len(robots))
    lam_k = np.empty(len(robots))
    for i, r in enumerate(robots):
        key = id(r)
        if key not in cache:
            cache[key] = float(r.mass_matrix_min_eigenvalue())
        lam_m[i] = cache[key]
        damping = np.asarray(r.damping, dtype=float)
        coulomb = np.asarray(r.coulomb_friction, dtype=float) / float(r.friction_velocity)
        if full is not None:
            lam_k[i] = np.linalg.eigvalsh(np.asarray(full[i]) + np.diag(damping + coulomb))[-1]
        else:
            # the gain and the (diagonal) joint terms: an upper bound of lambda_max of the sum
            lam_k[i] = float(stiffness[i]) + float(np.max(damping + coulomb, initial=0.0))
    with np.errstate(divide="ignore"):
        return np.where(
            lam_k > 0, RK4_STABILITY_CONSTANT * lam_m / np.maximum(lam_k, 1e-300), np.inf
        )


def stability_step_limit(robots: Sequence[Robot], controller: Any) -> np.ndarray:
    """Per-robot estimate of the explicit RK4 step limit [s], shape (n,).

    h_max,i = 2.785 * lambda_min(M_i) / lambda_max(K_i + D_i + F_c,i / v_f,i): the
    fast mode is s' = -M^-1 (K + D + F_c / v_f) s, where K is the controller's
    velocity gain (``Controller.stiffness``: K_i for the adaptive designs, K_d,i for
    PD; ``FleetController.stiffness`` for a law in fleet form; or the ``K`` of bound
    gains), D the joint damping, and the smoothed Coulomb friction F_c tanh(v / v_f)
    acts near v = 0 like a damping of slope F_c / v_f (both diagonal). lambda_min(M_i)
    is estimated over the joint range (``Robot.mass_matrix_min_eigenvalue``); a robot
    object listed several times is sampled once. Other modes are slower for the usual
    gains.
    """
    from ..control.batched import FleetController
    from ..fleet import Fleet, as_fleet

    robots = list(robots.robots) if isinstance(robots, Fleet) else list(robots)
    if isinstance(controller, BoundGains):
        return step_limits(robots, np.zeros(len(robots)), full=controller.K)
    if isinstance(controller, FleetController):
        fleet = as_fleet(robots)
        controller.bind(fleet)
        return step_limits(robots, np.asarray(controller.stiffness(fleet), dtype=float))
    if isinstance(controller, Controller):
        controller.bind(robots)  # the per-robot gains (idempotent)
        stiff = np.array([float(controller.stiffness(i, r)) for i, r in enumerate(robots)])
        return step_limits(robots, stiff)
    return step_limits(robots, np.asarray(controller, dtype=float).reshape(len(robots)))


def check_step_size(
    robots: Sequence[Robot], stiffness: np.ndarray, dt: float, step_check: str
) -> np.ndarray:
    """The per-robot RK4 step limits; refuse (or warn about) a dt above the smallest."""
    limits = step_limits(robots, stiffness)
    if step_check != "off" and dt > limits.min():
        worst = int(np.argmin(limits))
        msg = (
            f"dt = {dt:.6g} s is above the estimated explicit RK4 stability limit "
            f"{limits[worst]:.4g} s of robot {worst} ({robots[worst].name}): "
            f"2.785 * lambda_min(M) / lambda_max(K + D + F_c / v_f), K the controller's "
            f"velocity gain. Choose dt <= {0.8 * limits[worst]:.3g} s"
        )
        if step_check == "error":
            raise StepSizeError(msg, value=dt, valid=f"dt <= {limits[worst]:.4g}")
        warnings.warn(msg, RuntimeWarning, stacklevel=4)
    return limits
