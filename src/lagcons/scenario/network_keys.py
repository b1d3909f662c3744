"""The network keys of a scenario file: ``delays``, ``[communication]``, ``control_period``.

::

    delays = 1.0                          # T on every edge [s], or an n x n matrix T_ij

    [delays]                              # ... or a delay model on every edge
    kind = "sinusoidal"                   # "constant" (T), "sinusoidal" (mean, amplitude,
    mean = 0.5                            #   period, phase) or "random" (mean, amplitude,
    amplitude = 0.2                       #   correlation_time, seed); out_of_order = true
    period = 2.0                          #   lets later messages overtake
    [delays.edges]                        # per edge "i,j" (robot i hears j): a number or a
    "1,0" = 0.3                           #   model table; with no kind above, edges not
    "2,1" = { kind = "random", mean = 0.4, amplitude = 0.1, correlation_time = 0.5 }

    [communication]                       # robot j sends xi_j at s_k = offset + k period
    period = 0.05                         #   + jitter u_k [s] (u_k ~ U[0, 1), per robot
    offset = 0.0                          #   from seed); period/offset/jitter may be lists
    jitter = 0.0                          #   of one value per robot
    seed = 0
    loss = { kind = "bernoulli", p = 0.1, seed = 0 }   # or kind = "gilbert_elliott" with
                                          #   p_good_bad, p_bad_good, loss_good, loss_bad, seed
    # [communication.loss.edges]          # per edge "i,j": a loss model (edges not listed:
    # "1,0" = { kind = "bernoulli", p = 0.5 }   #   the model above, or lossless without one)
    control_period = 0.005                # top level: tau_i held over [t_k, t_k + h) [s]

The ``[delays.edges]`` keys are those a run's record writes (``settings["delays"]`` of
a varying run), so a record's delays can be pasted back into a scenario. The values
become what :func:`lagcons.simulate` takes (``delays=``, ``communication=``,
``control_period=``); :func:`network_arguments` checks them against the topology and
the step, naming the scenario key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NoReturn, Protocol

import numpy as np

from ..errors import LagconsError
from ..network.communication import BernoulliLoss, Communication, GilbertElliott, Transmission
from ..network.delay_models import DelayModel, delay_model_from_dict, edge_delays

__all__ = [
    "NETWORK_KEYS",
    "NetworkSettings",
    "DefaultDelays",
    "DefaultLoss",
    "parse_network",
    "network_arguments",
]

#: the top-level keys this module reads
NETWORK_KEYS = ("delays", "communication", "control_period")
_DELAY_KINDS = ("constant", "sinusoidal", "random")
_MODEL_KEYS = {
    "constant": ("kind", "T"),
    "sinusoidal": ("kind", "mean", "amplitude", "period", "phase", "out_of_order"),
    "random": ("kind", "mean", "amplitude", "correlation_time", "seed", "out_of_order"),
}
_COMMUNICATION_KEYS = ("period", "offset", "jitter", "seed", "loss")
_LOSS_KINDS = {"bernoulli": BernoulliLoss, "gilbert_elliott": GilbertElliott}
_LOSS_KEYS = {
    "bernoulli": ("kind", "p", "seed"),
    "gilbert_elliott": ("kind", "p_good_bad", "p_bad_good", "loss_good", "loss_bad", "seed"),
}


class _Reader(Protocol):  # the scenario parser's reader (errors name the file and key)
    def error(
        self, message: str, key: str | None, value: Any = ..., valid: Any = ...
    ) -> NoReturn: ...

    def table(self, value: Any, key: str, allowed: Any) -> dict[str, Any]: ...

    def number(self, value: Any, key: str) -> float: ...

    def positive(self, value: Any, key: str) -> float: ...

    def integer(self, value: Any, key: str, minimum: int) -> int: ...

    def matrix(self, value: Any, key: str) -> list[list[float]]: ...

    def choice(self, value: Any, key: str, valid: Any) -> str: ...


@dataclass(frozen=True)
class NetworkSettings:
    """The network keys, read: ``delays`` None, a number, a matrix (nested list), a
    :class:`DelayModel` or ``{(i, j): number or model}``; ``communication`` a
    :class:`Communication` or None; ``control_period`` [s] or None (continuous)."""

    delays: Any = None
    communication: Communication | None = None
    control_period: float | None = None


def parse_network(
    r: _Reader, doc: Mapping[str, Any], vertices: int, *, leader: bool = False
) -> NetworkSettings:
    """Read the network keys of a scenario ``doc`` whose graphs have ``vertices`` vertices
    (the robots, and with ``leader`` the leader, vertex n)."""
    delays = _parse_delays(r, doc["delays"], vertices, leader) if "delays" in doc else None
    communication = (
        _parse_communication(r, doc["communication"], vertices) if "communication" in doc else None
    )
    control_period = (
        r.positive(doc["control_period"], "control_period") if "control_period" in doc else None
    )
    return NetworkSettings(delays, communication, control_period)


def _parse_delays(r: _Reader, d: Any, n: int, leader: bool) -> Any:
    if isinstance(d, list):
        rows = r.matrix(d, "delays")
        if len(rows) != n or len(rows[0]) != n:
            whom = f"{n - 1} robots and the leader (vertex n)" if leader else f"{n} robots"
            r.error(
                f"a {len(rows)} x {len(rows[0])} matrix for {whom}",
                "delays",
                d,
                f"an {n} x {n} matrix",
            )
        if any(x < 0 for row in rows for x in row):
            r.error("negative delay", "delays", d, "delays >= 0 [s]")
        return rows
    if isinstance(d, dict):
        return _parse_delay_table(r, d, n)
    value = r.number(d, "delays")
    if value < 0:
        r.error(f"{d!r} is negative", "delays", d, "delays >= 0 [s]")
    return value


def _model(r: _Reader, raw: Any, key: str) -> DelayModel:
    """One delay model table ``{kind = ..., ...}`` (the errors name ``key``)."""
    t = r.table(raw, key, ("kind", *sorted({k for ks in _MODEL_KEYS.values() for k in ks})))
    if "kind" not in t:
        r.error("a delay model needs kind", f"{key}.kind", None, list(_DELAY_KINDS))
    kind = r.choice(t["kind"], f"{key}.kind", _DELAY_KINDS)
    r.table(t, key, _MODEL_KEYS[kind])
    settings: dict[str, Any] = {"kind": kind}
    for name, value in t.items():
        if name == "kind":
            continue
        where = f"{key}.{name}"
        if name == "out_of_order":
            if not isinstance(value, bool):
                r.error(f"{value!r} is not true or false", where, value, "true or false")
            settings[name] = value
        elif name == "seed":
            settings[name] = r.integer(value, where, 0)
        else:
            settings[name] = r.number(value, where)
    try:
        return delay_model_from_dict(settings)
    except LagconsError as exc:
        r.error(exc.message, key, exc.value, exc.valid)


def _parse_delay_table(r: _Reader, d: dict[str, Any], n: int) -> Any:
    edges_raw = d.get("edges")
    rest = {k: v for k, v in d.items() if k != "edges"}
    default = _model(r, rest, "delays") if rest else None
    if edges_raw is None:
        if default is None:
            r.error(
                "an empty delays table",
                "delays",
                d,
                "a model (kind = ...) and/or per-edge delays (delays.edges)",
            )
        return default
    if not isinstance(edges_raw, dict):
        r.error(f"{edges_raw!r} is not a table", "delays.edges", edges_raw, 'a table "i,j" = T')
    per_edge: dict[tuple[int, int], Any] = {}
    for name, value in edges_raw.items():
        key = f"delays.edges.{name}"
        i, j = _edge_key(r, name, key, n)
        if isinstance(value, dict):
            per_edge[(i, j)] = _model(r, value, key)
        else:
            x = r.number(value, key)
            if x < 0:
                r.error(f"{value!r} is negative", key, value, "a delay >= 0 [s]")
            per_edge[(i, j)] = x
    if default is None:
        return per_edge
    return DefaultDelays(default, per_edge)


def _edge_key(r: _Reader, name: str, key: str, n: int | None) -> tuple[int, int]:
    """A table key "i,j" as the edge (i, j) (robot i hears j) among ``n`` vertices."""
    parts = name.replace(" ", "").split(",")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        r.error(f"{name!r} is not an edge 'i,j'", key, name, '"i,j" with vertices i, j >= 0')
    i, j = int(parts[0]), int(parts[1])
    if i == j or (n is not None and max(i, j) >= n):
        within = "" if n is None else f" between two of the {n} graph vertices"
        r.error(
            f"edge ({i}, {j}) is not an edge{within}",
            key,
            name,
            "i != j" + ("" if n is None else f" in 0..{n - 1}"),
        )
    return i, j


@dataclass(frozen=True)
class DefaultDelays:
    """A model on every edge, with per-edge exceptions (resolved against the topology)."""

    model: DelayModel
    edges: Mapping[tuple[int, int], Any]

    def resolve(self, topology: Any) -> dict[tuple[int, int], Any]:
        everywhere = edge_delays(self.model, topology)
        assert everywhere is not None
        return {**everywhere.models, **self.edges}

    def describe(self) -> str:
        return f"{self.model.describe()}, {len(self.edges)} edges their own"


def _per_robot(r: _Reader, value: Any, key: str, n: int, *, positive: bool) -> list[float]:
    read = r.positive if positive else r.number
    if isinstance(value, list):
        if len(value) != n:
            r.error(f"{len(value)} values for {n} graph vertices", key, value, f"one value or {n}")
        return [read(x, f"{key}[{k}]") for k, x in enumerate(value)]
    return [read(value, key)] * n


def _parse_communication(r: _Reader, raw: Any, n: int) -> Communication:
    t = r.table(raw, "communication", _COMMUNICATION_KEYS)
    if "period" not in t:
        r.error(
            "[communication] needs a period",
            "communication.period",
            None,
            "the transmission period [s] > 0",
        )
    period = _per_robot(r, t["period"], "communication.period", n, positive=True)
    offset = _per_robot(r, t.get("offset", 0.0), "communication.offset", n, positive=False)
    jitter = _per_robot(r, t.get("jitter", 0.0), "communication.jitter", n, positive=False)
    seed = r.integer(t.get("seed", 0), "communication.seed", 0)
    transmissions = []
    for j in range(n):
        try:
            transmissions.append(Transmission(period[j], offset[j], jitter[j], seed))
        except LagconsError as exc:
            where = "communication" if len(set(period)) == 1 else f"communication (vertex {j})"
            r.error(exc.message, where, exc.value, exc.valid)
    same = all(tx == transmissions[0] for tx in transmissions)
    loss = _parse_losses(r, t["loss"]) if "loss" in t else None
    return Communication(transmissions[0] if same else tuple(transmissions), loss)


def _parse_losses(r: _Reader, raw: Any) -> Any:
    """``loss``: one model for every edge, and/or ``edges = {"i,j" = model}``."""
    key = "communication.loss"
    if not isinstance(raw, dict):
        r.error(f"{raw!r} is not a table", key, raw, "a loss model table")
    rest = {k: v for k, v in raw.items() if k != "edges"}
    default = _parse_loss(r, rest, key) if rest else None
    if "edges" not in raw:
        if default is None:
            r.error("an empty loss table", key, raw, "kind = ... and/or loss.edges")
        return default
    edges = raw["edges"]
    if not isinstance(edges, dict):
        r.error(f"{edges!r} is not a table", f"{key}.edges", edges, 'a table "i,j" = model')
    per_edge = {}
    for name, value in edges.items():
        where = f"{key}.edges.{name}"
        per_edge[_edge_key(r, name, where, None)] = _parse_loss(r, value, where)
    return DefaultLoss(default, per_edge)


@dataclass(frozen=True)
class DefaultLoss:
    """A loss model on every edge (None: lossless) with per-edge exceptions, resolved
    against the topology into :class:`Communication`'s ``{(i, j): model}``."""

    model: BernoulliLoss | GilbertElliott | None
    edges: Mapping[tuple[int, int], BernoulliLoss | GilbertElliott]

    def resolve(self, topology: Any) -> dict[tuple[int, int], BernoulliLoss | GilbertElliott]:
        out: dict[tuple[int, int], BernoulliLoss | GilbertElliott] = {}
        if self.model is not None:
            union = topology.union_graph.adjacency > 0
            out = {(int(i), int(j)): self.model for i, j in zip(*np.nonzero(union))}
        return {**out, **self.edges}


