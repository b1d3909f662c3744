"""Sampled and lossy communication: robots transmit at a rate, messages arrive late or not.

With ``Communication`` given to :func:`lagcons.simulate`, robot j no longer sends y_j
continuously: at its transmission instants s (a period, an offset and an optional jitter,
per robot: :class:`Transmission`) it sends a message carrying y_j(s) on every edge (i, j)
of the graph active at s; the message arrives at s + T_ij(s) (the edge's delay, constant
or time-varying, evaluated at the send time), unless the channel loses it
(:class:`BernoulliLoss`, or the bursty two-state :class:`GilbertElliott`, per edge,
seeded). Robot i holds the latest message it received from j (zero-order hold; a message
sent before the one held is ignored) and uses it in place of y_j:

    e_i = sum_j w_ij(t) [y_i(t) - y_j(s_ij(t))],   s_ij(t) the send time of the message held.

Before the first message from j arrives, robot i holds y_j(0) (or the initial history's
value at t = 0). The integrator steps exactly to every send and arrival instant (as to
switches), so RK4 keeps its order between events; an instant on a step boundary (a period
that is a multiple of dt, zero offsets and delays) costs no extra step.

:meth:`Communication.plan` draws every message of a run in advance (reproducible from the
seeds): :class:`MessagePlan` holds, per message, its edge, send and arrival times and
whether it is lost; the run records, per edge, how many were sent and lost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import is_integer, plural, real_array
from ..errors import DelayError

if TYPE_CHECKING:  # pragma: no cover
    from .delay_models import EdgeDelays

__all__ = [
    "Transmission",
    "BernoulliLoss",
    "GilbertElliott",
    "Communication",
    "MessagePlan",
    "MAX_MESSAGES",
]

#: simulate refuses a run whose plan has more messages than this (each is two events).
MAX_MESSAGES = 20_000_000


def _positive(value: Any, name: str, unit: str = "s") -> float:
    x = float(real_array(value, name, shape=(), error=DelayError, unit=unit))
    if not x > 0:
        raise DelayError(f"{name} = {x:g} {unit} must be > 0", value=x, valid=f"{name} > 0")
    return x


def _probability(value: Any, name: str) -> float:
    x = float(real_array(value, name, shape=(), error=DelayError))
    if not 0.0 <= x <= 1.0:
        raise DelayError(f"{name} = {x:g} is not a probability", value=x, valid="0 <= p <= 1")
    return x


def _seed(value: Any) -> int:
    if not is_integer(value, 0):
        raise DelayError(f"seed = {value!r} is not an integer >= 0", value=value, valid=">= 0")
    return int(value)


@dataclass(frozen=True)
class Transmission:
    """A robot's transmission instants: s_k = offset + k period + jitter u_k [s], k >= 0,
    u_k ~ U[0, 1) drawn per robot from ``seed``; 0 <= jitter < period keeps them in order."""

    period: float
    offset: float = 0.0
    jitter: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "period", _positive(self.period, "period"))
        offset = float(real_array(self.offset, "offset", shape=(), error=DelayError, unit="s"))
        jitter = float(real_array(self.jitter, "jitter", shape=(), error=DelayError, unit="s"))
        if offset < 0:
            raise DelayError(f"offset = {offset:g} s is negative", value=offset, valid=">= 0")
        if not 0.0 <= jitter < self.period:
            raise DelayError(
                f"jitter = {jitter:g} s must be >= 0 and below the period {self.period:g} s "
                "(the instants would change order)",
                value=jitter,
                valid=f"0 <= jitter < {self.period:g} s",
            )
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "jitter", jitter)
        object.__setattr__(self, "seed", _seed(self.seed))

    def instants(self, robot: int, t_final: float) -> np.ndarray:
        """The send instants of ``robot`` in [0, t_final) [s], increasing."""
        count = max(int(np.ceil((t_final - self.offset) / self.period)) + 1, 0)
        s = self.offset + self.period * np.arange(count)
        if self.jitter:
            s = s + self.jitter * np.random.default_rng([self.seed, robot]).random(count)
        return s[s < t_final]

    def to_dict(self) -> dict[str, Any]:
        return {
            "period": self.period,
            "offset": self.offset,
            "jitter": self.jitter,
            "seed": self.seed,
        }


class _Loss:
    kind = "loss"

    def lost(self, edge: tuple[int, int], count: int) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


@dataclass(frozen=True)
class BernoulliLoss(_Loss):
    """Each message lost with probability p, independently (per edge, seeded)."""

    p: float
    seed: int = 0
    kind = "bernoulli"

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", _probability(self.p, "p"))
        object.__setattr__(self, "seed", _seed(self.seed))

    def lost(self, edge: tuple[int, int], count: int) -> np.ndarray:
        """Whether each of the edge's ``count`` messages is lost (in send order)."""
        rng = np.random.default_rng([self.seed, edge[0], edge[1], 1])
        return rng.random(count) < self.p

    def describe(self) -> str:
        return f"Bernoulli loss p = {self.p:g}"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "p": self.p, "seed": self.seed}


