"""What the run figures share (the one place lagcons chooses matplotlib's backend): the
robots' colours and their key, the checks of a trajectory, the drawn horizon, the
per-coordinate panels and the run's label. Private to :mod:`lagcons.viz`; the figures
are :mod:`lagcons.viz.plots`."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import matplotlib

if "ipykernel" not in sys.modules:  # a notebook keeps its inline backend: figures show there
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from ..errors import InvalidArgumentError  # noqa: E402
from ..network.record import network_record  # noqa: E402
from .palette import robot_colours_hex  # noqa: E402

if TYPE_CHECKING:
    from ..sim.trajectory import Trajectory

DPI = 150
"""The run figures' resolution [dots per inch]."""
PAPER_HORIZON = 20.0
"""[s]: the paper's simulations last 20 s; positions and torques are drawn over it."""
ZOOM = 1.0
"""[s]: the torque figure's zoom panels show the first ``ZOOM`` s, every switch marked."""
LEGEND_MAX = 10
"""Robots up to which a figure lists them in a legend; beyond, a colour bar of the index."""
LEADER_COLOUR = "#222222"
"""The leader's colour in the figures (its vertex, its dashed coordinates), as on the page."""
JOINT_STYLES = ("-", "--", ":", "-.")


def fleet_colours(n: int) -> list[str]:
    return robot_colours_hex(n)


def robot_key(fig: Any, n: int, names: Sequence[str], *, where: Any) -> None:
    """Which colour is which robot: a legend (n <= LEGEND_MAX) or a colour bar of the index."""
    if n <= LEGEND_MAX:
        colours = fleet_colours(n)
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

    cmap = ListedColormap(fleet_colours(n))
    # beside the panel, inside the figure's margin: the panels keep their widths
    cax = where.inset_axes((1.015, 0.0, 0.025, 1.0))
    bar = fig.colorbar(ScalarMappable(Normalize(-0.5, n - 0.5), cmap), cax=cax)
    bar.set_label(f"robot $i$ (0-{n - 1}, colour by index)", fontsize=8)
    bar.set_ticks(thinned(n))
    bar.ax.tick_params(labelsize=7)


def thinned(n: int, most: int = 8) -> list[int]:
    """At most ``most`` evenly spread robot indices, 0 and n - 1 included."""
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, min(n, most))})


def is_dark(colour: str) -> bool:
    """Whether white text reads on ``colour`` ('#rrggbb'): its luminance below 0.45."""
    r, g, b = (int(colour[k : k + 2], 16) / 255 for k in (1, 3, 5))
    return 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.45


def check_trajectory(trajectory: Trajectory) -> None:
    q = np.asarray(getattr(trajectory, "q", None))
    if q.ndim != 3 or q.shape[0] < 2:
        raise InvalidArgumentError(
            f"trajectory.q has shape {q.shape}",
            value=q.shape,
            valid="(T, n, m) with T >= 2 recorded instants",
        )


def horizon_samples(trajectory: Trajectory) -> int:
    """Number of recorded instants within the paper's horizon (all of a shorter run)."""
    t = np.asarray(trajectory.t)
    return int(np.searchsorted(t, PAPER_HORIZON + 1e-9, side="right"))


def switch_instants(trajectory: Trajectory) -> np.ndarray:
    """The recorded instants [s] at which the active graph changes, shape (S,)."""
    t = np.asarray(trajectory.t)
    g = np.asarray(trajectory.graph_index)
    return t[1:][g[1:] != g[:-1]]


def horizon_note(trajectory: Trajectory, shown: int) -> str:
    t = np.asarray(trajectory.t)
    if shown >= t.size:
        return ""
    return f"; the paper's first {PAPER_HORIZON:g} s of a {t[-1]:g} s run"


def per_joint_figure(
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
    end = horizon_samples(trajectory)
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
    colours = fleet_colours(n)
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
    robot_key(fig, n, list(trajectory.robot_names), where=axes[0, 0])
    return fig


def wrapped_label(label: str, width: int) -> str:
    """`` (label)`` after a title, on a line of its own when longer than ``width``."""
    return f"\n({label})" if len(label) > width else f" ({label})"


def run_label(trajectory: Trajectory) -> str:
    return network_record(trajectory.settings).label()


def decade_ticks(ax: Any, axis: str = "y") -> None:
    """A labelled tick at every decade of a log axis (minor ticks in between)."""
    from matplotlib.ticker import LogLocator

    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_locator(LogLocator(base=10.0, numticks=100))
    # minor ticks between the decades; matplotlib labels them only on a short axis
    target.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10)), numticks=100))