def _parse_loss(r: _Reader, raw: Any, key: str) -> BernoulliLoss | GilbertElliott:
    t = r.table(raw, key, sorted({k for ks in _LOSS_KEYS.values() for k in ks}))
    if "kind" not in t:
        r.error("a loss model needs kind", f"{key}.kind", None, list(_LOSS_KINDS))
    kind = r.choice(t["kind"], f"{key}.kind", list(_LOSS_KINDS))
    r.table(t, key, _LOSS_KEYS[kind])
    settings = {
        name: r.integer(v, f"{key}.{name}", 0) if name == "seed" else r.number(v, f"{key}.{name}")
        for name, v in t.items()
        if name != "kind"
    }
    try:
        return _LOSS_KINDS[kind](**settings)  # type: ignore[arg-type]
    except TypeError:
        missing = [k for k in _LOSS_KEYS[kind][1:3] if k not in settings]
        r.error(
            f"a {kind} loss needs {', '.join(missing)}",
            key,
            sorted(settings),
            list(_LOSS_KEYS[kind]),
        )
    except LagconsError as exc:
        r.error(exc.message, key, exc.value, exc.valid)


def network_arguments(
    r: _Reader, settings: NetworkSettings, topology: Any, dt: float
) -> dict[str, Any]:
    """``simulate``'s ``delays``, ``communication`` and ``control_period``, checked against
    the topology and the step by the rules ``simulate`` applies (errors name the key)."""
    from ..sim.simulate import run_control_period, run_edge_delays

    delays = settings.delays
    if isinstance(delays, DefaultDelays):
        delays = delays.resolve(topology)
    communication = settings.communication
    if communication is not None and isinstance(communication.loss, DefaultLoss):
        communication = dataclasses.replace(
            communication, loss=communication.loss.resolve(topology)
        )
    sampled = communication is not None
    for key, check in (
        ("delays", lambda: run_edge_delays(delays, topology, dt, sampled=sampled)),
        (
            "communication",
            lambda: None if communication is None else communication.check(topology, dt),
        ),
        ("control_period", lambda: run_control_period(settings.control_period, dt)),
    ):
        try:
            check()
        except LagconsError as exc:
            r.error(exc.message, key, exc.value, exc.valid)
    return {
        "delays": delays,
        "communication": communication,
        "control_period": settings.control_period,
    }