@dataclass(frozen=True)
class GilbertElliott(_Loss):
    """A two-state bursty channel: per message the state moves good -> bad with probability
    ``p_good_bad`` and bad -> good with ``p_bad_good``; a message is lost with probability
    ``loss_good`` or ``loss_bad`` in the state it meets (per edge, seeded; it starts good).
    The long-run loss rate is (p_bg loss_good + p_gb loss_bad) / (p_gb + p_bg)."""

    p_good_bad: float
    p_bad_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0
    seed: int = 0
    kind = "gilbert_elliott"

    def __post_init__(self) -> None:
        for name in ("p_good_bad", "p_bad_good", "loss_good", "loss_bad"):
            object.__setattr__(self, name, _probability(getattr(self, name), name))
        object.__setattr__(self, "seed", _seed(self.seed))

    @property
    def loss_rate(self) -> float:
        """The long-run fraction of messages lost."""
        a, b = self.p_good_bad, self.p_bad_good
        if a + b == 0:
            return self.loss_good
        return (b * self.loss_good + a * self.loss_bad) / (a + b)

    def lost(self, edge: tuple[int, int], count: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, edge[0], edge[1], 2])
        switch, drop = rng.random(count), rng.random(count)
        out = np.empty(count, dtype=bool)
        bad = False
        for k in range(count):  # a Markov chain: sequential by nature (messages are few)
            bad = (switch[k] >= self.p_bad_good) if bad else (switch[k] < self.p_good_bad)
            out[k] = drop[k] < (self.loss_bad if bad else self.loss_good)
        return out

    def describe(self) -> str:
        return (
            f"Gilbert-Elliott loss (good->bad {self.p_good_bad:g}, bad->good {self.p_bad_good:g}, "
            f"loss {self.loss_good:g} / {self.loss_bad:g}; long run {self.loss_rate:.3g})"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "p_good_bad": self.p_good_bad,
            "p_bad_good": self.p_bad_good,
            "loss_good": self.loss_good,
            "loss_bad": self.loss_bad,
            "seed": self.seed,
        }


Loss = BernoulliLoss | GilbertElliott


@dataclass(frozen=True)
class MessagePlan:
    """Every message of a run, sorted by send time: ``edge`` (index into :attr:`edges`),
    ``source`` (the sender j), ``send`` and ``arrive`` [s], ``lost``; and per edge of the
    union graph the counts ``sent`` and ``lost_count``."""

    edges: np.ndarray  # (E, 2) int64: (i, j), robot i receives from j
    edge: np.ndarray
    source: np.ndarray
    send: np.ndarray
    arrive: np.ndarray
    lost: np.ndarray
    sent_count: np.ndarray = field(repr=False)
    lost_count: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.send.shape[0])


