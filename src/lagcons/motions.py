"""Prescribed motions x(t): a leader's trajectory, a formation's time-varying offsets.

A :class:`Motion` gives, at any time t >= 0 [s], a point x(t) of d coordinates and its
first two derivatives x'(t), x''(t) (joint positions [rad] for a joint-space leader,
a position [m] for a task-space one, an offset for a formation). It also says how
smooth it is (:attr:`Motion.continuous_derivatives`: how many derivatives are
continuous; a law refuses a leader too rough for it) and, where it can, a bound on
its acceleration (:meth:`Motion.acceleration_bound`, which the tracking law's
sliding-mode gain must exceed).

The shapes shipped (each scalar argument broadcast to the others' size):

* :class:`Hold` (at rest), :class:`ConstantVelocity`;
* :class:`Sine` c + A sin(2 pi t / T + phi), per coordinate;
* :class:`SmoothStep` from one point to another over ``duration`` (a quintic: x, x'
  and x'' continuous);
* :class:`Circle` in 3D (a task-space leader);
* :class:`Spline` through samples (a quintic spline, at rest at both ends);
* :class:`FunctionMotion` any ``f(t) -> (x, x', x'')`` of your own.

Before its start a motion holds its value at t = 0 only where it says so (the
step and the spline hold their end points); the others are defined for every t.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import plural, positive_number, real_array
from .errors import InvalidArgumentError

__all__ = [
    "Motion",
    "Hold",
    "ConstantVelocity",
    "Sine",
    "SmoothStep",
    "Circle",
    "Spline",
    "FunctionMotion",
    "motion_from_dict",
    "MOTION_KINDS",
]

#: The peak of |s''| of the quintic smooth step s(u) = 10 u^3 - 15 u^4 + 6 u^5 on [0, 1],
#: reached at u = (3 -+ sqrt(3)) / 6.
_QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


def _vectors(named: dict[str, Any], unit: str) -> dict[str, np.ndarray]:
    """The named arguments as 1-D arrays of one size d (scalars repeated); one line on a
    mismatch naming both sizes."""
    arrays = {k: real_array(v, k, unit=unit) for k, v in named.items()}
    sizes = {k: a.size for k, a in arrays.items() if a.ndim > 0}
    for k, a in arrays.items():
        if a.ndim > 1:
            raise InvalidArgumentError(
                f"{k} has shape {a.shape}: a motion's arguments are numbers or 1-D arrays",
                value=a.shape,
                valid="a number or a 1-D array of d coordinates",
            )
    if len(set(sizes.values())) > 1:
        listing = ", ".join(f"{k} has {plural(s, 'coordinate')}" for k, s in sizes.items())
        raise InvalidArgumentError(
            f"the motion's arguments differ in size: {listing}",
            value=sizes,
            valid="one size d for every vector argument (numbers are repeated)",
        )
    d = next(iter(sizes.values()), 1)
    return {k: np.broadcast_to(a, (d,)).astype(float) for k, a in arrays.items()}


class Motion(ABC):
    """x(t), x'(t), x''(t) of d coordinates (see the module docstring)."""

    #: Short name used in scenario files and records (``[leader] motion = "sine"``).
    kind: str = "custom"
    #: How many derivatives of x are continuous in t (``math.inf``: all of them).
    continuous_derivatives: float = math.inf

    @property
    @abstractmethod
    def dim(self) -> int:
        """d, the number of coordinates."""

    @abstractmethod
    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, x', x'') at time t [s], each (d,) (new arrays)."""

    def sample(self, times: npt.ArrayLike) -> np.ndarray:
        """x at each time, (N, d)."""
        return np.array([self.at(float(t))[0] for t in np.asarray(times, dtype=float)])

    def acceleration_bound(self) -> np.ndarray | None:
        """sup over t >= 0 of |x''_c(t)| for each coordinate c, (d,), or None when the
        motion cannot say."""
        return None

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The motion as JSON-able settings (``{"kind": ..., ...}``); a user function
        is recorded by name only."""

    def describe(self) -> str:
        """One line for summaries."""
        return f"{self.kind} motion of {plural(self.dim, 'coordinate')}"

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "kind")
        return f"{type(self).__name__}({args})"


class Hold(Motion):
    """At rest at ``position`` (d,) forever."""

    kind = "rest"

    def __init__(self, position: npt.ArrayLike) -> None:
        self.position = _vectors({"position": position}, "")["position"]

    @property
    def dim(self) -> int:
        return int(self.position.size)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zero = np.zeros(self.dim)
        return self.position.copy(), zero, zero.copy()

    def acceleration_bound(self) -> np.ndarray:
        return np.zeros(self.dim)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "position": self.position.tolist()}

    def describe(self) -> str:
        return f"at rest at {_short(self.position)}"


class ConstantVelocity(Motion):
    """x(t) = start + velocity t."""

    kind = "constant_velocity"

    def __init__(self, start: npt.ArrayLike, velocity: npt.ArrayLike) -> None:
        v = _vectors({"start": start, "velocity": velocity}, "")
        self.start, self.velocity = v["start"], v["velocity"]

    @property
    def dim(self) -> int:
        return int(self.start.size)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.start + self.velocity * t, self.velocity.copy(), np.zeros(self.dim)

    def sample(self, times: npt.ArrayLike) -> np.ndarray:
        t = np.asarray(times, dtype=float)[:, None]
        return self.start + self.velocity * t

    def acceleration_bound(self) -> np.ndarray:
        return np.zeros(self.dim)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "start": self.start.tolist(), "velocity": self.velocity.tolist()}

    def describe(self) -> str:
        return f"constant velocity {_short(self.velocity)} from {_short(self.start)}"


class Sine(Motion):
    """x_c(t) = center_c + amplitude_c sin(2 pi t / period + phase_c); ``period`` [s] > 0."""

    kind = "sine"

    def __init__(
        self,
        center: npt.ArrayLike,
        amplitude: npt.ArrayLike,
        period: float,
        phase: npt.ArrayLike = 0.0,
    ) -> None:
        v = _vectors({"center": center, "amplitude": amplitude, "phase": phase}, "")
        self.center, self.amplitude, self.phase = v["center"], v["amplitude"], v["phase"]
        self.period = positive_number(period, "period", unit="s")
        self._w = 2.0 * math.pi / self.period

    @property
    def dim(self) -> int:
        return int(self.center.size)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = self._w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitude
        return self.center + a * s, a * self._w * c, -a * self._w**2 * s

    def sample(self, times: npt.ArrayLike) -> np.ndarray:
        t = np.asarray(times, dtype=float)[:, None]
        return self.center + self.amplitude * np.sin(self._w * t + self.phase)

    def acceleration_bound(self) -> np.ndarray:
        return np.abs(self.amplitude) * self._w**2

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "center": self.center.tolist(),
            "amplitude": self.amplitude.tolist(),
            "period": self.period,
            "phase": self.phase.tolist(),
        }

    def describe(self) -> str:
        return f"sine of amplitude {_short(self.amplitude)}, period {self.period:g} s"


class SmoothStep(Motion):
    """From ``start`` to ``stop`` between t0 and t0 + duration [s] along the quintic
    s(u) = 10 u^3 - 15 u^4 + 6 u^5 (x, x', x'' continuous; x''' jumps at both ends), at
    rest before and after. ``duration`` must be > 0: a jump is not a motion."""

    kind = "smooth_step"
    continuous_derivatives = 2

    def __init__(
        self, start: npt.ArrayLike, stop: npt.ArrayLike, t0: float = 0.0, duration: float = 1.0
    ) -> None:
        v = _vectors({"start": start, "stop": stop}, "")
        self.start, self.stop = v["start"], v["stop"]
        self.t0 = positive_number(t0, "t0", unit="s", allow_zero=True)
        self.duration = positive_number(duration, "duration", unit="s")

    @property
    def dim(self) -> int:
        return int(self.start.size)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        s = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
        ds = 30.0 * u**2 * (1.0 - u) ** 2 / self.duration
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / self.duration**2
        delta = self.stop - self.start
        return self.start + s * delta, ds * delta, dds * delta

    def acceleration_bound(self) -> np.ndarray:
        return np.abs(self.stop - self.start) * _QUINTIC_PEAK_ACCELERATION / self.duration**2

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "start": self.start.tolist(),
            "stop": self.stop.tolist(),
            "t0": self.t0,
            "duration": self.duration,
        }

    def describe(self) -> str:
        return (
            f"smooth step from {_short(self.start)} to {_short(self.stop)} over "
            f"[{self.t0:g}, {self.t0 + self.duration:g}] s"
        )


class Circle(Motion):
    """A point on a circle in 3D [m]: center + radius (cos th u + sin th w), th = 2 pi t /
    period + phase, with (u, w, normal) right-handed (normal (0, 0, 1): u = x, w = y, so the
    point turns counter-clockwise seen from above)."""

    kind = "circle"

    def __init__(
        self,
        center: npt.ArrayLike,
        radius: float,
        period: float,
        normal: npt.ArrayLike = (0.0, 0.0, 1.0),
        phase: float = 0.0,
    ) -> None:
        self.center = real_array(center, "center", shape=(3,), unit="m")
        self.radius = positive_number(radius, "radius", unit="m")
        self.period = positive_number(period, "period", unit="s")
        nrm = real_array(normal, "normal", shape=(3,))
        length = float(np.linalg.norm(nrm))
        if length == 0.0:
            raise InvalidArgumentError(
                "normal = (0, 0, 0) has no direction",
                value=nrm.tolist(),
                valid="a non-zero 3-vector",
            )
        self._normal_given = nrm.copy()
        self.normal = nrm / length
        self.phase = float(real_array(phase, "phase", shape=()))
        # u: the world x axis made orthogonal to the normal (y when x is nearly the normal)
        axis = np.array([1.0, 0.0, 0.0] if abs(self.normal[0]) < 0.9 else [0.0, 1.0, 0.0])
        u = axis - self.normal * float(axis @ self.normal)
        self._u = u / np.linalg.norm(u)
        self._w = np.cross(self.normal, self._u)
        self._omega = 2.0 * math.pi / self.period

    @property
    def dim(self) -> int:
        return 3

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th = self._omega * t + self.phase
        c, s = math.cos(th), math.sin(th)
        r, w = self.radius, self._omega
        x = self.center + r * (c * self._u + s * self._w)
        dx = r * w * (-s * self._u + c * self._w)
        ddx = -r * w * w * (c * self._u + s * self._w)
        return x, dx, ddx

    def sample(self, times: npt.ArrayLike) -> np.ndarray:
        th = self._omega * np.asarray(times, dtype=float)[:, None] + self.phase
        return self.center + self.radius * (np.cos(th) * self._u + np.sin(th) * self._w)

    def acceleration_bound(self) -> np.ndarray:
        # |x''_c| = r w^2 |cos th u_c + sin th w_c| <= r w^2 sqrt(u_c^2 + w_c^2)
        return self.radius * self._omega**2 * np.hypot(self._u, self._w)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "center": self.center.tolist(),
            "radius": self.radius,
            "period": self.period,
            "normal": self._normal_given.tolist(),
            "phase": self.phase,
        }

    def describe(self) -> str:
        return (
            f"circle of radius {self.radius:g} m about {_short(self.center)} m, period "
            f"{self.period:g} s"
        )


class Spline(Motion):
    """Through ``positions`` (N, d) at ``times`` (N,) [s] (N >= 2, increasing): the quintic
    spline with zero velocity and acceleration at the first and last sample, holding
    the end points outside [times[0], times[-1]] (x, x', x'' continuous everywhere)."""

    kind = "samples"
    continuous_derivatives = 2

    def __init__(self, times: npt.ArrayLike, positions: npt.ArrayLike) -> None:
        from scipy.interpolate import make_interp_spline

        t = real_array(times, "times", shape=(None,), unit="s")
        if t.size < 2:
            raise InvalidArgumentError(
                f"a spline needs at least 2 samples, got {t.size}", value=t.size, valid=">= 2"
            )
        steps = np.flatnonzero(np.diff(t) <= 0)
        if steps.size:
            k = int(steps[0])
            raise InvalidArgumentError(
                f"times are not increasing: times[{k}] = {t[k]:g} s, times[{k + 1}] = "
                f"{t[k + 1]:g} s",
                value=(float(t[k]), float(t[k + 1])),
                valid="strictly increasing times [s]",
            )
        x = real_array(positions, "positions")
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[0] != t.size:
            raise InvalidArgumentError(
                f"positions has shape {x.shape}; expected (N, d) with N = {t.size} (one row "
                "per sample time)",
                value=x.shape,
                valid=(t.size, "d"),
            )
        self.times, self.positions = t.copy(), x.copy()
        rest = [(1, np.zeros(x.shape[1])), (2, np.zeros(x.shape[1]))]
        self._spline = make_interp_spline(t, x, k=5, bc_type=(rest, rest))
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._bound: np.ndarray | None = None

    @property
    def dim(self) -> int:
        return int(self.positions.shape[1])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t <= self.times[0] or t >= self.times[-1]:
            end = self.positions[0] if t <= self.times[0] else self.positions[-1]
            return end.copy(), np.zeros(self.dim), np.zeros(self.dim)
        return (
            np.asarray(self._spline(t), dtype=float),
            np.asarray(self._d1(t), dtype=float),
            np.asarray(self._d2(t), dtype=float),
        )

    def acceleration_bound(self) -> np.ndarray:
        """Exact: |x''| peaks at a knot or where x''' = 0 inside a piece (a quadratic)."""
        if self._bound is None:
            from scipy.interpolate import BSpline, PPoly

            d3 = self._spline.derivative(3)
            candidates = [self.times]
            for c in range(self.dim):
                piece = PPoly.from_spline(BSpline(d3.t, d3.c[:, c], d3.k))
                roots = piece.roots(extrapolate=False)
                candidates.append(roots[np.isfinite(roots)])
            t = np.concatenate(candidates)
            t = t[(t >= self.times[0]) & (t <= self.times[-1])]
            self._bound = np.abs(np.asarray(self._d2(t))).max(axis=0).reshape(self.dim)
        return self._bound.copy()

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "times": self.times.tolist(),
            "positions": self.positions.tolist(),
        }

    def describe(self) -> str:
        return (
            f"spline through {plural(self.times.size, 'sample')} over "
            f"[{self.times[0]:g}, {self.times[-1]:g}] s"
        )


