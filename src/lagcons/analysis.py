"""The quantities of the proof of Theorem 1, computed for a topology or from a Trajectory.

The proof writes the sliding vectors xi_i = dq_i/dt + alpha q_i (eq. (14)),
their differences xi_E,i = xi_i - xi_{i+1} (i = 1..n-1) and obtains
xi_E' = -Omega(t) xi_E + s_E' (eq. (17)). With E the (n-1) x n difference
matrix (xi_E = E xi), Omega = E L E^+ for the weighted Laplacian L of the graph
active at t (E L = Omega E because L 1 = 0). Each joint follows the same
(n-1)-dimensional system, so everything here is per joint: shape (n-1, n-1).

* :func:`transition_matrix` Phi(t, t0) of xi_E' = -Omega(t) xi_E (eq. (17)
  without input: a product of matrix exponentials over the switching intervals);
* :func:`transition_norms` |Phi(t, t0)| (spectral norm) on a time grid;
* :func:`fit_decay_bound` l1, l2 of eq. (9), |Phi(t, t0)| <= l1 exp(-l2 (t - t0)),
  *fitted* to |Phi| over sampled t0 and lags of a finite horizon (:class:`DecayBound`);
  :func:`decay_bound_excess` how far denser start times exceed that fitted envelope;
* :func:`long_run_decay_rate` -log |Phi(T, 0)| / T, the measured long-run rate of Phi;
* :func:`measured_decay_rate` the exponential rate of a run's consensus error;
* :func:`signal_norms` the L2 and L_inf norms of s, q_E and xi_E (the signals
  the proof shows are in L2 and L_inf).

Fitted is not predicted: eq. (9) states that *some* l1, l2 exist when the
system is uniformly asymptotically stable; the fitted pair describes the
sampled part of one switching sequence. For i.i.d. random switching among
graphs none of which has a spanning tree (the paper's), one graph can stay
active arbitrarily long with positive probability, and no single pair holds
uniformly on an infinite horizon; the fitted l2 is a finite-horizon rate, and
the envelope is exceeded between the sampled start times (measure by how much
with :func:`decay_bound_excess`).

Times in s, rates in 1/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import is_integer, positive_number
from .errors import InvalidArgumentError

__all__ = [
    "DecayBound",
    "difference_matrix",
    "disagreement_matrix",
    "transition_matrix",
    "transition_norms",
    "fit_decay_bound",
    "decay_bound_excess",
    "long_run_decay_rate",
    "measured_decay_rate",
    "signal_norms",
]


def difference_matrix(n: int) -> np.ndarray:
    """E, shape (n-1, n): (E x)_i = x_i - x_{i+1} (the proof's xi_E = E xi, per joint)."""
    if not is_integer(n, 2):
        raise InvalidArgumentError(
            f"n = {n!r}: the disagreement needs at least 2 robots", value=n, valid="an int >= 2"
        )
    e = np.zeros((n - 1, n))
    idx = np.arange(n - 1)
    e[idx, idx] = 1.0
    e[idx, idx + 1] = -1.0
    return e


def disagreement_matrix(laplacian: np.ndarray) -> np.ndarray:
    """Omega = E L E^+, shape (n-1, n-1), for an (n, n) Laplacian L (rows summing to 0)."""
    lap = np.asarray(laplacian, dtype=float)
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1]:
        raise InvalidArgumentError(
            f"a Laplacian of shape {lap.shape}", value=lap.shape, valid="a square (n, n) matrix"
        )
    e = difference_matrix(lap.shape[0])
    return e @ lap @ np.linalg.pinv(e)


