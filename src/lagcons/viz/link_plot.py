"""One link of a run's network: what robot j sent and what robot i received (issue 20).

The figure of a run with delays, sampled links or loss (:data:`LINK_FIGURE`): the top
panel draws y_j(t) (one coordinate of xi_j = v_j + alpha q_j) and what robot i held
of it; the lower panel the edge's delay T_ij(t), when there is one. What was received:

- sampled links: the held message, as the run recorded it (output ``"received"``);
- continuous links with a delay: y_j(t - T_ij(t)) read from the recorded y_j (linear
  interpolation between records; the constant y_j(0) before t = 0, as ``simulate``'s
  default history), so it is only as fine as the record; a user's
  :class:`~lagcons.FunctionDelay` is not recorded and cannot be redrawn;
- no delay, continuous: y_j(t) itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InvalidArgumentError
from ..network.delay_models import delay_model_from_dict
from ..network.record import delay_upper, network_record
from ._plot_common import Figure, check_trajectory, plt
from .palette import robot_colours_hex

if TYPE_CHECKING:
    from ..sim.trajectory import Trajectory

__all__ = ["plot_link", "link_of_interest", "LINK_FIGURE"]

LINK_FIGURE = "link.png"
"""The file name of the link figure among a run's figures."""


def _union_edges(trajectory: Trajectory) -> list[tuple[int, int]]:
    union = np.asarray(trajectory.graph_adjacency).sum(axis=0) > 0
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(union))]


def link_of_interest(trajectory: Trajectory) -> tuple[int, int]:
    """The edge (i, j) the figure draws by default: on a lossy network the edge that lost
    the largest share of its messages, else the one with the longest delay, else the
    first edge of the union graph."""
    record = network_record(trajectory.settings)
    edges = record.per_edge()
    if record.lost_total():
        worst = max(edges, key=lambda e: (e["lost"] / max(e["sent"], 1), e["lost"]))
        return (int(worst["edge"][0]), int(worst["edge"][1]))
    union = _union_edges(trajectory)
    if not union:
        raise InvalidArgumentError(
            "the run's graphs have no edge: no link to draw",
            value=0,
            valid="a topology with at least one edge",
        )
    if record.constant_delays is not None and record.delayed:
        d = record.constant_delays
        return max(union, key=lambda e: d[e] if e[0] < d.shape[0] and e[1] < d.shape[1] else 0)
    varying = record.varying_delays
    if varying:
        return max(varying, key=lambda e: delay_upper(varying[e]))
    return union[0]


def _delay_of(trajectory: Trajectory, edge: tuple[int, int]) -> Any:
    """T_ij as a function of t (vectorised), None without a delay, "unknown" for a user's
    function (not recorded)."""
    record = network_record(trajectory.settings)
    if record.varying_delays is not None:
        model = record.varying_delays.get(edge)
        if model is None:
            return None
        if model.get("kind") == "function":
            return "unknown"
        return delay_model_from_dict(model).for_edge(*edge)
    d = record.constant_delays
    if d is None or not d[edge] > 0:
        return None
    T = float(d[edge])
    return lambda t: np.full_like(np.asarray(t, dtype=float), T)


def received_signal(
    trajectory: Trajectory, edge: tuple[int, int], coordinate: int = 0
) -> tuple[np.ndarray | None, str]:
    """What robot i held of y_j's ``coordinate`` at the recorded instants, and how it was
    obtained ("recorded", "from the record", "the sent signal"); None if unknown."""
    i, j = edge
    t = np.asarray(trajectory.t)
    y = np.asarray(trajectory.y)[:, j, coordinate]
    comm = trajectory.settings.get("communication")
    if comm:
        slot = comm["in_neighbours"][i].index(j)
        return np.asarray(trajectory.output("received"))[:, i, slot, coordinate], "recorded"
    delay = _delay_of(trajectory, edge)
    if delay is None:
        return y, "the sent signal (no delay)"
    if isinstance(delay, str):
        return None, "a user's delay function (not recorded)"
    return np.interp(t - delay(t), t, y, left=y[0]), "y_j(t - T_ij(t)) from the record"


def plot_link(
    trajectory: Trajectory, edge: tuple[int, int] | None = None, *, coordinate: int = 0
) -> Figure:
    """Sent and received signal of one edge (i, j) (robot i hears j; default
    :func:`link_of_interest`), and the edge's delay: module docstring."""
    check_trajectory(trajectory)
    n, k = np.asarray(trajectory.y).shape[1:]
    union = _union_edges(trajectory)
    if edge is None:
        edge = link_of_interest(trajectory)
    elif tuple(edge) not in union:
        raise InvalidArgumentError(
            f"edge {tuple(edge)} is not an edge of the run's graphs (robot i hears j)",
            value=tuple(edge),
            valid=f"one of {union[:8]}" + (" ..." if len(union) > 8 else ""),
        )
    if not (isinstance(coordinate, int) and 0 <= coordinate < k):
        raise InvalidArgumentError(
            f"coordinate = {coordinate!r} is not a coordinate of y (k = {k})",
            value=coordinate,
            valid=f"0..{k - 1}",
        )
    i, j = int(edge[0]), int(edge[1])
    t = np.asarray(trajectory.t)
    sent = np.asarray(trajectory.y)[:, j, coordinate]
    received, how = received_signal(trajectory, (i, j), coordinate)
    delay = _delay_of(trajectory, (i, j))
    record = network_record(trajectory.settings)
    panels = 2 if delay is not None and not isinstance(delay, str) else 1
    fig, axes = plt.subplots(
        panels,
        1,
        figsize=(8.0, 3.0 + 1.8 * (panels - 1)),
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": [2.2, 1.0][:panels]},
    )
    colours = robot_colours_hex(n)
    ax = axes[0, 0]
    ax.plot(
        t,
        sent,
        color=colours[j],
        lw=1.2,
        label=f"sent by robot {j}: $y_{{{j},{coordinate + 1}}}(t)$",
    )
    if received is not None:
        ax.step(
            t,
            received,
            where="post",
            color="black",
            lw=0.9,
            ls="--",
            label=f"held by robot {i} ({how})",
        )
    ax.set_ylabel(f"$y_{{j,{coordinate + 1}}}$ [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    title = f"edge ({i}, {j}): robot {i} hears robot {j} ({record.label()})"
    for e in record.per_edge():
        if tuple(e["edge"]) == (i, j):
            title += f"\n{e['sent']} messages sent, {e['lost']} lost"
    ax.set_title(title, fontsize=9)
    if panels == 2:
        ax2 = axes[1, 0]
        ax2.plot(t, delay(t), color="tab:gray", lw=1.1)
        ax2.set_ylabel(f"$T_{{{i}{j}}}(t)$ [s]")
        ax2.set_ylim(bottom=0)
        ax2.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("$t$ [s]")
    axes[-1, 0].set_xlim(t[0], t[-1])
    fig.tight_layout()
    return fig
