"""Figures of a run, as in the paper (the only lagcons module that imports matplotlib).

Every function takes a :class:`~lagcons.Trajectory` (only its recorded arrays
are read), draws one figure with matplotlib's Agg backend (no display needed)
and returns the ``Figure``; :func:`save_run_figures` writes them all as PNG.

Robots are numbered from 0 in every figure, as everywhere in lagcons (the
paper's robot k is robot k - 1 here); graphs are named G_1 ... G_K as in the
paper's Fig. 1 (G_k is graph index k - 1). An arrow j -> i means robot i
receives from robot j (j is in N_i, w_ij > 0).

The paper's Figs. 3-8 (positions, torques) are drawn over the paper's horizon,
the first :data:`PAPER_HORIZON` s of a run; the convergence figure (beyond the
paper) over the whole run. Switch instants are the recorded instants at which
``graph_index`` changes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch  # noqa: E402

from ..errors import InvalidArgumentError  # noqa: E402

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
]

RUN_FIGURES = ("graphs.png", "positions.png", "torques.png", "convergence.png")
"""The files :func:`save_run_figures` writes."""

_DPI = 150
PAPER_HORIZON = 20.0
"""[s]: the paper's simulations last 20 s; positions and torques are drawn over it."""
ZOOM = 1.0
"""[s]: the torque figure's zoom panels show the first ``ZOOM`` s, every switch marked."""


def _colours(n: int) -> list[Any]:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _draw_digraph(ax: Any, adjacency: np.ndarray, title: str, colours: Sequence[Any]) -> None:
    """Vertices on a circle (robot 0 at the top, clockwise), arrows j -> i for w_ij > 0."""
    n = adjacency.shape[0]
    angles = np.pi / 2 - 2 * np.pi * np.arange(n) / n
    xy = np.column_stack([np.cos(angles), np.sin(angles)])
    radius = 0.16
    for i, j in zip(*np.nonzero(adjacency)):
        both = adjacency[j, i] > 0  # a pair of opposite edges: bend them apart
        ax.add_patch(
            FancyArrowPatch(
                xy[j],
                xy[i],
                arrowstyle="-|>",
                mutation_scale=14,
                lw=1.3,
                color="0.15",
                shrinkA=radius * 72 * 1.05,
                shrinkB=radius * 72 * 1.05,
                connectionstyle=f"arc3,rad={0.18 if both else 0.0}",
                zorder=1,
            )
        )
    for k in range(n):
        ax.add_patch(Circle(xy[k], radius, facecolor=colours[k], edgecolor="black", zorder=2))
        ax.text(*xy[k], str(k), ha="center", va="center", fontsize=11, color="white", zorder=3)
    ax.set_title(title, fontsize=11)
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.3, 1.3)
    ax.set_aspect("equal")
    ax.axis("off")


def _check(trajectory: Trajectory) -> None:
    q = np.asarray(getattr(trajectory, "q", None))
    if q.ndim != 3 or q.shape[0] < 2:
        raise InvalidArgumentError(
            f"trajectory.q has shape {q.shape}",
            value=q.shape,
            valid="(T, n, m) with T >= 2 recorded instants",
        )