class _Propagator:
    """Phi(t, t0) on [0, horizon]: exp(-Omega_k h) per graph k and duration h, cached."""

    def __init__(self, topology: Any, horizon: float) -> None:
        from scipy.linalg import expm

        self._expm = expm
        self.omegas = [disagreement_matrix(g.laplacian) for g in topology.graphs]
        end = max(float(horizon), 1e-12)
        #: the switching instants in (0, horizon) and the graph index on each interval
        self.switches = np.asarray(topology.switch_times(end), dtype=float)
        self.indices = np.asarray(topology.index_sequence(end), dtype=int)
        self._cache: dict[tuple[int, float], np.ndarray] = {}

    def step(self, k: int, h: float) -> np.ndarray:
        """exp(-Omega_k h), shape (n-1, n-1)."""
        key = (k, round(h, 12))
        out = self._cache.get(key)
        if out is None:
            out = self._expm(-self.omegas[k] * h)
            if len(self._cache) < 10_000:
                self._cache[key] = out
        return out

    def along(self, t0: float, times: np.ndarray) -> np.ndarray:
        """Phi(t, t0) for each t of the sorted ``times`` (>= t0), shape (len(times), n-1, n-1)."""
        size = self.omegas[0].shape[0]
        out = np.empty((len(times), size, size))
        phi = np.eye(size)
        t_now = float(t0)
        # interval j is [switches[j-1], switches[j]) with graph indices[j]
        j = int(np.searchsorted(self.switches, t_now, side="right"))
        for out_k, t in enumerate(times):
            t = float(t)
            while t_now < t:
                end = float(self.switches[j]) if j < self.switches.size else math.inf
                stop = min(end, t)
                phi = self.step(int(self.indices[j]), stop - t_now) @ phi
                t_now = stop
                if stop >= end:
                    j += 1
            out[out_k] = phi
        return out


def transition_matrix(topology: Any, t: float, t0: float = 0.0) -> np.ndarray:
    """Phi(t, t0) of xi_E' = -Omega(t) xi_E, shape (n-1, n-1) (per joint), for t >= t0 >= 0 [s]."""
    t0 = float(t0)
    t = float(t)
    if not (math.isfinite(t0) and math.isfinite(t) and 0 <= t0 <= t):
        raise InvalidArgumentError(
            f"t = {t} s, t0 = {t0} s: expected finite times 0 <= t0 <= t [s]",
            value=(t, t0),
            valid="finite times 0 <= t0 <= t [s]",
        )
    return _Propagator(topology, t).along(t0, np.array([t]))[0]


def transition_norms(topology: Any, t0: float, times: Any) -> np.ndarray:
    """|Phi(t, t0)| (spectral norm) for each t of ``times`` (sorted, >= t0) [s]; shape (len,)."""
    ts = np.asarray(times, dtype=float)
    if ts.ndim != 1 or ts.size == 0 or np.any(np.diff(ts) < 0) or ts[0] < t0:
        raise InvalidArgumentError(
            f"times must be a sorted 1-D array >= t0 = {t0}", value=ts, valid="sorted times >= t0"
        )
    phis = _Propagator(topology, float(ts[-1])).along(float(t0), ts)
    return np.linalg.norm(phis, ord=2, axis=(1, 2))


@dataclass(frozen=True)
class DecayBound:
    """l1, l2 of eq. (9) *fitted* to |Phi(t0 + lag, t0)| at the sampled t0 and lags.

    ``l1`` (>= 1), ``l2`` [1/s] (> 0 when the fitted norms decay), ``starts`` the
    t0 [s] used, ``lags`` the t - t0 [s] sampled, ``envelope`` the largest
    log |Phi(t0 + lag, t0)| over the t0 at each lag (shape (len(lags),)).

    ``l1 exp(-l2 lag)`` holds at the samples by construction; it is a description
    of them, not a bound proved for other t0 or longer horizons
    (:func:`decay_bound_excess` measures how far other start times exceed it).
    """

    l1: float
    l2: float
    starts: np.ndarray
    lags: np.ndarray
    envelope: np.ndarray


