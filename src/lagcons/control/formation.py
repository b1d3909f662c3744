"""Formation offsets: agreement on x_i - b_i(t) instead of on x_i.

A law given offsets seeks x_i - b_i = x_j - b_j for every pair (and x_i - b_i = x_0
with a leader), where x_i is what the law agrees on (the joint positions q_i, or a
frame's position p_i [m] for a task-space law): robot i holds its place b_i in the
formation. :class:`Offsets` holds b_i(t), b_i'(t), b_i''(t) for the n robots, either
constant (an (n, d) array) or one :class:`~lagcons.motions.Motion` per robot (a
formation that changes shape). Offsets that are the same on every robot shift the
agreement point and change nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .._validation import plural, real_array
from ..errors import ControllerError
from ..motions import Motion

__all__ = ["Offsets", "as_offsets"]


class Offsets:
    """b_i(t) for n robots, d coordinates each (module docstring).

    Parameters
    ----------
    value:
        An (n, d) array (constant offsets [rad or m]), or a sequence of n motions
        (:class:`~lagcons.motions.Motion`) of d coordinates each.
    """

    def __init__(self, value: npt.ArrayLike | Sequence[Motion]) -> None:
        self.motions: tuple[Motion, ...] | None = None
        motions = list(value) if isinstance(value, Sequence) else []
        if motions and all(isinstance(m, Motion) for m in motions):
            dims = {m.dim for m in motions}
            if len(dims) != 1:
                raise ControllerError(
                    f"the offsets' motions have {sorted(dims)} coordinates: they need one size",
                    value=sorted(dims),
                    valid="motions of one size d",
                )
            self.motions = tuple(motions)
            self.n, self.d = len(motions), dims.pop()
            self._b = np.zeros((self.n, self.d))
            self._zero = None
        else:
            b = real_array(value, "offsets", error=ControllerError)
            if b.ndim != 2:
                raise ControllerError(
                    f"offsets has shape {b.shape}: expected (n, d), one row per robot (or one "
                    "Motion per robot)",
                    value=b.shape,
                    valid="(n, d)",
                )
            self.n, self.d = b.shape
            self._b = b.copy()
            self._zero = np.zeros_like(b)
        self._t: float | None = None
        self._now: tuple[np.ndarray, np.ndarray, np.ndarray] = (self._b, self._b, self._b)

    @property
    def constant(self) -> bool:
        """Whether b does not change with time."""
        return self.motions is None

    @property
    def continuous_derivatives(self) -> float:
        """How many derivatives of b are continuous (the roughest robot's)."""
        if self.motions is None:
            return float("inf")
        return min(m.continuous_derivatives for m in self.motions)

    def check(self, n: int, d: int, what: str) -> None:
        """Refuse offsets that do not fit n robots of d coordinates (``what`` names them)."""
        if (self.n, self.d) != (n, d):
            raise ControllerError(
                f"offsets has shape ({self.n}, {self.d}); expected ({n}, {d}): one row per "
                f"robot ({plural(n, 'robot')}), one column per coordinate ({what})",
                value=(self.n, self.d),
                valid=(n, d),
            )

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(b, b', b'') at time t [s], each (n, d) (internal buffers: do not modify)."""
        if self.motions is None:
            assert self._zero is not None
            return self._b, self._zero, self._zero
        if t != self._t:
            rows = [m.at(t) for m in self.motions]
            self._now = tuple(np.stack([r[k] for r in rows]) for k in range(3))  # type: ignore[assignment]
            self._t = t
        return self._now

    def of(self, i: int, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot i's (b_i, b_i', b_i'') at time t, each (d,) (new arrays)."""
        if self.motions is None:
            return self._b[i].copy(), np.zeros(self.d), np.zeros(self.d)
        return self.motions[i].at(t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the constant offsets, or the motions' settings."""
        if self.motions is None:
            return {"constant": self._b.tolist()}
        return {"motions": [m.to_dict() for m in self.motions]}


def as_offsets(value: Offsets | npt.ArrayLike | Sequence[Motion] | None) -> Offsets | None:
    """``value`` as :class:`Offsets` (None stays None)."""
    if value is None or isinstance(value, Offsets):
        return value
    return Offsets(value)
