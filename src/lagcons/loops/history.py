"""History of the transmitted signal y_j (the paper's xi_j = v_j + alpha q_j), for delays.

With communication delays T_ij (Theorems 2 and 3 of the paper) robot i uses
y_j(t - T_ij). The simulator keeps, at every step boundary t_k, the value y(t_k)
and its one-sided time derivatives, and evaluates y at any past time by cubic
Hermite interpolation on the interval that contains it. The interpolation error is
O(h^4) on every interval where y is C^1, so the RK4 scheme keeps its fourth order.

The derivative of y jumps when the graph switches (for the paper's law z_i' jumps,
and with it the torque). A switch always falls on a step boundary, so each interval
[t_k, t_{k+1}] carries the right derivative at t_k and the left derivative at
t_{k+1} (they differ only at switch instants).

Before t = 0 the history is given by ``initial_history(t)`` (default: the
constant initial value y(0), as if the robots had rested at q(0) forever).

Memory: entries older than ``t - max_delay`` (plus one interval) are dropped,
so what is held is bounded by the largest delay, not by the run length.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable

import numpy as np

from .._validation import real_array

__all__ = ["SignalHistory", "initial_value"]


class SignalHistory:
    """Ring of (t_k, y_k, left/right derivative) samples with Hermite evaluation.

    Parameters
    ----------
    n, k:
        Number of robots and the signal size.
    max_delay:
        Largest delay [s] that will be queried; older samples are discarded.
    initial_history:
        ``phi(t) -> (n, k)`` for t < 0 (and its values are used only there).
        ``None`` means constant ``y(0)``.
    capacity:
        Initial number of samples held (grows when needed).

    Sample k is stored as three rows ``[d_left_k, y_k, d_right_k]`` of one
    (3 capacity, n k) array, so the four rows an interval [t_k, t_{k+1}] needs
    (y_k, d_right_k, d_left_{k+1}, y_{k+1}) are contiguous and y of every
    robot at one time is a single (4,) @ (4, n k) product.
    """

    def __init__(
        self,
        n: int,
        k: int,
        max_delay: float,
        initial_history: Callable[[float], np.ndarray] | None = None,
        capacity: int = 64,
    ) -> None:
        self.n, self.k = n, k
        self.max_delay = float(max_delay)
        self.initial_history = initial_history
        cap = max(int(capacity), 4)
        self._rows = np.zeros((3 * cap, n * k))
        self._times: list[float] = []
        self._t = np.zeros(cap)  # the same times as an array, for at_edges' searchsorted
        self._y0: np.ndarray | None = None
        self._weights = np.zeros(4)
        #: Incremented whenever recorded values may change (start), so
        #: callers may cache y(t) between increments: a recorded sample is never rewritten.
        self.generation = 0

    # -- filling -------------------------------------------------------------
    def start(self, y0: np.ndarray) -> None:
        """Set y(0), the default history for t < 0, before the first stage is evaluated."""
        self._y0 = np.array(y0, dtype=float).reshape(self.n, self.k)
        self._times = []
        self.generation += 1

    def next_slot(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Append a sample at step boundary ``t`` (times must increase) and return its
        views ``(y, d_left, d_right)``, each shape (n, k), for the caller to fill."""
        if len(self._times) * 3 == self._rows.shape[0]:
            self._make_room(t)
        k = len(self._times)
        self._times.append(float(t))
        self._t[k] = t
        rows = self._rows
        shape = (self.n, self.k)
        return (
            rows[3 * k + 1].reshape(shape),
            rows[3 * k].reshape(shape),
            rows[3 * k + 2].reshape(shape),
        )

    def push(self, t: float, y_t: np.ndarray, d_left: np.ndarray, d_right: np.ndarray) -> None:
        """Append the sample at step boundary ``t`` (times must increase)."""
        y, left, right = self.next_slot(t)
        y[...] = y_t
        left[...] = d_left
        right[...] = d_right

    def _make_room(self, t_now: float) -> None:
        horizon = t_now - self.max_delay
        count = len(self._times)
        # keep the last sample at or before the horizon: it bounds the oldest interval
        keep_from = max(bisect.bisect_right(self._times, horizon) - 1, 0)
        if keep_from > count // 4:
            kept = count - keep_from
            self._rows[: 3 * kept] = self._rows[3 * keep_from : 3 * count]
            self._t[:kept] = self._t[keep_from:count]
            del self._times[:keep_from]
        else:
            new = np.zeros((2 * self._rows.shape[0], self._rows.shape[1]))
            new[: self._rows.shape[0]] = self._rows
            self._rows = new
            self._t = np.concatenate([self._t, np.zeros(self._t.shape[0])])

    @property
    def nbytes(self) -> int:
        """Memory held by the buffers [bytes]."""
        return int(self._rows.nbytes) + 8 * (self._rows.shape[0] // 3)  # rows + times

    @property
    def count(self) -> int:
        """Number of samples held."""
        return len(self._times)

    # -- evaluation ----------------------------------------------------------
    def interpolate_into(self, when: float, out: np.ndarray) -> np.ndarray:
        """y of every robot at time ``when`` [s] (no later than the newest sample), written
        into ``out`` (n k,) (robot-major), and returned."""
        times = self._times
        count = len(times)
        if count == 0 or when < times[0]:
            out[...] = np.reshape(self._initial(when), -1)
            return out
        if count == 1:
            out[...] = self._rows[1]
            return out
        k = min(bisect.bisect_right(times, when) - 1, count - 2)
        t0 = times[k]
        h = times[k + 1] - t0
        s = (when - t0) / h
        s2 = s * s
        s3 = s2 * s
        w = self._weights
        # rows y_k, d_right_k, d_left_{k+1}, y_{k+1}
        w[0] = 2 * s3 - 3 * s2 + 1
        w[1] = (s3 - 2 * s2 + s) * h
        w[2] = (s3 - s2) * h
        w[3] = -2 * s3 + 3 * s2
        np.dot(w, self._rows[3 * k + 1 : 3 * k + 5], out=out)
        return out

    def at_edges(self, tau: np.ndarray, sources: np.ndarray) -> np.ndarray:
        """y_{sources[e]}(tau[e]) for every edge e, shape (E, k).

        ``tau`` (E,) are query times [s], no later than the newest sample.
        """
        count = len(self._times)
        times = self._t[:count]
        out = np.empty((tau.shape[0], self.k))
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
            samples = self._rows[: 3 * count].reshape(count, 3, self.n, self.k)
            if count == 1:
                out[inside] = samples[0, 1, src]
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
                h00 * samples[k, 1, src]
                + h10 * samples[k, 2, src]
                + h01 * samples[k + 1, 1, src]
                + h11 * samples[k + 1, 0, src]
            )
        return out

    def _initial(self, t: float) -> np.ndarray:
        if self.initial_history is not None:
            return initial_value(self.initial_history, t, self.n, self.k)
        if self._y0 is None:
            raise RuntimeError("SignalHistory.start(y0) must be called before the first query")
        return self._y0


def initial_value(phi: Callable[[float], np.ndarray], t: float, n: int, k: int) -> np.ndarray:
    """phi(t), the signal (n, k) before t = 0 of a user's ``initial_history``, checked."""
    return real_array(
        phi(t),
        f"initial_history(t={t:.6g})",
        shape=(n, k),
        expected=f"(n, k) = ({n}, {k})",
        hint=": the signal of every robot before t = 0",
    )
