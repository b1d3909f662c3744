"""The dynamic-feedback adaptive consensus controller, equations (3)-(5) of the paper.

For robot i (0-based), with xi = v + alpha q the only quantity sent over the
network (Remark 4) and N_i(t) the robots i receives from at time t:

    z_i'         = -alpha v_i - sum_{j in N_i(t)} w_ij(t) [xi_i - xi_j(t - T_ij)]
    s_i          = v_i - z_i
    tau_i        = -K_i s_i + Y_i(q_i, v_i, z_i, z_i') theta_hat_i
    theta_hat_i' = -Gamma_i Y_i(q_i, v_i, z_i, z_i')^T s_i

with T_ij = 0 when there is no delay (Theorem 1). The controller reads only
its own robot's q_i, v_i and the received xi_j; it never differentiates the
switching weights w_ij(t) (Remark 1): z_i' is computed, not differentiated.

This module holds the gains and their validation. The equations are evaluated
for the whole fleet at once by :class:`lagcons.simulator.NetworkDynamics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import blame, plural, positive_number, real_array
from .errors import ControllerError

__all__ = ["DynamicFeedbackConsensus", "BoundGains", "Gain"]

#: A gain: a scalar (times identity), a square matrix, or one of those per robot.
Gain = float | np.ndarray | Sequence[Any]


class DynamicFeedbackConsensus:
    """Gains of the paper's controller.

    Parameters
    ----------
    alpha:
        The positive constant of the dynamic system (3) [1/s].
    K:
        Feedback gain K_i: a scalar k (meaning k I_m), an (m, m) symmetric
        positive definite matrix used for every robot, or a list with one
        scalar/matrix per robot. [N m s/rad]
    Gamma:
        Adaptation gain Gamma_i: a scalar (times I_p), a (p, p) symmetric
        positive definite matrix, or a list with one per robot (needed when
        robots have different parameter counts p_i and a matrix is wanted).

    The sizes are checked against the fleet by :meth:`bind`.

    Examples
    --------
    The paper's gains: ``DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)``.
    """

    def __init__(self, alpha: float, K: Gain, Gamma: Gain) -> None:
        with blame("alpha"):
            self.alpha = positive_number(alpha, "alpha", unit="1/s", error=ControllerError)
        with blame("K"):
            self.K = _check_gain_form("K", K)
        with blame("Gamma"):
            self.Gamma = _check_gain_form("Gamma", Gamma)

    def __repr__(self) -> str:
        return (
            f"DynamicFeedbackConsensus(alpha={self.alpha}, K={_gain_repr(self.K)}, "
            f"Gamma={_gain_repr(self.Gamma)})"
        )

    def to_dict(self) -> dict[str, Any]:
        """The gains as plain JSON-able values (for a trajectory's settings)."""
        return {"alpha": self.alpha, "K": _gain_json(self.K), "Gamma": _gain_json(self.Gamma)}

    def bind(self, dofs: Sequence[int], n_parameters: Sequence[int]) -> BoundGains:
        """Expand and validate the gains for a fleet.

        Parameters
        ----------
        dofs:
            m_i of each robot.
        n_parameters:
            p_i of each robot.
        """
        n = len(dofs)
        with blame("K"):
            K = _expand("K", self.K, list(dofs), n, "the robot's dof m")
        with blame("Gamma"):
            G = _expand("Gamma", self.Gamma, list(n_parameters), n, "the robot's parameter count p")
        return BoundGains(
            alpha=self.alpha,
            K=K,
            Gamma=G,
            K_scalar=_common_scalar(self.K, n),
            Gamma_scalar=_common_scalar(self.Gamma, n),
        )


@dataclass(frozen=True)
class BoundGains:
    """Gains expanded for one fleet: ``K[i]`` (m_i, m_i), ``Gamma[i]`` (p_i, p_i).

    ``K_scalar`` / ``Gamma_scalar`` hold k when every robot's gain is k I,
    which lets the simulator use a scalar product in its inner loop.
    """

    alpha: float
    K: tuple[np.ndarray, ...]
    Gamma: tuple[np.ndarray, ...]
    K_scalar: float | None
    Gamma_scalar: float | None

    def K_max_eigenvalue(self) -> np.ndarray:
        """Largest eigenvalue of each K_i, shape (n,)."""
        return np.array([np.linalg.eigvalsh(k)[-1] for k in self.K])

    def Gamma_inverse(self) -> tuple[np.ndarray, ...]:
        """Gamma_i^-1 for each robot (for the Lyapunov function)."""
        return tuple(np.linalg.inv(g) for g in self.Gamma)


def _check_gain_form(name: str, gain: Gain) -> Any:
    """Refuse gains that are malformed whatever the fleet; keep the form."""
    if isinstance(gain, (list, tuple)):
        if len(gain) == 0:
            raise ControllerError(
                f"{name}: an empty list of gains", value=gain, valid="one gain per robot"
            )
        return [_check_gain_form(f"{name}[{i}]", g) for i, g in enumerate(gain)]
    arr = real_array(gain, name, finite=False, error=ControllerError)
    if arr.ndim == 0:
        if not np.isfinite(arr) or arr <= 0:
            raise ControllerError(
                f"{name} must be positive, got {float(arr)!r}", value=gain, valid=f"{name} > 0"
            )
        return float(arr)
    if arr.ndim == 1:
        raise ControllerError(
            f"{name} is a 1-D array of shape {arr.shape}: ambiguous. Use np.diag(...) for a "
            "diagonal gain, or a list with one gain per robot",
            value=gain,
            valid="a scalar, a square matrix, or a list of one gain per robot",
        )
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ControllerError(
            f"{name} must be a square matrix, got shape {arr.shape}",
            value=arr.shape,
            valid="(d, d)",
        )
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"{name} has non-finite entries", value=gain, valid="finite entries")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ControllerError(
            f"{name} must be symmetric; max |{name} - {name}^T| = {np.abs(arr - arr.T).max():.3g}",
            value=gain,
            valid="a symmetric positive definite matrix",
        )
    lam = np.linalg.eigvalsh(arr)[0]
    if lam <= 0:
        raise ControllerError(
            f"{name} must be positive definite; its smallest eigenvalue is {lam:.6g}",
            value=gain,
            valid="a symmetric positive definite matrix",
        )
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def _expand(name: str, gain: Any, sizes: list[int], n: int, what: str) -> tuple[np.ndarray, ...]:
    if isinstance(gain, list):
        if len(gain) != n:
            raise ControllerError(
                f"{name} lists {plural(len(gain), 'gain')} for a fleet of {plural(n, 'robot')}",
                value=len(gain),
                valid=f"{plural(n, 'gain')} (one per robot)",
            )
        per = gain
    else:
        per = [gain] * n
    out = []
    for i, (g, d) in enumerate(zip(per, sizes)):
        if isinstance(g, float):
            mat = g * np.eye(d)
        else:
            if g.shape != (d, d):
                raise ControllerError(
                    f"{name} for robot {i} has shape {g.shape}, but {what} is {d}",
                    value=g.shape,
                    valid=(d, d),
                )
            mat = np.array(g)
        mat.setflags(write=False)
        out.append(mat)
    return tuple(out)


def _common_scalar(gain: Any, n: int) -> float | None:
    if isinstance(gain, float):
        return gain
    if isinstance(gain, list) and all(isinstance(g, float) for g in gain):
        if len(set(gain)) == 1:
            return gain[0]
    return None


def _gain_json(gain: Any) -> Any:
    if isinstance(gain, list):
        return [_gain_json(g) for g in gain]
    if isinstance(gain, float):
        return gain
    return np.asarray(gain).tolist()


def _gain_repr(gain: Any) -> str:
    if isinstance(gain, float):
        return repr(gain)
    if isinstance(gain, list):
        return f"[{len(gain)} per-robot gains]"
    return f"<{gain.shape[0]}x{gain.shape[1]} matrix>"
