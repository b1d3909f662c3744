"""Figures of a run, as in the paper (the only lagcons module that imports matplotlib).

Every function takes a :class:`~lagcons.Trajectory` (only its recorded arrays
are read), draws one figure with matplotlib's Agg backend (no display needed)
and returns the ``Figure``; :func:`save_run_figures` writes them all as PNG. In
a Jupyter kernel the kernel's own backend is kept, so ``fig = plot_torques(traj)``
shows the figure in the cell.

Robots are numbered from 0 in every figure, as everywhere in lagcons (the
paper's robot k is robot k - 1 here); graphs are named G_1 ... G_K as in the
paper's Fig. 1 (G_k is graph index k - 1). An arrow j -> i means robot i
receives from robot j (j is in N_i, w_ij > 0).

The paper's Figs. 3-8 (positions, torques) are drawn over the paper's horizon,
the first :data:`PAPER_HORIZON` s of a run; the convergence figure (beyond the
paper) over the whole run. Switch instants are the recorded instants at which
``graph_index`` changes.

Colours (:mod:`lagcons.viz.palette`, the 3D page's too): Okabe-Ito up to 8
robots, a viridis ramp beyond; figures of more than :data:`LEGEND_MAX` robots
replace their robot legend by a colour bar of the robot index. The torques are
small multiples (one row per robot, both joints, shared axes) beside a zoom on
the first :data:`ZOOM` s with every switch drawn; the graph figure puts each
robot where it stands, seen from above (the 3D page's top view: x right, y up).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

if "ipykernel" not in sys.modules:  # a notebook keeps its inline backend: figures show there
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch  # noqa: E402

from ..errors import InvalidArgumentError  # noqa: E402
from ..network.record import network_record  # noqa: E402
from ..sim.objective import agreement_coordinates, time_below  # noqa: E402
from .palette import robot_colours_hex  # noqa: E402

if TYPE_CHECKING:
    from ..sim.trajectory import Trajectory

__all__ = [
    "plot_graphs",
    "plot_positions",
    "plot_torques",
    "plot_convergence",
    "save_run_figures",
    "graph_shares",
    "switch_instants",
    "theorem",
    "RUN_FIGURES",
    "PAPER_HORIZON",
    "ZOOM",
    "LEGEND_MAX",
    "node_positions",
    "decade_ticks",
]

RUN_FIGURES = ("graphs.png", "positions.png", "torques.png", "convergence.png")
"""The files :func:`save_run_figures` writes."""

_DPI = 150
PAPER_HORIZON = 20.0
"""[s]: the paper's simulations last 20 s; positions and torques are drawn over it."""
ZOOM = 1.0
"""[s]: the torque figure's zoom panels show the first ``ZOOM`` s, every switch marked."""
LEGEND_MAX = 10
#: The leader's colour in the figures (its vertex, its dashed coordinates), as on the page.
LEADER_COLOUR = "#222222"
"""Robots up to which a figure lists them in a legend; beyond, a colour bar of the index."""
_JOINT_STYLES = ("-", "--", ":", "-.")


def _colours(n: int) -> list[str]:
    return robot_colours_hex(n)


def _robot_key(fig: Any, n: int, names: Sequence[str], *, where: Any) -> None:
    """Which colour is which robot: a legend (n <= LEGEND_MAX) or a colour bar of the index."""
    if n <= LEGEND_MAX:
        colours = _colours(n)
        handles = [Line2D([], [], color=colours[i], lw=2) for i in range(n)]
        labels = [f"{i}: {names[i]}" for i in range(n)]
        where.legend(
            handles,
            labels,
            title="robot $i$",
            fontsize=8,
            title_fontsize=8,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            frameon=False,
        )
        return
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    cmap = ListedColormap(_colours(n))
    # beside the panel, inside the figure's margin: the panels keep their widths
    cax = where.inset_axes((1.015, 0.0, 0.025, 1.0))
    bar = fig.colorbar(ScalarMappable(Normalize(-0.5, n - 0.5), cmap), cax=cax)
    bar.set_label(f"robot $i$ (0-{n - 1}, colour by index)", fontsize=8)
    bar.set_ticks(_thinned(n))
    bar.ax.tick_params(labelsize=7)


