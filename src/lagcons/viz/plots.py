"""Figures of a run, as in the paper (the only lagcons module that imports matplotlib).

Every function takes a :class:`~lagcons.Trajectory` (only its recorded arrays
are read), draws one figure with matplotlib's Agg backend (no display needed)
and returns the ``Figure``; :func:`save_run_figures` writes them all as PNG.

Robots are numbered from 0 in every figure, as everywhere in lagcons (the
paper's robot k is robot k - 1 here). An arrow j -> i means robot i receives
from robot j (j is in N_i, w_ij > 0).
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
    "RUN_FIGURES",
]

RUN_FIGURES = ("graphs.png", "positions.png", "torques.png", "convergence.png")
"""The files :func:`save_run_figures` writes."""

_DPI = 150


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


def _per_joint(
    trajectory: Trajectory, values: np.ndarray, ylabel: str, title: str, unit: str
) -> Figure:
    t = np.asarray(trajectory.t)
    n, m = values.shape[1], values.shape[2]
    fig, axes = plt.subplots(m, 1, figsize=(7.0, 1.0 + 2.1 * m), sharex=True, squeeze=False)
    colours = _colours(n)
    names = list(trajectory.robot_names)
    for c in range(m):
        ax = axes[c, 0]
        for i in range(n):
            ax.plot(t, values[:, i, c], color=colours[i], lw=1.1, label=f"{i}: {names[i]}")
        ax.set_ylabel(f"${ylabel}_{{i,{c + 1}}}$ [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(
        loc="upper right", fontsize=8, ncol=min(n, 3), title="robot i", title_fontsize=8
    )
    axes[0, 0].set_title(title, fontsize=11)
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
        return f"delays T_ij = {positive[0]:g} s"
    return f"delays {positive.min():g} to {positive.max():g} s"


def plot_positions(trajectory: Trajectory) -> Figure:
    """Joint positions per coordinate, every robot (the paper's Figs. 3, 4; with delays 7, 8)."""
    _check(trajectory)
    return _per_joint(
        trajectory,
        np.asarray(trajectory.q),
        "q",
        f"Joint positions, one panel per coordinate ({_run_label(trajectory)})",
        "rad",
    )


def plot_torques(trajectory: Trajectory) -> Figure:
    """Control torques per coordinate, every robot (the paper's Figs. 5, 6)."""
    _check(trajectory)
    return _per_joint(
        trajectory,
        np.asarray(trajectory.tau),
        "\\tau",
        f"Control torques: the kinks are the graph switching ({_run_label(trajectory)})",
        "N m",
    )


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
    ax.axhline(1e-3, color="tab:red", lw=0.8, ls="--", label="1e-3")
    ttc = trajectory.time_to_consensus(1e-3)
    if ttc is not None:
        ax.axvline(ttc, color="tab:red", lw=0.8, ls=":", label=f"below 1e-3 from t = {ttc:.2f} s")
    ax.set_ylabel("max$_{i,j,k}$ |q$_{i,k}$ - q$_{j,k}$| [rad]")
    last = "V_i" if adaptive else "speeds"
    ax.set_title(
        f"Consensus error, switching signal, {last} ({_run_label(trajectory)})", fontsize=11
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax = axes[1]
    ax.step(t, g + 1, where="post", color="tab:blue", lw=0.6)
    ax.set_yticks(range(1, k_graphs + 1))
    ax.set_yticklabels([f"$G_{{{k + 1}}}$" for k in range(k_graphs)])
    ax.set_ylim(0.5, k_graphs + 0.5)
    ax.set_ylabel("graph")
    ax.set_title("active graph $\\sigma(t)$", fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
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
                " (non-increasing: Theorem 1)"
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
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", fontsize=8, ncol=min(n, 6), title="robot i", title_fontsize=8)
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