class FunctionMotion(Motion):
    """Your own motion: ``f(t) -> (x, x', x'')``, three arrays (d,).

    ``continuous_derivatives`` says how many derivatives of x are continuous (the
    laws check it: the paper's law sends x' and needs x'' for its delay history, so 2);
    ``acceleration_bound`` (d,) (or one number) bounds |x''| for the laws that need it.
    Every value ``f`` returns is checked (shape, finite).
    """

    def __init__(
        self,
        f: Callable[[float], Sequence[npt.ArrayLike]],
        dim: int,
        *,
        continuous_derivatives: float = 2,
        acceleration_bound: npt.ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        if not callable(f):
            raise InvalidArgumentError(
                f"f = {f!r} is not callable", value=f, valid="a function t -> (x, x', x'')"
            )
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise InvalidArgumentError(f"dim = {dim!r}", value=dim, valid="an integer >= 1")
        smooth = float(continuous_derivatives)
        if not (smooth >= 0 and (smooth == math.inf or smooth == int(smooth))):
            raise InvalidArgumentError(
                f"continuous_derivatives = {continuous_derivatives!r}",
                value=continuous_derivatives,
                valid="an integer >= 0, or math.inf",
            )
        self.f = f
        self._dim = int(dim)
        self.continuous_derivatives = smooth
        self._bound = (
            None
            if acceleration_bound is None
            else real_array(
                acceleration_bound, "acceleration_bound", broadcast_scalar=True, shape=(self._dim,)
            ).copy()
        )
        self.kind = "function"
        self.name = name or getattr(f, "__name__", "f")

    @property
    def dim(self) -> int:
        return self._dim

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        got = self.f(t)
        if not (isinstance(got, (tuple, list)) and len(got) == 3):
            raise InvalidArgumentError(
                f"{self.name}(t={t:.6g}) returned {type(got).__name__}; expected (x, x', x'')",
                value=type(got).__name__,
                valid="a tuple of three arrays (d,)",
            )
        names = ("x", "x'", "x''")
        out = tuple(
            real_array(a, f"{self.name}(t={t:.6g}) {nm}", shape=(self._dim,)).copy()
            for a, nm in zip(got, names)
        )
        return out[0], out[1], out[2]

    def acceleration_bound(self) -> np.ndarray | None:
        return None if self._bound is None else self._bound.copy()

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "dim": self._dim,
            "continuous_derivatives": self.continuous_derivatives,
        }

    def describe(self) -> str:
        return f"function {self.name} of {plural(self._dim, 'coordinate')}"


#: ``kind`` -> the class (the motions that can be written in a scenario file).
MOTION_KINDS: dict[str, type[Motion]] = {
    "rest": Hold,
    "constant_velocity": ConstantVelocity,
    "sine": Sine,
    "smooth_step": SmoothStep,
    "circle": Circle,
    "samples": Spline,
}


def motion_from_dict(d: dict[str, Any]) -> Motion:
    """Rebuild a motion from its :meth:`Motion.to_dict` (not a :class:`FunctionMotion`)."""
    kind = d.get("kind") if isinstance(d, dict) else None
    cls = MOTION_KINDS.get(str(kind))
    if cls is None:
        raise InvalidArgumentError(
            f"unknown motion kind {kind!r}", value=kind, valid=sorted(MOTION_KINDS)
        )
    return cls(**{k: v for k, v in d.items() if k != "kind"})


def _short(x: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in x) + "]"
