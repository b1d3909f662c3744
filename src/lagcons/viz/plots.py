"""Figures of a run, as in the paper (matplotlib is imported by these figure modules only:
this one, ``graph_plot``, ``torque_plot``, ``link_plot``, their shared ``_plot_common``,
and the study figures).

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
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..network.record import network_record
from ..sim.objective import agreement_coordinates, time_below
from ._plot_common import (
    DPI,
    LEADER_COLOUR,
    LEGEND_MAX,
    PAPER_HORIZON,
    ZOOM,
    Figure,
    check_trajectory,
    decade_ticks,
    fleet_colours,
    horizon_note,
    horizon_samples,
    per_joint_figure,
    plt,
    robot_key,
    run_label,
    switch_instants,
    wrapped_label,
)
from .graph_plot import node_positions, plot_graphs
from .torque_plot import plot_torques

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
    check_trajectory(trajectory)
    note = horizon_note(trajectory, horizon_samples(trajectory))
    if trajectory.agreement_space == "task" or "leader" in trajectory.outputs:
        return _agreed_positions(trajectory, note)
    return per_joint_figure(
        trajectory,
        np.asarray(trajectory.q),
        "q",
        "Joint positions, one panel per coordinate"
        + wrapped_label(run_label(trajectory) + note, 50),
        "rad",
    )


def _agreed_positions(trajectory: Trajectory, note: str) -> Figure:
    """What the law agrees on (q_i - b_i, or p_i - d_i [m]) per coordinate, and the leader."""
    task = trajectory.agreement_space == "task"
    x = agreement_coordinates(trajectory)
    what = "Frame positions $p_i - d_i$" if task else "Joint positions $q_i - b_i$"
    fig = per_joint_figure(
        trajectory,
        x,
        "p" if task else "q",
        f"{what}, one panel per coordinate" + wrapped_label(run_label(trajectory) + note, 50),
        trajectory.error_unit,
    )
    if "leader" in trajectory.outputs:
        end = horizon_samples(trajectory)
        lead = np.asarray(trajectory.outputs["leader"])[:end, 0]
        t = np.asarray(trajectory.t)[:end]
        for c, ax in enumerate(fig.axes[: lead.shape[1]]):
            ax.plot(t, lead[:, c], color=LEADER_COLOUR, lw=1.2, ls="--", label="leader")
        fig.axes[0].legend(loc="upper right", fontsize=7)
    if task:
        for c, ax in enumerate(fig.axes[:3]):
            ax.set_ylabel(f"${'xyz'[c]}$ of $p_i - d_i$ [m]")
    return fig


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
    check_trajectory(trajectory)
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
        f"Consensus error, switching signal, {last}{wrapped_label(run_label(trajectory), 40)}",
        fontsize=11,
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    _draw_graph_shares(axes[1], t, g, k_graphs)
    ax = axes[2]
    colours = fleet_colours(n)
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
        robot_key(fig, n, list(trajectory.robot_names), where=axes[2])
    return fig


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

    check_trajectory(trajectory)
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
                fig.savefig(path, dpi=DPI)
            finally:
                plt.close(fig)

        return write

    return folder.write_files({name: writer(make) for name, make in makers.items()})
