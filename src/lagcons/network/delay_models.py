"""Communication delays that vary in time, T_ij(t), and the run's delays edge by edge.

Robot i receives y_j(t - T_ij(t)) (continuous communication) or the message robot j
sent at s arrives at s + T_ij(s) (sampled communication, :mod:`lagcons.network.communication`).
A model gives T(t) [s] for a vector of times, an ``upper`` bound (the history keeps
what it needs) and a ``rate`` bound on |T'(t)|:

* :class:`ConstantDelay` (T): the paper's (Theorems 2, 3);
* :class:`SinusoidalDelay` (mean, amplitude, period, phase): mean + amplitude sin(2 pi t /
  period + phase);
* :class:`RandomDelay` (mean, amplitude, correlation_time, seed): mean + amplitude u(t), u a
  smooth random path in [-1, 1] (knots drawn uniformly every correlation time, joined by
  cubic smoothstep: C^1, bounded, |u'| <= 1.5 * 2 / correlation_time), seeded and
  reproducible; each edge draws its own path (the seed and the edge fix it);
* :class:`FunctionDelay` (f, upper, rate): any user function of time, with its declared
  bounds (checked on the values the run asks for).

With a rate below 1 the arrival time t - T(t) ... (for received signals: t - T(t)) is
increasing, so messages keep their order; a model whose rate bound is >= 1 is refused
unless ``out_of_order=True`` says that reordering is intended. :func:`edge_delays`
turns what a user gives (``None``, a number, an (n, n) matrix, a model, or a dict of
edge -> number or model) into :class:`EdgeDelays`, one model per edge of the topology.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import is_integer, plural, real_array
from ..errors import DelayError

__all__ = [
    "DelayModel",
    "ConstantDelay",
    "SinusoidalDelay",
    "RandomDelay",
    "FunctionDelay",
    "EdgeDelays",
    "edge_delays",
    "delay_model_from_dict",
    "DelayTable",
]


def _number(
    value: Any, name: str, *, minimum: float | None = None, positive: bool = False
) -> float:
    arr = real_array(value, name, shape=(), error=DelayError, unit="s")
    x = float(arr)
    if positive and not x > 0:
        raise DelayError(f"{name} = {x:g} must be > 0", value=x, valid=f"{name} > 0")
    if minimum is not None and x < minimum:
        raise DelayError(f"{name} = {x:g} must be >= {minimum:g}", value=x, valid=f">= {minimum:g}")
    return x


class DelayModel:
    """A delay T(t) [s]: :meth:`__call__` on a vector of times, :attr:`upper` (max T),
    :attr:`rate` (max |T'|), :attr:`lower` (min T) and :attr:`kind`."""

    kind = "model"
    upper: float
    lower: float
    rate: float
    out_of_order: bool = False

    def __call__(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def at(self, t: float) -> float:
        """T(t) at one time [s]."""
        return float(self(np.array([float(t)]))[0])

    @property
    def constant(self) -> bool:
        """Whether T does not change in time."""
        return self.rate == 0.0

    def for_edge(self, i: int, j: int) -> DelayModel:
        """The model of edge (i, j) (a random model draws its own path per edge)."""
        return self

    def _check_rate(self) -> None:
        if self.rate >= 1.0 and not self.out_of_order:
            raise DelayError(
                f"{self.describe()}: its rate |T'| can reach {self.rate:.3g} >= 1, so a later "
                "message can arrive before an earlier one; pass out_of_order=True if that is "
                "intended, or slow the delay down",
                value=self.rate,
                valid="|T'| < 1 (or out_of_order=True)",
            )

    def describe(self) -> str:
        """One line for summaries and the playback overlay."""
        return self.kind

    def to_dict(self) -> dict[str, Any]:
        """JSON-able settings (a run's record)."""
        return {"kind": self.kind}


class ConstantDelay(DelayModel):
    """T(t) = T >= 0 [s]."""

    kind = "constant"

    def __init__(self, T: float) -> None:
        self.T = _number(T, "T", minimum=0.0)
        self.upper = self.lower = self.T
        self.rate = 0.0

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), self.T)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ConstantDelay) and other.T == self.T

    def __hash__(self) -> int:
        return hash(("constant", self.T))

    def describe(self) -> str:
        return f"{self.T:g} s"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "T": self.T}