def _thinned(n: int, most: int = 8) -> list[int]:
    """At most ``most`` evenly spread robot indices, 0 and n - 1 included."""
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, min(n, most))})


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
    dark = [_is_dark(c) for c in colours]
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


def _is_dark(colour: str) -> bool:
    """Whether white text reads on ``colour`` ('#rrggbb'): its luminance below 0.45."""
    r, g, b = (int(colour[k : k + 2], 16) / 255 for k in (1, 3, 5))
    return 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.45


def _check(trajectory: Trajectory) -> None:
    q = np.asarray(getattr(trajectory, "q", None))
    if q.ndim != 3 or q.shape[0] < 2:
        raise InvalidArgumentError(
            f"trajectory.q has shape {q.shape}",
            value=q.shape,
            valid="(T, n, m) with T >= 2 recorded instants",
        )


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
    colours = _colours(n) + [LEADER_COLOUR] * leaders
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


def _horizon(trajectory: Trajectory) -> int:
    """Number of recorded instants within the paper's horizon (all of a shorter run)."""
    t = np.asarray(trajectory.t)
    return int(np.searchsorted(t, PAPER_HORIZON + 1e-9, side="right"))


def switch_instants(trajectory: Trajectory) -> np.ndarray:
    """The recorded instants [s] at which the active graph changes, shape (S,)."""
    t = np.asarray(trajectory.t)
    g = np.asarray(trajectory.graph_index)
    return t[1:][g[1:] != g[:-1]]


def _horizon_note(trajectory: Trajectory, shown: int) -> str:
    t = np.asarray(trajectory.t)
    if shown >= t.size:
        return ""
    return f"; the paper's first {PAPER_HORIZON:g} s of a {t[-1]:g} s run"


