"""The graph figure of a run (the paper's Figs. 1 and 2): each possible graph and their
union, every robot where it stands seen from above (the 3D page's top view), a leader as
the vertex L outside the robots' circle."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.patches import Circle, FancyArrowPatch

from ..errors import InvalidArgumentError
from ._plot_common import LEADER_COLOUR, Figure, fleet_colours, is_dark, plt

if TYPE_CHECKING:
    from ..sim.trajectory import Trajectory

__all__ = ["plot_graphs", "node_positions"]


def node_positions(n: int, base_placements: Any = None) -> np.ndarray:
    """Where the graph figure draws robot i: its base seen from above, shape (n, 2).

    ``base_placements`` (n, 4, 4) or (n, 3) [m], as the 3D page takes them; None:
    the page's default circle (robot i at angle 2 pi i / n from +x, counter-clockwise).
    Scaled so that the farthest robot is at distance 1 from the centre.
    """
    if base_placements is None:
        angles = 2 * np.pi * np.arange(n) / n
        xy = np.column_stack([np.cos(angles), np.sin(angles)])
    else:
        bp = np.asarray(base_placements, dtype=float)
        xy = bp[:, :2, 3] if bp.ndim == 3 else bp[:, :2]
        if xy.shape != (n, 2) or not np.all(np.isfinite(xy)):
            raise InvalidArgumentError(
                f"base_placements has shape {bp.shape} for {n} robots",
                value=bp.shape,
                valid=f"({n}, 4, 4) transforms or ({n}, 3) positions [m]",
            )
        xy = xy - xy.mean(axis=0)
    scale = float(np.max(np.linalg.norm(xy, axis=1), initial=0.0))
    return xy / scale if scale > 0 else xy


def _leader_positions(adj: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Where the graph figure draws each leader: just outside the robots' circle, toward the
    robots that hear it (straight up when they stand all around), (L, 2)."""
    n = xy.shape[0]
    out = []
    for vertex in range(n, adj.shape[1]):
        heard = np.flatnonzero((adj[:, :n, vertex] > 0).any(axis=0))
        toward = xy[heard].mean(axis=0) if heard.size else np.zeros(2)
        norm = float(np.linalg.norm(toward))
        direction = toward / norm if norm > 0.2 else np.array([0.0, 1.0])
        out.append(1.18 * direction)
    return np.array(out)


def _node_radius(xy: np.ndarray) -> float:
    """Node radius in the figure's units: a third of the closest pair's distance, <= 0.16."""
    if len(xy) < 2:
        return 0.16
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    d[np.diag_indices(len(xy))] = np.inf
    return float(min(0.16, 0.34 * d.min()))


def _draw_digraph(
    ax: Any,
    adjacency: np.ndarray,
    title: str,
    colours: Sequence[Any],
    xy: np.ndarray,
    names: Sequence[str] | None = None,
) -> None:
    """Vertices at ``xy`` (n, 2) (the robots seen from above), arrows j -> i for w_ij > 0;
    vertex k is labelled ``names[k]`` (default its index)."""
    n = adjacency.shape[0]
    radius = _node_radius(xy)
    size = radius / 0.16  # 1 for small fleets
    # points per data unit of this axes: the axes spans 2.7 units over its width
    ax_width_in = ax.get_position().width * ax.figure.get_figwidth()
    points = ax_width_in * 72 / 2.7
    for i, j in zip(*np.nonzero(adjacency)):
        both = adjacency[j, i] > 0  # a pair of opposite edges: bend them apart
        ax.add_patch(
            FancyArrowPatch(
                xy[j],
                xy[i],
                arrowstyle="-|>",
                mutation_scale=max(6.0, 14 * size),
                lw=max(0.6, 1.3 * size),
                color="0.15",
                shrinkA=radius * points * 1.05,
                shrinkB=radius * points * 1.05,
                connectionstyle=f"arc3,rad={0.18 if both else 0.0}",
                zorder=1,
            )
        )
    dark = [is_dark(c) for c in colours]
    for k in range(n):
        ax.add_patch(Circle(xy[k], radius, facecolor=colours[k], edgecolor="black", zorder=2))
        ax.text(
            *xy[k],
            str(k) if names is None else names[k],
            ha="center",
            va="center",
            fontsize=max(5.0, 11 * size),
            color="white" if dark[k] else "black",
            zorder=3,
        )
    ax.set_title(title, fontsize=11)
    ax.set_xlim(-1.35, 1.35)
    ax.set_ylim(-1.35, 1.35)
    ax.set_aspect("equal")
    ax.axis("off")


def plot_graphs(trajectory: Trajectory, *, base_placements: Any = None) -> Figure:
    """The possible interaction graphs (the paper's Fig. 1) and their union (Fig. 2).

    Each robot is drawn where it stands, seen from above (:func:`node_positions`:
    ``base_placements`` as given to the 3D page, default its circle), so the
    figure and the page's top view agree; nodes shrink as the fleet grows.
    """
    adj = np.asarray(trajectory.graph_adjacency)
    names = getattr(trajectory, "robot_names", None)
    k_graphs, n = adj.shape[0], adj.shape[1] if names is None else len(names)
    leaders = adj.shape[1] - n  # the leaders' vertices (issue 21): drawn "L" at the centre
    cols = k_graphs + 1 if k_graphs > 1 else 1
    side = 2.9 if n <= 12 else 3.6
    fig, axes = plt.subplots(1, cols, figsize=(side * cols, side + 0.7), squeeze=False)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.78, wspace=0.05)
    colours = fleet_colours(n) + [LEADER_COLOUR] * leaders
    xy = node_positions(n, base_placements)
    if leaders:
        xy = np.vstack([xy, _leader_positions(adj, xy)])
    tags = [str(k) for k in range(n)] + ["L"] * leaders
    for k in range(k_graphs):
        _draw_digraph(axes[0, k], adj[k], f"$G_{{{k + 1}}}$", colours, xy, tags)
    if k_graphs > 1:
        union = (adj > 0).any(axis=0).astype(float)
        _draw_digraph(axes[0, -1], union, "union", colours, xy, tags)
    where = "on the 3D page's circle" if base_placements is None else "at their bases"
    fig.suptitle(
        "Interaction graphs: an arrow j \u2192 i means robot i receives from robot j\n"
        f"robots seen from above, {where} (x right, y up); robots 0\u2013{n - 1}, "
        "the paper's robot k is robot k\u22121"
        + ("; L: the leader (it never listens)" if leaders else ""),
        fontsize=9,
    )
    return fig