class SinusoidalDelay(DelayModel):
    """T(t) = mean + amplitude sin(2 pi t / period + phase) [s]; needs mean >= amplitude."""

    kind = "sinusoidal"

    def __init__(
        self,
        mean: float,
        amplitude: float,
        period: float,
        phase: float = 0.0,
        *,
        out_of_order: bool = False,
    ) -> None:
        self.mean = _number(mean, "mean", minimum=0.0)
        self.amplitude = _number(amplitude, "amplitude", minimum=0.0)
        self.period = _number(period, "period", positive=True)
        self.phase = float(real_array(phase, "phase", shape=(), error=DelayError))
        self.out_of_order = bool(out_of_order)
        if self.amplitude > self.mean:
            raise DelayError(
                f"sinusoidal delay: amplitude {self.amplitude:g} s > mean {self.mean:g} s makes "
                f"the delay negative (down to {self.mean - self.amplitude:g} s)",
                value=self.amplitude,
                valid=f"amplitude <= mean = {self.mean:g} s",
            )
        self.upper = self.mean + self.amplitude
        self.lower = self.mean - self.amplitude
        self.rate = 2.0 * math.pi * self.amplitude / self.period
        self._check_rate()

    def __call__(self, t: np.ndarray) -> np.ndarray:
        w = 2.0 * math.pi / self.period  # as DelayTable and the kernel evaluate it
        return self.mean + self.amplitude * np.sin(w * np.asarray(t) + self.phase)

    def describe(self) -> str:
        return (
            f"{self.mean:g} + {self.amplitude:g} sin(2 pi t / {self.period:g} s"
            + (f" + {self.phase:g})" if self.phase else ")")
            + " s"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "mean": self.mean,
            "amplitude": self.amplitude,
            "period": self.period,
            "phase": self.phase,
            "out_of_order": self.out_of_order,
        }