def fit_decay_bound(
    topology: Any,
    horizon: float,
    *,
    window: float | None = None,
    n_starts: int = 20,
    n_lags: int = 200,
    floor: float = 1e-12,
) -> DecayBound:
    """Fit eq. (9)'s l1, l2 to |Phi(t0 + lag, t0)| for ``n_starts`` t0 in [0, horizon - window].

    ``window`` [s] (default horizon / 2) is the longest lag; l2 is minus the
    least-squares slope of the worst case (over the sampled t0) log-norm on the
    second half of the lags (norms below ``floor`` are left out as round-off), and
    l1 the smallest constant making the envelope hold at every sample. A fit over
    a finite horizon and a finite set of t0: see the module docstring for why it
    is not a prediction, :func:`decay_bound_excess` for how much other t0 exceed
    it and :func:`long_run_decay_rate` for the measured long-run rate.
    """
    horizon = positive_number(horizon, "horizon")
    window = horizon / 2 if window is None else positive_number(window, "window")
    if window > horizon:
        raise InvalidArgumentError(
            f"window = {window} s is longer than the horizon {horizon} s",
            value=window,
            valid=f"a window <= {horizon} s",
        )
    prop = _Propagator(topology, horizon)
    starts = np.linspace(0.0, horizon - window, n_starts)
    lags = np.linspace(0.0, window, n_lags)
    logs = np.empty((n_starts, n_lags))
    for k, t0 in enumerate(starts):
        norms = np.linalg.norm(prop.along(float(t0), t0 + lags), ord=2, axis=(1, 2))
        logs[k] = np.log(np.maximum(norms, 1e-300))
    envelope = logs.max(axis=0)
    tail = (lags >= window / 2) & (envelope > math.log(floor))
    if tail.sum() < 3:  # decays to round-off early: fit where it is above the floor
        tail = envelope > math.log(floor)
    if tail.sum() < 2:
        raise InvalidArgumentError(
            f"|Phi| falls below {floor:g} at once: shorten the window ({window} s)",
            value=window,
            valid="a window over which |Phi| stays above the floor",
        )
    slope = float(np.polyfit(lags[tail], envelope[tail], 1)[0])
    l2 = -slope
    ok = envelope > math.log(floor)
    l1 = float(math.exp(np.max(logs[:, ok] + l2 * lags[ok])))
    return DecayBound(max(l1, 1.0), l2, starts, lags, envelope)


def decay_bound_excess(
    topology: Any, bound: DecayBound, *, n_starts: int = 200, floor: float = 1e-12
) -> float:
    """How far |Phi(t0 + lag, t0)| exceeds the fitted l1 exp(-l2 lag) at denser start times.

    ``n_starts`` t0 evenly spaced over the fit's span of start times, at the fit's
    lags (norms below ``floor`` left out). Returns max |Phi| / (l1 exp(-l2 lag)) - 1:
    <= 0 when the envelope holds there too, e.g. 0.02 when it is exceeded by 2 %.
    """
    if not is_integer(n_starts, 2):
        raise InvalidArgumentError(
            f"n_starts = {n_starts!r}", value=n_starts, valid="an integer >= 2"
        )
    lags = np.asarray(bound.lags, dtype=float)
    end = float(bound.starts[-1]) + float(lags[-1])
    prop = _Propagator(topology, max(end, 1e-12))
    log_env = math.log(bound.l1) - bound.l2 * lags
    worst = -math.inf
    for t0 in np.linspace(float(bound.starts[0]), float(bound.starts[-1]), n_starts):
        norms = np.linalg.norm(prop.along(float(t0), t0 + lags), ord=2, axis=(1, 2))
        ok = norms > floor
        if ok.any():
            worst = max(worst, float(np.max(np.log(norms[ok]) - log_env[ok])))
    return math.expm1(worst) if math.isfinite(worst) else math.nan


def long_run_decay_rate(topology: Any, horizon: float, t0: float = 0.0) -> float:
    """-log |Phi(t0 + horizon, t0)| / horizon [1/s]: the rate Phi decays at over one long span.

    Measured on the topology's own switching sequence (the product of the matrix
    exponentials, renormalised at every switch and within long intervals, so that
    long horizons do not underflow). For random switching it converges, as the horizon grows, to the
    sequence's top Lyapunov exponent (with a minus sign); over a short horizon it
    depends on the draws.
    """
    horizon = positive_number(horizon, "horizon")
    t0 = float(t0)
    prop = _Propagator(topology, t0 + horizon)
    size = prop.omegas[0].shape[0]
    phi = np.eye(size)
    log_norm = 0.0
    t_now, t_end = t0, t0 + horizon
    j = int(np.searchsorted(prop.switches, t_now, side="right"))
    # a long interval is cut into pieces over which |exp(-Omega h)| >= e^-20: no underflow
    pieces = [20.0 / max(1.0, float(np.linalg.norm(om, ord=2))) for om in prop.omegas]
    while t_now < t_end:
        end = min(float(prop.switches[j]) if j < prop.switches.size else math.inf, t_end)
        k = int(prop.indices[j])
        stop = min(end, t_now + pieces[k])
        phi = prop.step(k, stop - t_now) @ phi
        scale = float(np.linalg.norm(phi, ord=2))
        if scale == 0.0:
            return math.inf
        log_norm += math.log(scale)
        phi /= scale
        t_now = stop
        if stop >= end:
            j += 1
    return -log_norm / horizon


