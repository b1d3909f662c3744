"""History of the transmitted signal xi_j = v_j + alpha q_j, for delayed coupling.

With constant communication delays T_ij (Theorems 2 and 3 of the paper) robot i
uses xi_j(t - T_ij). The simulator keeps, at every step boundary t_k, the value
xi(t_k) and its one-sided time derivatives, and evaluates xi at any past time by
cubic Hermite interpolation on the interval that contains it. The interpolation
error is O(h^4) on every interval where xi is C^1, so the RK4 scheme keeps its
fourth order.

The derivative of xi jumps when the graph switches (z_i' jumps, and with it the
torque). A switch always falls on a step boundary, so each interval
[t_k, t_{k+1}] carries the right derivative at t_k and the left derivative at
t_{k+1} (they differ only at switch instants).

Before t = 0 the history is given by ``initial_history(t)`` (default: the
constant initial value xi(0), as if the robots had rested at q(0) forever).

Memory: entries older than ``t - max_delay`` (plus one interval) are dropped,
so what is held is bounded by the largest delay, not by the run length.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["XiHistory"]


class XiHistory:
    """Ring of (t_k, xi_k, left/right derivative) samples with Hermite evaluation.

    Parameters
    ----------
    n, m:
        Number of robots and of joints.
    max_delay:
        Largest delay [s] that will be queried; older samples are discarded.
    initial_history:
        ``phi(t) -> (n, m)`` for t < 0 (and its values are used only there).
        ``None`` means constant ``xi(0)``.
    capacity:
        Initial number of samples held (grows when needed).
    """

    def __init__(
        self,
        n: int,
        m: int,
        max_delay: float,
        initial_history: Callable[[float], np.ndarray] | None = None,
        capacity: int = 64,
    ) -> None:
        self.n, self.m = n, m
        self.max_delay = float(max_delay)
        self.initial_history = initial_history
        cap = max(int(capacity), 4)
        self._t = np.empty(cap)
        self._y = np.empty((cap, n, m))
        self._d_right = np.empty((cap, n, m))  # derivative on [t_k, t_{k+1})
        self._d_left = np.empty((cap, n, m))  # derivative on (t_{k-1}, t_k]
        self._count = 0
        self._xi0: np.ndarray | None = None

    # -- filling -------------------------------------------------------------
    def start(self, xi0: np.ndarray) -> None:
        """Set xi(0), the default history for t < 0, before the first stage is evaluated."""
        self._xi0 = np.array(xi0, dtype=float)
        self._count = 0

    def push(self, t: float, xi: np.ndarray, d_left: np.ndarray, d_right: np.ndarray) -> None:
        """Append the sample at step boundary ``t`` (times must increase)."""
        if self._count == self._t.shape[0]:
            self._make_room(t)
        k = self._count
        self._t[k] = t
        self._y[k] = xi
        self._d_left[k] = d_left
        self._d_right[k] = d_right
        self._count = k + 1

    def set_right_derivative(self, d_right: np.ndarray) -> None:
        """Replace the right derivative of the newest sample (after a switch)."""
        self._d_right[self._count - 1] = d_right

    def _make_room(self, t_now: float) -> None:
        horizon = t_now - self.max_delay
        # keep the last sample at or before the horizon: it bounds the oldest interval
        keep_from = max(int(np.searchsorted(self._t[: self._count], horizon, side="right")) - 1, 0)
        if keep_from > self._count // 4:
            kept = self._count - keep_from
            for arr in (self._t, self._y, self._d_left, self._d_right):
                arr[:kept] = arr[keep_from : self._count]
            self._count = kept
        else:
            cap = 2 * self._t.shape[0]
            self._t = _grow(self._t, cap)
            self._y = _grow(self._y, cap)
            self._d_left = _grow(self._d_left, cap)
            self._d_right = _grow(self._d_right, cap)

    @property
    def nbytes(self) -> int:
        """Memory held by the buffers [bytes]."""
        return sum(a.nbytes for a in (self._t, self._y, self._d_left, self._d_right))

    # -- evaluation ----------------------------------------------------------
    def at_edges(self, tau: np.ndarray, sources: np.ndarray) -> np.ndarray:
        """xi_{sources[e]}(tau[e]) for every edge e, shape (E, m).

        ``tau`` (E,) are query times [s], no later than the newest sample.
        """
        count = self._count
        times = self._t[:count]
        out = np.empty((tau.shape[0], self.m))
        before = tau < times[0] if count else np.ones(tau.shape, bool)
        if before.any():
            if self.initial_history is None:
                out[before] = self._initial(0.0)[sources[before]]
            else:
                for e in np.flatnonzero(before):
                    out[e] = self._initial(float(tau[e]))[sources[e]]
        inside = ~before
        if inside.any():
            ti = tau[inside]
            src = sources[inside]
            if count == 1:
                out[inside] = self._y[0, src]
                return out
            k = np.searchsorted(times, ti, side="right") - 1
            np.clip(k, 0, count - 2, out=k)
            t0 = times[k]
            h = times[k + 1] - t0
            s = ((ti - t0) / h)[:, None]
            s2 = s * s
            s3 = s2 * s
            h00 = 2 * s3 - 3 * s2 + 1
            h10 = (s3 - 2 * s2 + s) * h[:, None]
            h01 = -2 * s3 + 3 * s2
            h11 = (s3 - s2) * h[:, None]
            out[inside] = (
                h00 * self._y[k, src]
                + h10 * self._d_right[k, src]
                + h01 * self._y[k + 1, src]
                + h11 * self._d_left[k + 1, src]
            )
        return out

    def _initial(self, t: float) -> np.ndarray:
        if self.initial_history is not None:
            return np.asarray(self.initial_history(t), dtype=float)
        if self._xi0 is None:
            raise RuntimeError("XiHistory.start(xi0) must be called before the first query")
        return self._xi0


def _grow(arr: np.ndarray, cap: int) -> np.ndarray:
    new = np.empty((cap, *arr.shape[1:]), dtype=arr.dtype)
    new[: arr.shape[0]] = arr
    return new
