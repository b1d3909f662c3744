"""Gains of the consensus controllers: a scalar (times identity), a symmetric positive
definite matrix, or one of those per robot; validated once, expanded per fleet."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import plural, real_array
from ..errors import ControllerError

__all__ = [
    "Gain",
    "BoundGains",
    "check_gain_form",
    "expand_gain",
    "common_scalar",
    "gain_json",
    "gain_repr",
    "gain_for",
    "not_bound",
    "FleetGain",
]

#: A gain: a scalar (times identity), a square matrix, or one of those per robot.
Gain = float | np.ndarray | Sequence[Any]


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

    def Gamma_inverse(self) -> tuple[np.ndarray, ...]:
        """Gamma_i^-1 for each robot (for the Lyapunov function); ControllerError when a
        Gamma_i is zero (no adaptation: there is no such V_i)."""
        if not self.adaptive:
            raise ControllerError(
                "Gamma = 0 (the estimates are frozen): V_i has no Gamma^-1 term",
                value=0.0,
                valid="Gamma > 0 for the Lyapunov function",
            )
        return tuple(np.linalg.inv(g) for g in self.Gamma)

    @property
    def adaptive(self) -> bool:
        """Whether every Gamma_i is nonzero (positive definite)."""
        return all(np.any(g) for g in self.Gamma)


def check_gain_form(name: str, gain: Gain, *, allow_zero: bool = False) -> Any:
    """Refuse gains that are malformed whatever the fleet; keep the form.

    With ``allow_zero``, the scalar 0 is accepted too (e.g. Gamma = 0: no adaptation).
    """
    if isinstance(gain, (list, tuple)):
        if len(gain) == 0:
            raise ControllerError(
                f"{name}: an empty list of gains", value=gain, valid="one gain per robot"
            )
        return [
            check_gain_form(f"{name}[{i}]", g, allow_zero=allow_zero) for i, g in enumerate(gain)
        ]
    arr = real_array(gain, name, finite=False, error=ControllerError)
    if arr.ndim == 0:
        if not np.isfinite(arr) or arr < 0 or (arr == 0 and not allow_zero):
            valid = f"{name} >= 0" if allow_zero else f"{name} > 0"
            raise ControllerError(
                f"{name} must be {'non-negative' if allow_zero else 'positive'}, got "
                f"{float(arr)!r}",
                value=gain,
                valid=valid,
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


def expand_gain(
    name: str, gain: Any, sizes: list[int], n: int, what: str
) -> tuple[np.ndarray, ...]:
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


def common_scalar(gain: Any, n: int) -> float | None:
    if isinstance(gain, float):
        return gain
    if isinstance(gain, list) and all(isinstance(g, float) for g in gain):
        if len(set(gain)) == 1:
            return gain[0]
    return None


def gain_json(gain: Any) -> Any:
    if isinstance(gain, list):
        return [gain_json(g) for g in gain]
    if isinstance(gain, float):
        return gain
    return np.asarray(gain).tolist()


def gain_repr(gain: Any) -> str:
    if isinstance(gain, float):
        return repr(gain)
    if isinstance(gain, list):
        return f"[{len(gain)} per-robot gains]"
    return f"<{gain.shape[0]}x{gain.shape[1]} matrix>"


def gain_for(name: str, gain: Any, i: int, size: int) -> np.ndarray:
    """Robot i's gain as a (size, size) matrix, from a form checked by :func:`check_gain_form`.

    Raises :class:`ControllerError` when the size does not match (the robot's dof or
    parameter count) or a per-robot list has no entry i.
    """
    g = gain
    if isinstance(gain, list):
        if not 0 <= i < len(gain):
            raise ControllerError(
                f"{name} lists {plural(len(gain), 'gain')}: none for robot {i}",
                value=len(gain),
                valid=f"at least {i + 1} gains (one per robot)",
            )
        g = gain[i]
    if isinstance(g, float):
        return g * np.eye(size)
    if g.shape != (size, size):
        raise ControllerError(
            f"{name} for robot {i} has shape {g.shape}, but the robot needs ({size}, {size})",
            value=g.shape,
            valid=(size, size),
        )
    return np.asarray(g)


def not_bound(controller: object) -> ControllerError:
    """The error of a controller's per-robot method called before ``bind(robots)``."""
    return ControllerError(
        f"{type(controller).__name__} is not bound to a fleet: call bind(robots) first "
        "(simulate does)",
        value=None,
        valid="controller.bind(robots) before the per-robot methods",
    )


class FleetGain:
    """Per-robot gains G_i applied to every robot at once: ``apply(x)`` is G_i x_i for
    each robot, on (n, d) rows padded to the fleet's width d, or on one flat vector of
    ragged blocks (sizes d_i, e.g. Gamma_i on the p_i parameters of a flat theta).

    The gain is classified once: ``mode`` 0 = every G_i is g I (``scalar``), 1 = every
    G_i diagonal (``diagonal``, in the layout of x), 2 = full matrices. The compiled
    kernel takes the same classification (:meth:`spec`).
    """

    def __init__(
        self,
        mats: Sequence[np.ndarray],
        scalar: float | None,
        sizes: Sequence[int] | np.ndarray,
        width: int | None,
    ) -> None:
        self.sizes = [int(d) for d in sizes]
        self.width = width  # None: flat ragged blocks
        self.mats = [np.asarray(g, dtype=float) for g in mats]
        n = len(self.mats)
        if scalar is not None:
            self.mode, self.scalar = 0, float(scalar)
        elif all(np.all(g == np.diag(np.diag(g))) for g in self.mats):
            self.mode, self.scalar = 1, 0.0
        else:
            self.mode, self.scalar = 2, 0.0
        if width is None:
            self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.intp)
            self.diagonal = np.concatenate([np.diag(g) for g in self.mats]) if n else np.zeros(0)
            if self.mode == 2:
                from scipy.sparse import block_diag

                self.block = block_diag(self.mats, format="csr")
        else:
            self.diagonal = np.zeros((n, width))
            self.full = np.zeros((n, width, width))
            for i, (g, d) in enumerate(zip(self.mats, self.sizes)):
                self.diagonal[i, :d] = np.diag(g)
                self.full[i, :d, :d] = g

    def apply(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """G_i x_i for every robot (x (n, width) or flat), into ``out`` when given."""
        if self.mode == 0:
            return np.multiply(x, self.scalar, out=out)
        if self.mode == 1:
            return np.multiply(x, self.diagonal, out=out)
        if self.width is None:
            result = self.block @ x
        else:
            result = np.matmul(self.full, x[:, :, None])[:, :, 0]
        if out is None:
            return result
        out[...] = result
        return out

    def max_eigenvalues(self) -> np.ndarray:
        """lambda_max(G_i) for every robot, (n,)."""
        return np.array([float(np.linalg.eigvalsh(g)[-1]) if g.size else 0.0 for g in self.mats])

    def spec(self) -> tuple[int, float, np.ndarray]:
        """(mode, scalar, values) for the compiled kernel: values are the diagonal in x's
        layout (mode 1) or every robot's matrix row-major, one after the other (mode 2)."""
        if self.mode == 0:
            return 0, self.scalar, np.zeros(0)
        if self.mode == 1:
            return 1, 0.0, np.ascontiguousarray(self.diagonal, dtype=float).reshape(-1)
        return (
            2,
            0.0,
            np.concatenate([g.reshape(-1) for g in self.mats]) if self.mats else np.zeros(0),
        )