def measured_decay_rate(trajectory: Any, *, low: float = 1e-9, high: float = 0.1) -> float:
    """The exponential rate [1/s] of a run's consensus error: minus the slope of log(error).

    Fitted (least squares) from the first time the error falls below ``high``
    times its initial value until it first falls below ``low`` [rad, or m for a
    task-space run] (round-off floor); NaN when fewer than 10 samples fall in that band.
    The error is :meth:`Trajectory.agreement_error` (the paper's consensus error for a
    joint-space run without offsets).
    """
    err = np.asarray(trajectory.agreement_error(), dtype=float)
    t = np.asarray(trajectory.t, dtype=float)
    if err.size < 2 or not np.all(np.isfinite(err)) or err[0] <= 0:
        return math.nan
    below_high = np.flatnonzero(err < high * err[0])
    if below_high.size == 0:
        return math.nan
    start = int(below_high[0])
    below_low = np.flatnonzero(err[start:] < low)
    stop = start + int(below_low[0]) if below_low.size else err.size
    if stop - start < 10:
        return math.nan
    slope = np.polyfit(t[start:stop], np.log(err[start:stop]), 1)[0]
    return float(-slope)


def _l2(t: np.ndarray, x: np.ndarray) -> float:
    """sqrt(int |x(t)|^2 dt) (trapezoid) of x with shape (N, ...)."""
    from scipy.integrate import trapezoid

    sq = (x.reshape(len(t), -1) ** 2).sum(axis=1)
    return float(math.sqrt(trapezoid(sq, t)))


def _linf(x: np.ndarray) -> float:
    """max over time of the Euclidean norm of x(t) (x shape (N, ...))."""
    return float(np.linalg.norm(x.reshape(len(x), -1), axis=1).max())


def signal_norms(trajectory: Any, *, alpha: float | None = None) -> dict[str, float]:
    """L2 and L_inf norms of s, q_E, xi_E and the consensus error of a Trajectory.

    q_E = E q and xi_E = E (v + alpha q) stack the differences of neighbours in
    robot order ((N, n-1, m)); s is the adaptive controllers' s_i (NaN for a
    controller without one); alpha [1/s] defaults to the run's controller's
    (NaN norms of xi_E when it has none). Keys ``s_L2``, ``s_Linf``, ``qE_L2``,
    ``qE_Linf``, ``xiE_L2``, ``xiE_Linf``, ``consensus_error_L2`` (L2 in
    unit * s^(1/2), L_inf in the signal's unit).
    """
    t = np.asarray(trajectory.t, dtype=float)
    q = np.asarray(trajectory.q, dtype=float)
    v = np.asarray(trajectory.v, dtype=float)
    e = difference_matrix(q.shape[1])
    q_e = np.einsum("kn,tnm->tkm", e, q)
    out: dict[str, float] = {}
    if alpha is None:
        alpha = trajectory.settings.get("controller", {}).get("alpha")
    if alpha is None:
        out["xiE_L2"] = out["xiE_Linf"] = math.nan
    else:
        xi_e = np.einsum("kn,tnm->tkm", e, v + float(alpha) * q)
        out["xiE_L2"], out["xiE_Linf"] = _l2(t, xi_e), _linf(xi_e)
    out["qE_L2"], out["qE_Linf"] = _l2(t, q_e), _linf(q_e)
    if "s" in trajectory.outputs:
        s = np.asarray(trajectory.s, dtype=float)
        out["s_L2"], out["s_Linf"] = _l2(t, s), _linf(s)
    else:
        out["s_L2"] = out["s_Linf"] = math.nan
    out["consensus_error_L2"] = _l2(t, np.asarray(trajectory.agreement_error()))
    return out