def _per_joint(
    trajectory: Trajectory,
    values: np.ndarray,
    ylabel: str,
    title: str,
    unit: str,
) -> Figure:
    """One panel per joint over the paper's horizon, one line per robot (the paper's Figs. 3-4).

    Every axes is labelled (``ax.get_label()``): ``"joint c"`` for joint c (1-based,
    as the paper's q_{i,c}).
    """
    end = _horizon(trajectory)
    t = np.asarray(trajectory.t)[:end]
    values = values[:end]
    n, m = values.shape[1], values.shape[2]
    fig, axes = plt.subplots(
        m,
        1,
        figsize=(7.6 if n <= LEGEND_MAX else 7.9, 1.0 + 2.1 * m),
        squeeze=False,
        sharex=True,
    )
    colours = _colours(n)
    for c in range(m):
        ax = axes[c, 0]
        ax.set_label(f"joint {c + 1}")
        for i in range(n):
            ax.plot(t, values[:, i, c], color=colours[i], lw=1.1)
        ax.set_ylabel(f"${ylabel}_{{i,{c + 1}}}$ [{unit}]")
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("$t$ [s]")
    axes[0, 0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.subplots_adjust(right=0.78 if n <= LEGEND_MAX else 0.86)
    _robot_key(fig, n, list(trajectory.robot_names), where=axes[0, 0])
    return fig


def _wrapped(label: str, width: int) -> str:
    """`` (label)`` after a title, on a line of its own when longer than ``width``."""
    return f"\n({label})" if len(label) > width else f" ({label})"


def _run_label(trajectory: Trajectory) -> str:
    return network_record(trajectory.settings).label()


def _lyapunov_note(trajectory: Trajectory) -> str:
    """What the V_i panel's title claims: V_i' = -s_i^T K_i s_i <= 0 under continuous
    control whatever the network; with a held torque no such claim."""
    if trajectory.controller_kind != "dynamic_feedback":
        return ""
    if trajectory.settings.get("control_period") is not None:
        return " (torque held between samples: not guaranteed non-increasing)"
    return f" (non-increasing; consensus: {theorem(trajectory)})"


def theorem(trajectory: Trajectory) -> str:
    """The paper's theorem that covers a run of its controller.

    Theorem 1: switching graphs, no delay; Theorem 2: delays on a fixed graph;
    Theorem 3: delays and switching. (A fixed graph without delay is a case of
    Theorem 1.) A run beyond the paper's setting (time-varying delays, sampled or
    lossy links, sampled-data control) says so: "beyond Theorems 1-3 (...)".
    """
    record = network_record(trajectory.settings)
    if not record.within_paper:
        return f"beyond Theorems 1-3 ({', '.join(record.departures())})"
    switching = np.unique(np.asarray(trajectory.graph_index)).size > 1
    if not record.delayed:
        return "Theorem 1"
    return "Theorem 3" if switching else "Theorem 2"


def plot_positions(trajectory: Trajectory) -> Figure:
    """Joint positions per coordinate, every robot (the paper's Figs. 3, 4; with delays 7, 8);
    for a task-space run the agreed coordinates p_i - d_i [m] per axis; a leader's
    coordinates dashed in black."""
    _check(trajectory)
    note = _horizon_note(trajectory, _horizon(trajectory))
    if trajectory.agreement_space == "task" or "leader" in trajectory.outputs:
        return _agreed_positions(trajectory, note)
    return _per_joint(
        trajectory,
        np.asarray(trajectory.q),
        "q",
        "Joint positions, one panel per coordinate" + _wrapped(_run_label(trajectory) + note, 50),
        "rad",
    )


def _agreed_positions(trajectory: Trajectory, note: str) -> Figure:
    """What the law agrees on (q_i - b_i, or p_i - d_i [m]) per coordinate, and the leader."""
    task = trajectory.agreement_space == "task"
    x = agreement_coordinates(trajectory)
    what = "Frame positions $p_i - d_i$" if task else "Joint positions $q_i - b_i$"
    fig = _per_joint(
        trajectory,
        x,
        "p" if task else "q",
        f"{what}, one panel per coordinate" + _wrapped(_run_label(trajectory) + note, 50),
        trajectory.error_unit,
    )
    if "leader" in trajectory.outputs:
        end = _horizon(trajectory)
        lead = np.asarray(trajectory.outputs["leader"])[:end, 0]
        t = np.asarray(trajectory.t)[:end]
        for c, ax in enumerate(fig.axes[: lead.shape[1]]):
            ax.plot(t, lead[:, c], color=LEADER_COLOUR, lw=1.2, ls="--", label="leader")
        fig.axes[0].legend(loc="upper right", fontsize=7)
    if task:
        for c, ax in enumerate(fig.axes[:3]):
            ax.set_ylabel(f"${'xyz'[c]}$ of $p_i - d_i$ [m]")
    return fig


def plot_torques(trajectory: Trajectory) -> Figure:
    """Control torques as small multiples: one row per robot (the paper's Figs. 5, 6).

    Each row holds robot i's torques (joint 1 solid, joint 2 dashed, ...) over the
    paper's horizon and, beside it, a zoom on the first :data:`ZOOM` s where every
    graph switch is a grey line, so that the jump at each switch reads; a strip
    above the zooms shows which graph is active. All panels share their time axis
    (per column) and their torque axis, so robots compare at a glance. Fleets of
    more than 10 robots are laid out in several blocks of rows side by side.
    Axes labels: ``"robot i"`` (main panel) and ``"zoom robot i"``.
    """
    _check(trajectory)
    note = _horizon_note(trajectory, _horizon(trajectory))
    end = _horizon(trajectory)
    t = np.asarray(trajectory.t)[:end]
    tau = np.asarray(trajectory.tau)[:end]
    g = np.asarray(trajectory.graph_index)[:end]
    n, m = tau.shape[1], tau.shape[2]
    switches = switch_instants(trajectory)
    zoom_end = min(ZOOM, float(t[-1]))
    early = switches[switches <= zoom_end]
    per_block = min(n, 10)
    blocks = int(np.ceil(n / per_block))
    fig = plt.figure(figsize=(9.4 * blocks, 1.95 + 1.05 * per_block))
    outer = fig.add_gridspec(
        1,
        blocks,
        wspace=0.22,
        left=0.07 / blocks,
        right=0.99,
        top=1 - 1.0 / fig.get_figheight(),
        bottom=0.5 / fig.get_figheight(),
    )
    colours = _colours(n)
    names = list(trajectory.robot_names)
    main0 = zoom0 = None
    near = t <= zoom_end + 1e-9
    top = 1.05 * float(np.max(np.abs(tau), initial=0.0)) or 1.0
    strip_colours = plt.get_cmap("Set2")
    for b in range(blocks):
        rows = list(range(b * per_block, min(n, (b + 1) * per_block)))
        inner = outer[0, b].subgridspec(
            per_block + 1,
            2,
            width_ratios=[1.35, 1.0],
            height_ratios=[0.28] + [1.0] * per_block,
            hspace=0.12,
            wspace=0.08,
        )
        strip = fig.add_subplot(inner[0, 1], sharex=zoom0)
        strip.set_label(f"graphs block {b}")
        _draw_graph_strip(strip, t[near], g[near], strip_colours)
        strip.set_xlim(0.0, zoom_end)
        for r, i in enumerate(rows):
            ax = fig.add_subplot(inner[r + 1, 0], sharex=main0, sharey=main0)
            main0 = main0 or ax
            zax = fig.add_subplot(inner[r + 1, 1], sharex=zoom0, sharey=main0)
            zoom0 = zoom0 or zax
            ax.set_label(f"robot {i}")
            zax.set_label(f"zoom robot {i}")
            for c in range(m):
                style = _JOINT_STYLES[c % len(_JOINT_STYLES)]
                ax.plot(t, tau[:, i, c], color=colours[i], lw=0.9, ls=style)
                zax.plot(t[near], tau[near, i, c], color=colours[i], lw=1.0, ls=style)
            for sw in early:
                zax.axvline(sw, color="0.6", lw=0.5, zorder=0)
            ax.axvspan(0.0, zoom_end, color="0.9", zorder=0, lw=0)
            ax.axhline(0.0, color="0.5", lw=0.5, zorder=0)
            zax.axhline(0.0, color="0.5", lw=0.5, zorder=0)
            ax.text(
                0.995,
                0.92,
                f"robot {i}: {names[i]}",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize=8,
                color=colours[i] if _is_dark(colours[i]) else "black",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1},
            )
            ax.grid(True, alpha=0.25)
            zax.grid(True, axis="y", alpha=0.25)
            zax.tick_params(labelleft=False)
            if r < len(rows) - 1:
                ax.tick_params(labelbottom=False)
                zax.tick_params(labelbottom=False)
            ax.set_ylabel("N m", fontsize=8)
        ax.set_xlabel("$t$ [s]")
        zax.set_xlabel(f"$t$ [s], the first {zoom_end:g} s")
    assert main0 is not None and zoom0 is not None
    main0.set_xlim(t[0], t[-1])
    main0.set_ylim(-top, top)
    zoom0.set_xlim(0.0, zoom_end)
    joints = [Line2D([], [], color="0.2", ls=_JOINT_STYLES[c % 4], lw=1.2) for c in range(m)]
    switch = Line2D([], [], color="0.6", lw=0.8)
    height = fig.get_figheight()
    fig.legend(
        [*joints, switch],
        [f"joint {c + 1}: $\\tau_{{i,{c + 1}}}$" for c in range(m)] + ["a graph switch"],
        loc="upper left",
        ncol=m + 1,
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.005, 1 - 0.62 / height),
    )
    fig.suptitle(
        f"Control torques $\\tau_i$ [N m], one row per robot, shared axes; right: the first "
        f"{zoom_end:g} s (grey band on the left), where each graph switch makes them jump\n"
        f"({_run_label(trajectory)}{note}; {switches.size} switches)",
        fontsize=9,
        x=0.005,
        y=1 - 0.17 / height,
        ha="left",
        va="top",
    )
    return fig