def plot_graphs(trajectory: Trajectory) -> Figure:
    """The possible interaction graphs (the paper's Fig. 1) and their union (Fig. 2)."""
    adj = np.asarray(trajectory.graph_adjacency)
    k_graphs, n = adj.shape[0], adj.shape[1]
    cols = k_graphs + 1 if k_graphs > 1 else 1
    fig, axes = plt.subplots(1, cols, figsize=(2.9 * cols, 3.4), squeeze=False)
    colours = _colours(n)
    for k in range(k_graphs):
        _draw_digraph(axes[0, k], adj[k], f"$G_{{{k + 1}}}$", colours)
    if k_graphs > 1:
        _draw_digraph(axes[0, -1], (adj > 0).any(axis=0).astype(float), "union", colours)
    fig.suptitle(
        "Interaction graphs: an arrow j \u2192 i means robot i receives from robot j\n"
        "(robots numbered 0\u2013" + f"{n - 1}; the paper's robot k is robot k\u22121 here)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.86))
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
    *,
    zoom: bool = False,
) -> Figure:
    """One row per joint over the paper's horizon; with ``zoom``, a panel on [0, ZOOM] s.

    Every axes is labelled (``ax.get_label()``): ``"joint c"`` for the main panel of
    joint c (1-based, as the paper's q_{i,c}) and ``"zoom joint c"`` for its zoom.
    """
    end = _horizon(trajectory)
    t = np.asarray(trajectory.t)[:end]
    values = values[:end]
    n, m = values.shape[1], values.shape[2]
    switches = switch_instants(trajectory)
    switches = switches[switches <= t[-1]]
    cols, ratios = (2, [3.2, 1.0]) if zoom else (1, [1.0])
    fig, axes = plt.subplots(
        m,
        cols,
        figsize=(7.0 + 2.4 * (cols - 1), 1.0 + 2.1 * m),
        squeeze=False,
        gridspec_kw={"width_ratios": ratios},
    )
    colours = _colours(n)
    names = list(trajectory.robot_names)
    for c in range(m):
        ax = axes[c, 0]
        ax.set_label(f"joint {c + 1}")
        for i in range(n):
            ax.plot(t, values[:, i, c], color=colours[i], lw=1.1, label=f"{i}: {names[i]}")
        ax.set_ylabel(f"${ylabel}_{{i,{c + 1}}}$ [{unit}]")
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
        if zoom:
            # the switch instants as a rug along the top edge (x in data, y in axes units)
            ax.plot(
                switches,
                np.full(switches.shape, 0.985),
                "|",
                color="0.35",
                ms=5,
                mew=0.6,
                transform=ax.get_xaxis_transform(),
                label="_switches",
            )
            zax = axes[c, 1]
            zax.set_label(f"zoom joint {c + 1}")
            near = t <= ZOOM + 1e-9
            for i in range(n):
                zax.plot(t[near], values[near, i, c], color=colours[i], lw=1.0)
            for sw in switches[switches <= ZOOM]:
                zax.axvline(sw, color="0.55", lw=0.6, ls="-", zorder=0)
            zax.set_xlim(0.0, min(ZOOM, float(t[-1])))
            zax.grid(True, axis="y", alpha=0.3)
            if c == 0:
                zax.set_title(f"first {min(ZOOM, float(t[-1])):g} s: switches (grey)", fontsize=9)
    axes[-1, 0].set_xlabel("$t$ [s]")
    if zoom:
        axes[-1, 1].set_xlabel("$t$ [s]")
    axes[0, 0].legend(
        loc="upper right", fontsize=8, ncol=min(n, 3), title="robot $i$", title_fontsize=8
    )
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def _run_label(trajectory: Trajectory) -> str:
    delays = trajectory.settings.get("delays")
    if delays is None:
        return "no delay"
    d = np.asarray(delays, dtype=float)
    positive = d[d > 0]
    if positive.size == 0:
        return "no delay"
    if np.allclose(positive, positive[0]):
        return f"delays $T_{{ij}}$ = {positive[0]:g} s"
    return f"delays $T_{{ij}}$ from {positive.min():g} to {positive.max():g} s"


def _has_delays(trajectory: Trajectory) -> bool:
    delays = trajectory.settings.get("delays")
    return delays is not None and bool(np.any(np.asarray(delays, dtype=float) > 0))


def theorem(trajectory: Trajectory) -> str:
    """The paper's theorem that covers a run of its controller.

    Theorem 1: switching graphs, no delay; Theorem 2: delays on a fixed graph;
    Theorem 3: delays and switching. (A fixed graph without delay is a case of
    Theorem 1.)
    """
    switching = np.unique(np.asarray(trajectory.graph_index)).size > 1
    if not _has_delays(trajectory):
        return "Theorem 1"
    return "Theorem 3" if switching else "Theorem 2"