@dataclass(frozen=True)
class Communication:
    """Sampled (and possibly lossy) communication (module docstring).

    ``transmission``: one :class:`Transmission` for every robot, or one per robot;
    ``loss``: None (no loss), one model for every edge, or ``{(i, j): model}``.
    """

    transmission: Transmission | Sequence[Transmission]
    loss: Loss | Mapping[tuple[int, int], Loss] | None = None

    def for_robot(self, j: int, n: int) -> Transmission:
        """Robot j's transmission (one given for all, or its own)."""
        tx = self.transmission
        if isinstance(tx, Transmission):
            return tx
        if len(tx) != n:
            raise DelayError(
                f"transmission lists {plural(len(tx), 'robot')} for a fleet of "
                f"{plural(n, 'robot')}",
                value=len(tx),
                valid=f"one Transmission, or {n}",
            )
        if not isinstance(tx[j], Transmission):
            raise DelayError(
                f"transmission[{j}] is a {type(tx[j]).__name__}, not a Transmission",
                value=type(tx[j]).__name__,
                valid="lagcons.Transmission",
            )
        return tx[j]

    def loss_of(self, edge: tuple[int, int]) -> Loss | None:
        """The loss model of one edge (None: lossless)."""
        if self.loss is None or isinstance(self.loss, (BernoulliLoss, GilbertElliott)):
            return self.loss
        return self.loss.get(edge)

    def min_period(self, n: int) -> float:
        """The shortest transmission period of the fleet [s]."""
        return min(self.for_robot(j, n).period for j in range(n))

    def check(self, topology: Any, dt: float) -> None:
        """Refuse what cannot run: a period below dt, a loss on a non-edge, bad types."""
        n = topology.n
        for j in range(n):
            tx = self.for_robot(j, n)
            if tx.period < dt * (1 - 1e-9):
                raise DelayError(
                    f"robot {j} transmits every {tx.period:g} s, less than the step dt = {dt:g} s:"
                    f" choose a period >= dt (or dt <= {tx.period:g} s)",
                    value=tx.period,
                    valid=f"period >= dt = {dt:g} s",
                )
        if isinstance(self.loss, Mapping):
            union = topology.union_graph.adjacency > 0
            for key, model in self.loss.items():
                if not (isinstance(key, tuple) and len(key) == 2) or not union[key]:
                    raise DelayError(
                        f"loss names edge {key!r}, which no graph of the topology has",
                        value=key,
                        valid="(i, j) edges of the topology",
                    )
                if not isinstance(model, (BernoulliLoss, GilbertElliott)):
                    raise DelayError(
                        f"loss of edge {key} is a {type(model).__name__}",
                        value=type(model).__name__,
                        valid="BernoulliLoss or GilbertElliott",
                    )
        elif self.loss is not None and not isinstance(self.loss, (BernoulliLoss, GilbertElliott)):
            raise DelayError(
                f"loss is a {type(self.loss).__name__}",
                value=type(self.loss).__name__,
                valid="None, BernoulliLoss, GilbertElliott, or {(i, j): model}",
            )

    def count_bound(self, topology: Any, t_final: float) -> int:
        """An upper bound of the messages of a run (before drawing them)."""
        n = topology.n
        union = topology.union_graph.adjacency > 0
        out_degree = union.sum(axis=0)  # receivers of each sender
        return int(
            sum(out_degree[j] * (t_final / self.for_robot(j, n).period + 2) for j in range(n))
        )

    def plan(self, topology: Any, delays: EdgeDelays | None, t_final: float) -> MessagePlan:
        """Every message of a run on ``topology`` up to ``t_final`` [s] (module docstring):
        robot j's message at s goes on every edge (i, j) of the graph active at s."""
        n = topology.n
        union = topology.union_graph.adjacency > 0
        edges = np.array([(i, j) for i, j in zip(*np.nonzero(union))], dtype=np.int64).reshape(
            -1, 2
        )
        index = {(int(i), int(j)): e for e, (i, j) in enumerate(edges)}
        adjacency = [np.asarray(g.adjacency) > 0 for g in topology.graphs]
        parts: dict[str, list[np.ndarray]] = {
            k: [] for k in ("edge", "source", "send", "arrive", "lost")
        }
        sent_count = np.zeros(len(edges), dtype=np.int64)
        lost_count = np.zeros(len(edges), dtype=np.int64)
        for j in range(n):
            s = self.for_robot(j, n).instants(j, t_final)
            if not s.size:
                continue
            g = np.array([int(topology.index_at(float(t))) for t in s], dtype=np.int64)
            for i in np.flatnonzero(union[:, j]):
                e = index[(int(i), j)]
                active = np.array([adjacency[k][i, j] for k in g], dtype=bool)
                sends = s[active]
                if not sends.size:
                    continue
                model = None if delays is None else delays.models.get((int(i), j))
                delay = np.zeros(sends.size) if model is None else model(sends)
                loss = self.loss_of((int(i), j))
                lost = (
                    np.zeros(sends.size, bool)
                    if loss is None
                    else loss.lost((int(i), j), sends.size)
                )
                parts["edge"].append(np.full(sends.size, e, dtype=np.int64))
                parts["source"].append(np.full(sends.size, j, dtype=np.int64))
                parts["send"].append(sends)
                parts["arrive"].append(sends + delay)
                parts["lost"].append(lost)
                sent_count[e] = sends.size
                lost_count[e] = int(lost.sum())
        cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}
        order = (
            np.lexsort((cat["edge"], cat["send"])) if cat["send"].size else np.zeros(0, np.int64)
        )
        return MessagePlan(
            edges=edges,
            edge=cat["edge"][order].astype(np.int64),
            source=cat["source"][order].astype(np.int64),
            send=cat["send"][order].astype(float),
            arrive=cat["arrive"][order].astype(float),
            lost=cat["lost"][order].astype(bool),
            sent_count=sent_count,
            lost_count=lost_count,
        )

    def describe(self, n: int) -> str:
        """One line: the transmission and the loss."""
        if isinstance(self.transmission, Transmission):
            tx = self.transmission
            text = f"sampled every {tx.period:g} s"
            if tx.offset or tx.jitter:
                text += f" (offset {tx.offset:g} s, jitter {tx.jitter:g} s)"
        else:
            periods = sorted({self.for_robot(j, n).period for j in range(n)})
            text = f"sampled every {', '.join(f'{p:g}' for p in periods)} s"
        if self.loss is None:
            return text + ", lossless"
        if isinstance(self.loss, (BernoulliLoss, GilbertElliott)):
            return f"{text}, {self.loss.describe()}"
        return f"{text}, losses on {plural(len(self.loss), 'edge')}"

    def to_dict(self, n: int) -> dict[str, Any]:
        tx = (
            self.transmission.to_dict()
            if isinstance(self.transmission, Transmission)
            else [self.for_robot(j, n).to_dict() for j in range(n)]
        )
        if self.loss is None or isinstance(self.loss, (BernoulliLoss, GilbertElliott)):
            loss: Any = None if self.loss is None else self.loss.to_dict()
        else:
            loss = {f"{i},{j}": m.to_dict() for (i, j), m in sorted(self.loss.items())}
        return {"transmission": tx, "loss": loss}