def _draw_graph_strip(ax: Any, t: np.ndarray, g: np.ndarray, cmap: Any) -> None:
    """A thin strip: the active graph G_k over the zoom's span, one colour per graph."""
    starts = np.concatenate([[0], np.flatnonzero(g[1:] != g[:-1]) + 1])
    ends = np.concatenate([starts[1:], [len(t) - 1]])
    for a, b in zip(starts, ends):
        ax.axvspan(t[a], t[b], color=cmap(int(g[a]) % 8), lw=0)
        if t[b] - t[a] > 0.035 * (t[-1] - t[0]):
            ax.text(
                (t[a] + t[b]) / 2,
                0.5,
                f"$G_{{{int(g[a]) + 1}}}$",
                ha="center",
                va="center",
                fontsize=6,
                transform=ax.get_xaxis_transform(),
            )
    ax.set_yticks([])
    ax.tick_params(labelbottom=False, length=0)
    ax.set_title("active graph", fontsize=7, pad=2)
    for side in ax.spines.values():
        side.set_visible(False)


def graph_shares(
    t: np.ndarray, graph_index: np.ndarray, k_graphs: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fraction of each time bin spent in each graph.

    ``t`` (N,) [s] and ``graph_index`` (N,) as recorded (graph k active on
    [t_j, t_j+1) when ``graph_index[j] == k``). Bins are 1 s wide, wider for runs
    over 60 s (at most 60 bins). Returns the bin edges (B + 1,) [s] and the
    shares (K, B), each column summing to 1.
    """
    span = float(t[-1] - t[0])
    width = 1.0 if span <= 60.0 else span / 60.0
    n_bins = max(1, int(np.ceil(span / width - 1e-9)))
    edges = t[0] + width * np.arange(n_bins + 1)
    edges[-1] = max(edges[-1], float(t[-1]))
    durations = np.diff(t)
    starts = t[:-1]
    shares = np.zeros((k_graphs, n_bins))
    for k in range(k_graphs):
        on = graph_index[:-1] == k
        shares[k] = np.histogram(starts[on], bins=edges, weights=durations[on])[0]
    total = shares.sum(axis=0)
    shares = np.divide(shares, total, out=np.zeros_like(shares), where=total > 0)
    return edges, shares


def _draw_graph_shares(ax: Any, t: np.ndarray, g: np.ndarray, k_graphs: int) -> None:
    """Stacked bars: the fraction of each bin (1 s) spent in each graph G_k."""
    edges, shares = graph_shares(t, g, k_graphs)
    cmap = plt.get_cmap("Set2")
    bottom = np.zeros(shares.shape[1])
    for k in range(k_graphs):
        ax.bar(
            edges[:-1],
            shares[k],
            width=np.diff(edges),
            bottom=bottom,
            align="edge",
            color=cmap(k % 8),
            edgecolor="white",
            lw=0.3,
            label=f"$G_{{{k + 1}}}$",
        )
        bottom += shares[k]
    ax.set_ylim(0.0, 1.0)
    ax.set_ylabel("share")
    width = float(edges[1] - edges[0])
    ax.set_title(
        f"active graph $\\sigma(t)$: fraction of each {width:g} s spent in each graph",
        fontsize=10,
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)


def plot_convergence(trajectory: Trajectory) -> Figure:
    """Beyond the paper: consensus error (log), the switching signal under it, and V_i(t)."""
    _check(trajectory)
    t = np.asarray(trajectory.t)
    # what the law agrees on, in its unit (the paper's consensus error in rad; frame
    # positions in m for a task-space law), and the leader's tracking error with one
    err = np.asarray(trajectory.agreement_error())
    unit, task = trajectory.error_unit, trajectory.agreement_space == "task"
    tracking = trajectory.tracking_error()
    g = np.asarray(trajectory.graph_index)
    # V_i for the adaptive controllers; the speeds |v_i| for the others (no Lyapunov record)
    adaptive = trajectory.has_lyapunov
    V = np.asarray(trajectory.lyapunov() if adaptive else np.linalg.norm(trajectory.v, axis=2))
    n = V.shape[1]
    k_graphs = np.asarray(trajectory.graph_adjacency).shape[0]
    fig, axes = plt.subplots(
        3, 1, figsize=(7.0, 7.0), sharex=True, gridspec_kw={"height_ratios": [3, 1, 3]}
    )
    ax = axes[0]
    named = "consensus error" if tracking is not None else "_error"  # a legend entry beside
    ax.semilogy(t, np.maximum(err, 1e-16), color="black", lw=1.2, label=named)  # the other
    if tracking is not None:
        ax.semilogy(
            t,
            np.maximum(tracking, 1e-16),
            color="tab:blue",
            lw=1.0,
            label="tracking error (from the leader)",
        )
    ax.axhline(1e-3, color="tab:red", lw=0.8, ls="--", label=f"$10^{{-3}}$ {unit}")
    ttc = time_below(t, err, 1e-3)
    if ttc is not None:
        ax.axvline(
            ttc, color="tab:red", lw=0.8, ls=":", label=f"below $10^{{-3}}$ from $t$ = {ttc:.2f} s"
        )
    if task:
        ax.set_ylabel("$\\max_{i,j} |(p_i - d_i) - (p_j - d_j)|$ [m]")
    else:
        ax.set_ylabel(f"$\\max_{{i,j,k}} |q_{{i,k}} - q_{{j,k}}|$ [{unit}]")
    decade_ticks(ax)
    ax.set_xlim(t[0], t[-1])
    last = "$V_i$" if adaptive else "speeds"
    ax.set_title(
        f"Consensus error, switching signal, {last}{_wrapped(_run_label(trajectory), 40)}",
        fontsize=11,
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    _draw_graph_shares(axes[1], t, g, k_graphs)
    ax = axes[2]
    colours = _colours(n)
    for i in range(n):
        if adaptive:
            ax.semilogy(
                t,
                np.maximum(V[:, i], 1e-16),
                color=colours[i],
                lw=1.1,
                label=str(i) if n <= LEGEND_MAX else "_robot",
            )
        else:
            ax.plot(
                t, V[:, i], color=colours[i], lw=1.1, label=str(i) if n <= LEGEND_MAX else "_robot"
            )
    if adaptive:
        ax.set_ylabel("$V_i$")
        ax.set_title(
            "$V_i = s_i^T M_i s_i / 2 + \\tilde\\theta_i^T \\Gamma_i^{-1} \\tilde\\theta_i / 2$"
            + _lyapunov_note(trajectory),
            fontsize=10,
        )
    else:
        ax.set_ylabel("$|v_i|$ [rad/s]")
        ax.set_title(
            f"speeds $|v_i|$ (the {trajectory.controller_kind} controller has no Lyapunov record)",
            fontsize=10,
        )
    ax.set_xlabel("$t$ [s]")
    if adaptive:
        decade_ticks(ax)
    if n <= LEGEND_MAX:
        ax.legend(
            loc="upper right", fontsize=8, ncol=min(n, 6), title="robot $i$", title_fontsize=8
        )
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    if n > LEGEND_MAX:
        fig.subplots_adjust(right=0.86)
        _robot_key(fig, n, list(trajectory.robot_names), where=axes[2])
    return fig


def decade_ticks(ax: Any, axis: str = "y") -> None:
    """A labelled tick at every decade of a log axis (minor ticks in between)."""
    from matplotlib.ticker import LogLocator

    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_locator(LogLocator(base=10.0, numticks=100))
    # minor ticks between the decades; matplotlib labels them only on a short axis
    target.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10)), numticks=100))


def save_run_figures(
    trajectory: Trajectory,
    out_dir: str | os.PathLike[str],
    *,
    title: str | None = None,
    force: bool = False,
    base_placements: Any = None,
    link: bool | None = None,
) -> list[Path]:
    """Write :data:`RUN_FIGURES` (PNG, 150 dpi) into the folder ``out_dir``; return their paths.

    ``link``: also write ``link.png`` (:func:`lagcons.viz.link_plot.plot_link`, sent and
    received signal of one edge); None: when the run has delays or sampled links.

    ``title``, when given, is added above each figure (the scenario's name);
    ``base_placements`` (as the 3D page takes them; default its circle) places the
    graph figure's nodes.
    The folder is created when missing. It follows the folder rule of
    :mod:`lagcons._io`: in a folder lagcons did not write (no manifest) that
    is not empty, nothing is written unless ``force=True`` (then only files of
    the same names are replaced); the figures are drawn first and move into
    place together.
    """
    from .._io import OutputFolder

    _check(trajectory)
    folder = OutputFolder(out_dir, force=force)

    def graphs(traj: Trajectory) -> Figure:
        return plot_graphs(traj, base_placements=base_placements)

    makers: dict[str, Callable[[Trajectory], Figure]] = dict(
        zip(RUN_FIGURES, (graphs, plot_positions, plot_torques, plot_convergence))
    )
    if link is None:
        record = network_record(trajectory.settings)
        link = record.delayed or record.communication is not None
    if link:
        from .link_plot import LINK_FIGURE, plot_link

        makers[LINK_FIGURE] = plot_link

    def writer(make: Callable[[Trajectory], Figure]) -> Callable[[Path], None]:
        def write(path: Path) -> None:
            fig = make(trajectory)
            try:
                if title:
                    fig.text(0.01, 0.995, title, ha="left", va="top", fontsize=8, color="0.4")
                fig.savefig(path, dpi=_DPI)
            finally:
                plt.close(fig)

        return write

    return folder.write_files({name: writer(make) for name, make in makers.items()})
