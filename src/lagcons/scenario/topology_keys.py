"""The network's graphs: ``[topology]`` (the graphs, and how they switch: fixed, on a
schedule, or at random) and ``[leader]`` (issue 21: a vertex n that never listens, its
prescribed motion and the robots that hear it).

The delays and sampled links of the same graphs are read by :mod:`.network_keys`; the
keys each table accepts are in :mod:`.schema`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import plural
from ..errors import LagconsError, ScenarioError
from .reader import _Reader
from .schema import (
    _GRAPH_KEYS,
    _KINDS,
    _LEADER_KEYS,
    _MOTION_OPTIONAL,
    _MOTION_PARAMS,
    _TOPOLOGY_KEYS,
    MAX_GRAPH_ENTRIES,
    MAX_GRAPHS,
)


def _parse_topology(r: _Reader, raw: Any, n: int) -> tuple[str, tuple[Any, ...], dict[str, Any]]:
    from ..network.graph import Digraph, paper_graphs

    t = r.table(raw, "topology", _TOPOLOGY_KEYS)
    kind = r.choice(t.get("kind", "random"), "topology.kind", _KINDS)
    paper = t.get("paper", False)
    if not isinstance(paper, bool):
        r.error(f"{paper!r} is not true or false", "topology.paper", paper, "true or false")
    if paper == ("graphs" in t):
        r.error(
            "give either paper = true or [[topology.graphs]]",
            "topology.graphs",
            t.get("graphs"),
            "one of the two",
        )
    if paper:
        graphs: tuple[Any, ...] = paper_graphs()
        if n != graphs[0].n:
            r.error(
                f"the paper graphs have {graphs[0].n} vertices but the fleet has "
                f"{plural(n, 'robot')}",
                "topology.paper",
                paper,
                "a fleet of 6 robots, or your own [[topology.graphs]]",
            )
    else:
        raw_graphs = t["graphs"]
        if not isinstance(raw_graphs, list) or not raw_graphs:
            r.error("graphs must be [[topology.graphs]] tables", "topology.graphs", raw_graphs, "")
        most = min(MAX_GRAPHS, MAX_GRAPH_ENTRIES // max(n * n, 1))
        if len(raw_graphs) > most:
            r.error(
                f"{len(raw_graphs):,} graphs of {plural(n, 'robot')}, more than lagcons holds "
                f"(MAX_GRAPHS = {MAX_GRAPHS:,}, MAX_GRAPH_ENTRIES = {MAX_GRAPH_ENTRIES:.0e})",
                "topology.graphs",
                len(raw_graphs),
                f"at most {most:,} graphs",
            )
        gs = []
        for k, g in enumerate(raw_graphs):
            key = f"topology.graphs[{k}]"
            gt = r.table(g, key, _GRAPH_KEYS)
            try:
                if "adjacency" in gt:
                    if "edges" in gt or "weights" in gt:
                        r.error("give adjacency or edges, not both", key, None, "one of the two")
                    adj = r.matrix(gt["adjacency"], f"{key}.adjacency")
                    if len(adj) != n or len(adj[0]) != n:
                        r.error(
                            f"a {len(adj)} x {len(adj[0])} matrix for {plural(n, 'robot')}",
                            f"{key}.adjacency",
                            adj,
                            f"{n} x {n}",
                        )
                    gs.append(Digraph(np.array(adj)))
                elif "edges" in gt:
                    edges = gt["edges"]
                    if not isinstance(edges, list):
                        r.error("edges must be a list of [i, j]", f"{key}.edges", edges, "[[i, j]]")
                    w = gt.get("weights", 1.0)
                    weights = r.vector(w, f"{key}.weights") if isinstance(w, list) else w
                    gs.append(Digraph.from_edges(n, [tuple(e) for e in edges], weights))
                else:
                    r.error("a graph needs edges or adjacency", key, gt, "edges or adjacency")
            except (LagconsError, TypeError) as exc:
                if isinstance(exc, ScenarioError):
                    raise
                msg = exc.message if isinstance(exc, LagconsError) else str(exc)
                r.error(msg, key, gt, getattr(exc, "valid", None))
        graphs = tuple(gs)
    options: dict[str, Any] = {}
    if kind == "fixed":
        if len(graphs) != 1:
            r.error(
                f"a fixed topology has one graph, {len(graphs)} given",
                "topology.graphs",
                len(graphs),
                "one [[topology.graphs]]",
            )
        extra = [k for k in ("period", "dwell", "seed", "switch_times", "sequence") if k in t]
    elif kind == "schedule":
        for req in ("switch_times", "sequence"):
            if req not in t:
                r.error("required for kind = 'schedule'", f"topology.{req}", None, "a list")
        options["switch_times"] = list(r.vector(t["switch_times"], "topology.switch_times"))
        seq = t["sequence"]
        if not isinstance(seq, list):
            r.error(f"{seq!r} is not a list", "topology.sequence", seq, "graph indices")
        options["sequence"] = seq
        extra = [k for k in ("period", "dwell", "seed") if k in t]
    else:
        if "period" in t and "dwell" in t:
            r.error("give period or dwell, not both", "topology.dwell", t["dwell"], "one of them")
        if "period" in t:
            options["period"] = r.positive(t["period"], "topology.period")
        if "dwell" in t:
            options["dwell"] = r.vector(t["dwell"], "topology.dwell", 2)
        options["seed"] = r.integer(t.get("seed", 0), "topology.seed", 0)
        extra = [k for k in ("switch_times", "sequence") if k in t]
    if extra:
        r.error(f"not used by kind = '{kind}'", f"topology.{extra[0]}", t[extra[0]], "remove it")
    return kind, graphs, options


def _parse_leader(r: _Reader, raw: Any, n: int, n_graphs: int, kind: str) -> dict[str, Any] | None:
    """The ``[leader]`` table: its motion and parameters, its receivers, validated."""
    if raw is None:
        return None
    t = r.table(raw, "leader", _LEADER_KEYS)
    motion = r.choice(t.get("motion", "rest"), "leader.motion", list(_MOTION_PARAMS))
    allowed = _MOTION_PARAMS[motion]
    for k in t:
        if k in _LEADER_KEYS[5:] and k not in allowed:
            r.error(f"not a parameter of motion = {motion!r}", f"leader.{k}", t[k], list(allowed))
    out: dict[str, Any] = {"motion": motion, "name": t.get("name", "leader")}
    if not isinstance(out["name"], str) or not out["name"]:
        r.error(f"{out['name']!r} is not a name", "leader.name", out["name"], "a string")
    for k in allowed:
        if k not in t:
            if k not in _MOTION_OPTIONAL:
                r.error(f"required for motion = {motion!r}", f"leader.{k}", None, list(allowed))
            continue
        value = t[k]
        if k == "positions":
            out[k] = r.matrix(value, f"leader.{k}")
        elif isinstance(value, list):
            out[k] = list(r.vector(value, f"leader.{k}"))
        else:
            out[k] = r.number(value, f"leader.{k}")
    if "receivers" not in t:
        r.error(
            "required: the robots that hear the leader",
            "leader.receivers",
            None,
            f"indices 0..{n - 1}",
        )
    receivers = t["receivers"]
    if not isinstance(receivers, list) or not receivers:
        r.error(
            f"{receivers!r} is not a list of robots",
            "leader.receivers",
            receivers,
            f"indices 0..{n - 1}",
        )
    out["receivers"] = [r.integer(i, f"leader.receivers[{k}]", 0) for k, i in enumerate(receivers)]
    bad = [i for i in out["receivers"] if i >= n]
    if bad:
        r.error(f"robot {bad[0]} does not exist", "leader.receivers", receivers, f"0..{n - 1}")
    out["weight"] = r.positive(t.get("weight", 1.0), "leader.weight")
    if "graphs" in t:
        graphs = t["graphs"]
        if not isinstance(graphs, list) or not graphs:
            r.error(
                f"{graphs!r} is not a list of graph indices",
                "leader.graphs",
                graphs,
                f"0..{n_graphs - 1}",
            )
        out["graphs"] = [r.integer(g, f"leader.graphs[{k}]", 0) for k, g in enumerate(graphs)]
        if max(out["graphs"]) >= n_graphs:
            r.error(
                f"graph {max(out['graphs'])} does not exist",
                "leader.graphs",
                graphs,
                f"0..{n_graphs - 1}",
            )
    return out
