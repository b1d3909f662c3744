"""A study's figures (matplotlib, Agg): 1-D metric vs key, 2-D stability map.

* one grid key: ``<metric>_vs_<key>.png`` for the time to consensus and the
  final consensus error: the median over the repeats with the quartiles as a band;
* two grid keys: ``stability_map.png``: a heatmap of the median time to
  consensus over the repeats, each cell annotated with it and with how many
  repeats converged; cells where a run diverged are hatched and marked
  ``diverged``, cells where no run converged within t_final marked ``n.c.``.

Other designs (no grid key, more than two, samples) get no figure.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_study_figures"]

_METRICS_1D = (
    ("time_to_consensus", "time to consensus (1e-3 rad) [s]", False),
    ("final_consensus_error", "final consensus error [rad]", True),
)


#: Units of the scenario keys a study varies, by the key's last part.
_UNITS = {
    "alpha": "1/s",
    "K": "N m s/rad",
    "Kd": "N m s/rad",
    "Kp": "N m/rad",
    "delays": "s",
    "period": "s",
    "dwell": "s",
    "min_dwell": "s",
    "max_dwell": "s",
    "dt": "s",
    "t_final": "s",
    "switch_times": "s",
}


def _axis_label(key: str) -> str:
    """A grid key as an axis label, with its unit where the key has one: 'delays [s]'."""
    unit = _UNITS.get(key.rsplit(".", 1)[-1])
    return f"{key} [{unit}]" if unit else key


def _file_key(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_")


def _save(fig: Any, path: Path) -> Path:
    from .._io import atomic_write

    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120))
    return path


def _levels(df: Any, key: str) -> list[Any]:
    """The values of ``key`` in study order (first appearance)."""
    return list(dict.fromkeys(df.sort_values("index")[key].tolist()))


def save_study_figures(df: Any, folder: str | os.PathLike[str]) -> list[Path]:
    """Draw the figures of a study table (:func:`~lagcons.study.load_study`) into ``folder``.

    Returns the paths written (each atomically); none for designs without one
    or two grid keys.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    grid = list(df.attrs.get("axes", {}).get("grid", []))
    sample = list(df.attrs.get("axes", {}).get("sample", []))
    out: list[Path] = []
    name = df.attrs.get("name") or "study"
    if sample or len(grid) not in (1, 2) or any(k not in df for k in grid):
        return out
    if len(grid) == 1:
        key = grid[0]
        levels = _levels(df, key)
        x = np.arange(len(levels), dtype=float)
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in levels)
        xpos = np.array(levels, dtype=float) if numeric else x
        for metric, label, log in _METRICS_1D:
            fig, ax = plt.subplots(figsize=(6, 4))
            med_1d: list[float] = []
            q1: list[float] = []
            q3: list[float] = []
            for v in levels:
                vals = df.loc[df[key] == v, metric].astype(float).to_numpy()
                vals = vals[np.isfinite(vals)]
                med_1d.append(float(np.median(vals)) if vals.size else math.nan)
                q1.append(float(np.quantile(vals, 0.25)) if vals.size else math.nan)
                q3.append(float(np.quantile(vals, 0.75)) if vals.size else math.nan)
            ax.fill_between(xpos, q1, q3, alpha=0.3, label="quartiles over repeats")
            ax.plot(xpos, med_1d, "o-", label="median")
            if not numeric:
                ax.set_xticks(x, [str(v) for v in levels])
            if log:
                ax.set_yscale("log")
            ax.set_xlabel(_axis_label(key))
            ax.set_ylabel(label)
            ax.set_title(f"{name}: {metric} vs {key}")
            ax.legend()
            fig.tight_layout()
            out.append(_save(fig, Path(folder) / f"{metric}_vs_{_file_key(key)}.png"))
            plt.close(fig)
        return out

    ykey, xkey = grid  # first grid key on the rows, second on the columns
    ys, xs = _levels(df, ykey), _levels(df, xkey)
    med = np.full((len(ys), len(xs)), np.nan)
    text = [["" for _ in xs] for _ in ys]
    diverged = np.zeros_like(med, dtype=bool)
    for a, yv in enumerate(ys):
        for b, xv in enumerate(xs):
            cell = df[(df[ykey] == yv) & (df[xkey] == xv)]
            n = len(cell)
            ttc = cell["time_to_consensus"].astype(float).to_numpy()
            conv = int(np.isfinite(ttc).sum())
            div = int((cell["diverged"].astype(bool) | (cell["status"] != "ok")).sum())
            diverged[a, b] = div > 0
            if conv:
                med[a, b] = float(np.median(ttc[np.isfinite(ttc)]))
            if conv == n and n:
                text[a][b] = f"{med[a, b]:.1f} s"
            elif conv:
                text[a][b] = f"{med[a, b]:.1f} s\n{conv}/{n} conv."
            else:
                text[a][b] = "n.c."
            if div:
                text[a][b] += f"\n{div}/{n} diverged" if div < n else "\ndiverged"
    fig, ax = plt.subplots(figsize=(1.6 * len(xs) + 2.5, 0.9 * len(ys) + 2.0))
    cmap = plt.get_cmap("viridis").with_extremes(bad="lightgray")
    im = ax.imshow(np.ma.masked_invalid(med), cmap=cmap, aspect="auto", origin="lower")
    for a in range(len(ys)):
        for b in range(len(xs)):
            if diverged[a, b]:
                ax.add_patch(
                    plt.Rectangle(
                        (b - 0.5, a - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="red", lw=0
                    )
                )
            ax.text(
                b,
                a,
                text[a][b],
                ha="center",
                va="center",
                fontsize=7,
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.75, "lw": 0},
            )
    ax.set_xticks(range(len(xs)), [str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [str(v) for v in ys])
    ax.set_xlabel(_axis_label(xkey))
    ax.set_ylabel(_axis_label(ykey))
    ax.set_title(
        f"{name}: median time to consensus (1e-3 rad)\n"
        "gray n.c.: no repeat converged within t_final; red hatch: a run diverged or failed",
        fontsize=9,
    )
    fig.colorbar(im, ax=ax, label="median time to consensus [s]")
    fig.tight_layout()
    out.append(_save(fig, Path(folder) / "stability_map.png"))
    plt.close(fig)
    return out