class RandomDelay(DelayModel):
    """T(t) = mean + amplitude u(t), u a smooth random path in [-1, 1] (module docstring).

    Knots u_k ~ U[-1, 1] at t = k correlation_time, joined by u = u_k + (u_{k+1} - u_k)
    (3 s^2 - 2 s^3): C^1, within [-1, 1], |u'| <= 3 / correlation_time. The path of edge
    (i, j) comes from the seed and the edge (:meth:`for_edge`), so every edge has its
    own and a seed reproduces all of them. Needs mean >= amplitude.
    """

    kind = "random"

    def __init__(
        self,
        mean: float,
        amplitude: float,
        correlation_time: float,
        seed: int = 0,
        *,
        out_of_order: bool = False,
        edge: tuple[int, int] | None = None,
    ) -> None:
        self.mean = _number(mean, "mean", minimum=0.0)
        self.amplitude = _number(amplitude, "amplitude", minimum=0.0)
        self.correlation_time = _number(correlation_time, "correlation_time", positive=True)
        if not is_integer(seed, 0):
            raise DelayError(f"seed = {seed!r} is not an integer >= 0", value=seed, valid=">= 0")
        self.seed = int(seed)
        self.out_of_order = bool(out_of_order)
        self.edge = edge
        if self.amplitude > self.mean:
            raise DelayError(
                f"random delay: amplitude {self.amplitude:g} s > mean {self.mean:g} s makes the "
                f"delay negative (down to {self.mean - self.amplitude:g} s)",
                value=self.amplitude,
                valid=f"amplitude <= mean = {self.mean:g} s",
            )
        self.upper = self.mean + self.amplitude
        self.lower = self.mean - self.amplitude
        self.rate = 3.0 * self.amplitude / self.correlation_time
        self._check_rate()
        self._knots = np.zeros(0)

    def for_edge(self, i: int, j: int) -> RandomDelay:
        return RandomDelay(
            self.mean,
            self.amplitude,
            self.correlation_time,
            self.seed,
            out_of_order=self.out_of_order,
            edge=(int(i), int(j)),
        )

    def knots(self, count: int) -> np.ndarray:
        """The first ``count`` knots u_k (drawn in blocks, the same whatever count is asked)."""
        if self._knots.size < count:
            edge = self.edge if self.edge is not None else (-1, -1)
            blocks = -(-count // 1024)
            rng = np.random.default_rng([self.seed, edge[0] + 1, edge[1] + 1])
            self._knots = rng.uniform(-1.0, 1.0, 1024 * blocks)
        return self._knots[:count]

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        x = np.maximum(t, 0.0) / self.correlation_time
        k = np.floor(x).astype(np.int64)
        s = x - k
        u = self.knots(int(k.max(initial=0)) + 2)
        u0, u1 = u[k], u[k + 1]
        return self.mean + self.amplitude * (u0 + (u1 - u0) * (s * s * (3.0 - 2.0 * s)))

    def describe(self) -> str:
        return (
            f"{self.mean:g} +- {self.amplitude:g} s random (correlation "
            f"{self.correlation_time:g} s, seed {self.seed})"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "mean": self.mean,
            "amplitude": self.amplitude,
            "correlation_time": self.correlation_time,
            "seed": self.seed,
            "out_of_order": self.out_of_order,
        }


class FunctionDelay(DelayModel):
    """A user's T(t) [s] with declared bounds: ``f`` maps a vector of times to delays,
    ``upper`` >= every value, ``rate`` >= every |T'| (checked on the values used: a
    negative value or one above ``upper`` is an error naming the edge and the time)."""

    kind = "function"

    def __init__(
        self,
        f: Callable[[np.ndarray], Any],
        upper: float,
        rate: float,
        *,
        lower: float = 0.0,
        out_of_order: bool = False,
        name: str = "",
    ) -> None:
        if not callable(f):
            raise DelayError(
                f"f = {f!r} is not callable", value=f, valid="a function of time t [s] -> T [s]"
            )
        self.f = f
        self.upper = _number(upper, "upper", minimum=0.0)
        self.rate = _number(rate, "rate", minimum=0.0)
        self.lower = _number(lower, "lower", minimum=0.0)
        self.out_of_order = bool(out_of_order)
        self.name = name or getattr(f, "__name__", "f")
        self.edge: tuple[int, int] | None = None
        self._check_rate()

    def for_edge(self, i: int, j: int) -> FunctionDelay:
        out = FunctionDelay(
            self.f,
            self.upper,
            self.rate,
            lower=self.lower,
            out_of_order=self.out_of_order,
            name=self.name,
        )
        out.edge = (int(i), int(j))
        return out

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        where = "" if self.edge is None else f" on edge {self.edge}"
        got = real_array(
            self.f(t),
            f"delay function {self.name}(t)",
            shape=t.shape,
            error=DelayError,
            hint=": one delay per time [s]",
        )
        bad = np.flatnonzero(~((got >= 0.0) & (got <= self.upper * (1 + 1e-12))))
        if bad.size:
            b = int(bad[0])
            raise DelayError(
                f"delay function {self.name}{where} gives T({t.flat[b]:.6g} s) = "
                f"{got.flat[b]:.6g} s, outside [0, upper = {self.upper:g} s]",
                value=float(got.flat[b]),
                valid=f"0 <= T <= {self.upper:g} s",
            )
        return got

    def describe(self) -> str:
        return f"{self.name}(t) <= {self.upper:g} s"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "name": self.name, "upper": self.upper, "rate": self.rate}


_KINDS = {"constant": ConstantDelay, "sinusoidal": SinusoidalDelay, "random": RandomDelay}


