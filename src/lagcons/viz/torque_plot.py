"""The torque figure of a run (the paper's Figs. 5 and 6): small multiples, one row per
robot with both joints and shared axes, beside a zoom on the first ``ZOOM`` s with every
graph switch drawn."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.lines import Line2D

from ._plot_common import (
    JOINT_STYLES,
    ZOOM,
    Figure,
    check_trajectory,
    fleet_colours,
    horizon_note,
    horizon_samples,
    is_dark,
    plt,
    run_label,
    switch_instants,
)

if TYPE_CHECKING:
    from ..sim.trajectory import Trajectory

__all__ = ["plot_torques"]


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
    check_trajectory(trajectory)
    note = horizon_note(trajectory, horizon_samples(trajectory))
    end = horizon_samples(trajectory)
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
    colours = fleet_colours(n)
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
                style = JOINT_STYLES[c % len(JOINT_STYLES)]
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
                color=colours[i] if is_dark(colours[i]) else "black",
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
    joints = [Line2D([], [], color="0.2", ls=JOINT_STYLES[c % 4], lw=1.2) for c in range(m)]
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
        f"({run_label(trajectory)}{note}; {switches.size} switches)",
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