def plot_positions(trajectory: Trajectory) -> Figure:
    """Joint positions per coordinate, every robot (the paper's Figs. 3, 4; with delays 7, 8)."""
    _check(trajectory)
    note = _horizon_note(trajectory, _horizon(trajectory))
    return _per_joint(
        trajectory,
        np.asarray(trajectory.q),
        "q",
        f"Joint positions, one panel per coordinate ({_run_label(trajectory)}{note})",
        "rad",
    )


def plot_torques(trajectory: Trajectory) -> Figure:
    """Control torques per coordinate, every robot (the paper's Figs. 5, 6).

    The torques jump at each graph switch: ticks along each panel's top edge
    mark the switch instants, and a zoom panel per joint shows the first
    :data:`ZOOM` s with every switch drawn as a grey line.
    """
    _check(trajectory)
    note = _horizon_note(trajectory, _horizon(trajectory))
    return _per_joint(
        trajectory,
        np.asarray(trajectory.tau),
        "\\tau",
        "Control torques: they jump at each graph switch (ticks on top)\n"
        f"({_run_label(trajectory)}{note})",
        "N m",
        zoom=True,
    )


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
    err = np.asarray(trajectory.consensus_error())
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
    ax.semilogy(t, np.maximum(err, 1e-16), color="black", lw=1.2)
    ax.axhline(1e-3, color="tab:red", lw=0.8, ls="--", label="$10^{-3}$ rad")
    ttc = trajectory.time_to_consensus(1e-3)
    if ttc is not None:
        ax.axvline(
            ttc, color="tab:red", lw=0.8, ls=":", label=f"below $10^{{-3}}$ from $t$ = {ttc:.2f} s"
        )
    ax.set_ylabel("$\\max_{i,j,k} |q_{i,k} - q_{j,k}|$ [rad]")
    ax.set_xlim(t[0], t[-1])
    last = "$V_i$" if adaptive else "speeds"
    ax.set_title(
        f"Consensus error, switching signal, {last} ({_run_label(trajectory)})", fontsize=11
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    _draw_graph_shares(axes[1], t, g, k_graphs)
    ax = axes[2]
    colours = _colours(n)
    for i in range(n):
        if adaptive:
            ax.semilogy(t, np.maximum(V[:, i], 1e-16), color=colours[i], lw=1.1, label=str(i))
        else:
            ax.plot(t, V[:, i], color=colours[i], lw=1.1, label=str(i))
    if adaptive:
        ax.set_ylabel("$V_i$")
        ax.set_title(
            "$V_i = s_i^T M_i s_i / 2 + \\tilde\\theta_i^T \\Gamma_i^{-1} \\tilde\\theta_i / 2$"
            + (
                f" (non-increasing: {theorem(trajectory)})"
                if trajectory.controller_kind == "dynamic_feedback"
                else ""
            ),
            fontsize=10,
        )
    else:
        ax.set_ylabel("$|v_i|$ [rad/s]")
        ax.set_title(
            f"speeds $|v_i|$ (the {trajectory.controller_kind} controller has no Lyapunov record)",
            fontsize=10,
        )
    ax.set_xlabel("$t$ [s]")
    ax.legend(loc="upper right", fontsize=8, ncol=min(n, 6), title="robot $i$", title_fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def save_run_figures(
    trajectory: Trajectory,
    out_dir: str | os.PathLike[str],
    *,
    title: str | None = None,
    force: bool = False,
) -> list[Path]:
    """Write :data:`RUN_FIGURES` (PNG, 150 dpi) into the folder ``out_dir``; return their paths.

    ``title``, when given, is added above each figure (the scenario's name).
    The folder is created when missing. It follows the folder rule of
    :mod:`lagcons._io`: in a folder lagcons did not write (no manifest) that
    is not empty, nothing is written unless ``force=True`` (then only files of
    the same names are replaced); the figures are drawn first and move into
    place together.
    """
    from .._io import OutputFolder

    _check(trajectory)
    folder = OutputFolder(out_dir, force=force)
    makers = (plot_graphs, plot_positions, plot_torques, plot_convergence)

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

    return folder.write_files({name: writer(make) for name, make in zip(RUN_FIGURES, makers)})