def delay_model_from_dict(doc: Mapping[str, Any]) -> DelayModel:
    """A model from its settings (a scenario file's ``{ kind = "sinusoidal", mean = ... }``)."""
    doc = dict(doc)
    kind = doc.pop("kind", None)
    cls = _KINDS.get(kind)  # type: ignore[arg-type]
    if cls is None:
        raise DelayError(
            f"delay kind = {kind!r} is not one of {', '.join(map(repr, _KINDS))}",
            value=kind,
            valid=list(_KINDS),
        )
    params = inspect.signature(cls).parameters
    takes = [p for p in params if p != "edge"]
    unknown = sorted(set(doc) - set(takes))
    missing = [
        p for p, v in params.items() if v.default is inspect.Parameter.empty and p not in doc
    ]
    if unknown or missing:
        what = f"does not take {', '.join(unknown)}" if unknown else f"needs {', '.join(missing)}"
        raise DelayError(
            f"a {kind} delay {what} (its settings: {', '.join(takes)}); see lagcons.{cls.__name__}",
            value=unknown or sorted(doc),
            valid=takes,
        )
    return cls(**doc)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class EdgeDelays:
    """A run's delays: ``models[edge]`` for every edge (i, j) of the topology's union
    (absent: no delay)."""

    n: int
    models: Mapping[tuple[int, int], DelayModel]

    @property
    def max_delay(self) -> float:
        """The largest delay any edge can have [s] (what the history must keep)."""
        return max((m.upper for m in self.models.values()), default=0.0)

    @property
    def min_positive(self) -> float | None:
        """The smallest positive lower bound of a delay [s] (None: none positive)."""
        lows = [m.lower for m in self.models.values() if m.upper > 0]
        return min(lows) if lows else None

    @property
    def constant(self) -> bool:
        """Whether every edge's delay is constant."""
        return all(m.constant for m in self.models.values())

    def matrix(self) -> np.ndarray:
        """(n, n) T_ij of constant delays (the upper bounds otherwise)."""
        out = np.zeros((self.n, self.n))
        for (i, j), m in self.models.items():
            out[i, j] = m.upper
        out.setflags(write=False)
        return out

    def describe(self) -> str:
        """One line: the delay model(s)."""
        counts: dict[str, int] = {}
        for m in self.models.values():
            if m.upper > 0:
                counts[m.describe()] = counts.get(m.describe(), 0) + 1
        if not counts:
            return "none"
        if len(counts) == 1:
            return next(iter(counts))
        ranked = sorted(counts.items(), key=lambda kv: -kv[1])
        return "; ".join(f"{text} ({plural(k, 'edge')})" for text, k in ranked)

    def to_json(self) -> Any:
        """The constant matrix when every delay is constant (as earlier versions recorded),
        else {"i,j": model settings}."""
        if self.constant:
            return self.matrix().tolist()
        return {f"{i},{j}": m.to_dict() for (i, j), m in sorted(self.models.items())}


def edge_delays(delays: Any, topology_or_n: Any) -> EdgeDelays | None:
    """``delays`` as :class:`EdgeDelays` on the edges of the topology (None: no delays).

    Accepted: None; a number T >= 0 or a :class:`DelayModel` (every edge); an (n, n)
    matrix of numbers (T_ij; entries off the edges are ignored); a dict {(i, j): number or
    model} (edges not listed: no delay). Errors name the edge and the value.
    """
    from .delays import _edge_pattern, validate_delays

    if delays is None:
        return None
    n, pattern = _edge_pattern(topology_or_n)
    edges = [(int(i), int(j)) for i, j in zip(*np.nonzero(pattern))]
    if isinstance(delays, DelayModel):
        return EdgeDelays(n, {e: delays.for_edge(*e) for e in edges})
    if isinstance(delays, Mapping):
        models: dict[tuple[int, int], DelayModel] = {}
        for key, value in delays.items():
            if not (
                isinstance(key, tuple) and len(key) == 2 and all(is_integer(k, 0) for k in key)
            ):
                raise DelayError(
                    f"delays key {key!r} is not an edge (i, j)", value=key, valid="(i, j) tuples"
                )
            i, j = int(key[0]), int(key[1])
            if not (i < n and j < n and pattern[i, j]):
                raise DelayError(
                    f"delays name edge ({i}, {j}), which no graph of the topology has (robot {i} "
                    f"never receives from {j})",
                    value=(i, j),
                    valid="edges of the topology",
                )
            models[(i, j)] = (
                value.for_edge(i, j) if isinstance(value, DelayModel) else ConstantDelay(value)
            )
        return EdgeDelays(n, models)
    matrix = validate_delays(delays, topology_or_n)
    return EdgeDelays(n, {e: ConstantDelay(float(matrix[e])) for e in edges})


class DelayTable:
    """Every edge's delay T_e(t) at once, for a list of edge models: constants and
    sinusoids as vectors, random paths as a matrix of knots (enough for ``t_final``),
    user functions called once per distinct function and time (:meth:`at`)."""

    def __init__(self, models: list[DelayModel], t_final: float) -> None:
        self.models = list(models)
        E = len(self.models)
        self.constant = np.zeros(E)
        kinds = [type(m) for m in self.models]
        self._const = np.array([k is ConstantDelay for k in kinds], dtype=bool)
        self.constant[self._const] = [m.upper for m in self.models if type(m) is ConstantDelay]
        sin = [e for e, m in enumerate(self.models) if isinstance(m, SinusoidalDelay)]
        self._sin = np.array(sin, dtype=np.intp)
        self._sin_mean = np.array([self.models[e].mean for e in sin])  # type: ignore[attr-defined]
        self._sin_amp = np.array([self.models[e].amplitude for e in sin])  # type: ignore[attr-defined]
        self._sin_w = np.array([2 * math.pi / self.models[e].period for e in sin])  # type: ignore[attr-defined]
        self._sin_phase = np.array([self.models[e].phase for e in sin])  # type: ignore[attr-defined]
        rnd = [e for e, m in enumerate(self.models) if isinstance(m, RandomDelay)]
        self._rnd = np.array(rnd, dtype=np.intp)
        if rnd:
            ms = [self.models[e] for e in rnd]
            self._rnd_tc = np.array([m.correlation_time for m in ms])  # type: ignore[attr-defined]
            count = int(max(t_final / m.correlation_time for m in ms)) + 3  # type: ignore[attr-defined]
            self._rnd_knots = np.stack([m.knots(count) for m in ms])  # type: ignore[attr-defined]
            self._rnd_mean = np.array([m.mean for m in ms])  # type: ignore[attr-defined]
            self._rnd_amp = np.array([m.amplitude for m in ms])  # type: ignore[attr-defined]
            self._rnd_rows = np.arange(len(rnd))
        fun: dict[int, list[int]] = {}
        for e, m in enumerate(self.models):
            if isinstance(m, FunctionDelay):
                fun.setdefault(id(m.f), []).append(e)
        self._fun = [(self.models[es[0]], np.array(es, dtype=np.intp)) for es in fun.values()]
        self.values = self.constant.copy()

    def at(self, t: float) -> np.ndarray:
        """T_e(t) [s] for every edge, (E,) (an internal buffer, overwritten next call)."""
        out = self.values
        if self._sin.size:
            out[self._sin] = self._sin_mean + self._sin_amp * np.sin(
                self._sin_w * t + self._sin_phase
            )
        if self._rnd.size:
            x = max(t, 0.0) / self._rnd_tc
            k = np.floor(x).astype(np.intp)
            s = x - k
            u0 = self._rnd_knots[self._rnd_rows, k]
            u1 = self._rnd_knots[self._rnd_rows, k + 1]
            out[self._rnd] = self._rnd_mean + self._rnd_amp * (
                u0 + (u1 - u0) * (s * s * (3.0 - 2.0 * s))
            )
        for model, edges in self._fun:  # one call per distinct function and time
            out[edges] = model(np.array([t]))[0]
        return out

    def spec(self) -> dict[str, Any]:
        """The tables the compiled kernel evaluates (user functions stay Python hooks)."""
        spec: dict[str, Any] = {"constant": self.constant.tolist(), "const": self._const.tolist()}
        spec["sin"] = self._sin.tolist()
        spec["sin_mean"], spec["sin_amp"] = self._sin_mean.tolist(), self._sin_amp.tolist()
        spec["sin_w"], spec["sin_phase"] = self._sin_w.tolist(), self._sin_phase.tolist()
        spec["rnd"] = self._rnd.tolist()
        if self._rnd.size:
            spec["rnd_tc"] = self._rnd_tc.tolist()
            spec["rnd_mean"], spec["rnd_amp"] = self._rnd_mean.tolist(), self._rnd_amp.tolist()
            spec["rnd_knots"] = self._rnd_knots
        spec["fun"] = [int(e) for _, es in self._fun for e in es]
        return spec
