"""A study's figures (matplotlib, Agg): 1-D metric vs key, 2-D stability map.

Times to consensus are censored data (a run that did not reach 1e-3 rad by its
horizon T took longer than T): every figure shows their Kaplan-Meier median and
quartiles (:func:`lagcons.study.table.cell_statistics`), never the median of the
runs that converged, and says where only a lower bound (">= T") is known.

* one grid key: ``time_to_consensus_vs_<key>.png`` (median and quartiles; a
  median known only as a lower bound is an open triangle at it),
  ``final_consensus_error_vs_<key>.png`` and ``peak_torque_max_vs_<key>.png``
  (median and quartiles over the runs that finished);
* two grid keys: ``stability_map.png``: beside each other, the median time to
  consensus and the median peak torque per cell, each cell with its quartiles
  and its run count; the time's colour scale runs from 0 to the horizon (a
  cell not reached by half its runs is at the top, marked ">="), the torque's
  from 0 to the largest median, both stated on their colour bars; cells where
  a run failed or diverged are hatched in red and say how many.

Other designs (no grid key, more than two, samples) get no figure.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_study_figures", "map_cells", "draw_map", "MapCells"]

#: the 1-D figures beside the time to consensus: (metric, axis label, log scale)
_METRICS_1D = (
    ("final_consensus_error", "final consensus error [rad]", True),
    ("peak_torque_max", "peak torque (max over robots) [N m]", False),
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


def _top(*candidates: Any) -> float:
    """The largest finite value of the first candidate that has one (1.0 when none does)."""
    for values in candidates:
        v = np.asarray(values, dtype=float)
        if np.isfinite(v).any():
            return float(np.nanmax(v))
    return 1.0


def _cells(df: Any, keys: list[str]) -> Any:
    from .table import cell_statistics

    return cell_statistics(df, keys)


def _spread(row: Any) -> str:
    """``"[15.0, 22.1]"`` (the quartiles of the time), with ">=" where only a bound is known."""
    q1 = f"{row.q1_time:.1f}" if row.q1_known else f">={row.q1_time:.0f}"
    q3 = f"{row.q3_time:.1f}" if row.q3_known else f">={row.q3_time:.0f}"
    return f"[{q1}, {q3}]"


def _figures_1d(df: Any, key: str, folder: Path, name: str, plt: Any) -> list[Path]:
    from ..viz.plots import decade_ticks

    cells = _cells(df, [key])
    levels = list(cells[key])
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in levels)
    x = np.array(levels, dtype=float) if numeric else np.arange(len(levels), dtype=float)
    out = []
    # the time: Kaplan-Meier median and quartiles; a lower bound drawn open, at the bound
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    med = cells["median_time"].to_numpy(float)
    known = cells["median_known"].to_numpy(bool)
    ax.fill_between(
        x,
        cells["q1_time"].to_numpy(float),
        cells["q3_time"].to_numpy(float),
        alpha=0.3,
        label="quartiles (Kaplan-Meier)",
    )
    ax.plot(x, med, "-", color="tab:blue", lw=1.0)
    ax.plot(x[known], med[known], "o", color="tab:blue", label="median (Kaplan-Meier)")
    if (~known).any():
        ax.plot(
            x[~known],
            med[~known],
            "^",
            mfc="white",
            color="tab:blue",
            ms=8,
            label="median >= this (not reached by half the runs)",
        )
    horizons = cells["horizon"].to_numpy(float)
    horizon = _top(horizons) if np.isfinite(horizons).any() else math.nan
    if math.isfinite(horizon):
        ax.axhline(horizon, color="0.4", lw=0.8, ls="--", label=f"horizon {horizon:g} s")
    for xv, row in zip(x, cells.itertuples(index=False)):
        notes = [f"{row.censored} > {row.horizon:g} s"] if row.censored else []
        notes += [f"{row.failed} failed"] if row.failed else []
        if notes:
            ax.annotate(
                ", ".join(notes),
                (xv, row.median_time),
                textcoords="offset points",
                xytext=(0, 9),
                ha="center",
                fontsize=7,
                color="tab:red",
            )
    ax.set_ylim(0.0, _top(horizons, med) * 1.08)
    _label_1d(ax, cells, x, levels, numeric, key)
    ax.set_ylabel("time to consensus (1e-3 rad) [s]")
    ax.set_title(
        f"{name}: time to consensus vs {key}\n"
        "runs that did not reach it by the horizon count as longer",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.append(_save(fig, folder / f"time_to_consensus_vs_{_file_key(key)}.png"))
    plt.close(fig)
    for metric, label, log in _METRICS_1D:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        stats = []
        for v in levels:
            cell = df[(df[key] == v) & df["status"].eq("ok")]
            vals = cell[metric].astype(float).to_numpy()
            vals = vals[np.isfinite(vals)]
            stats.append(np.quantile(vals, [0.25, 0.5, 0.75]) if vals.size else [math.nan] * 3)
        q = np.array(stats, dtype=float).reshape(-1, 3)
        ax.fill_between(x, q[:, 0], q[:, 2], alpha=0.3, label="quartiles over the runs")
        ax.plot(x, q[:, 1], "o-", label="median")
        if log:
            ax.set_yscale("log")
            decade_ticks(ax)
        else:
            ax.set_ylim(0.0, _top(q[:, 2]) * 1.08)
        _label_1d(ax, cells, x, levels, numeric, key)
        ax.set_ylabel(label)
        ax.set_title(f"{name}: {metric} vs {key}", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        out.append(_save(fig, folder / f"{metric}_vs_{_file_key(key)}.png"))
        plt.close(fig)
    return out


def _label_1d(ax: Any, cells: Any, x: np.ndarray, levels: list, numeric: bool, key: str) -> None:
    if not numeric:
        ax.set_xticks(x, [str(v) for v in levels])
    ax.set_xlabel(_axis_label(key) + "; runs per point: " + _counts(cells["runs"]))
    ax.grid(True, which="both", alpha=0.3)


def _counts(runs: Any) -> str:
    values = sorted({int(r) for r in runs})
    return str(values[0]) if len(values) == 1 else f"{values[0]}-{values[-1]}"


@dataclass
class MapCells:
    """The cells of a two-key study table, as a map draws them (rows: ``ykey``)."""

    ys: list[Any]
    xs: list[Any]
    median: np.ndarray  # median time to consensus [s] (Kaplan-Meier; nan: no finished run)
    peak: np.ndarray  # median peak torque [N m]
    bound: np.ndarray  # the median is only a lower bound (censored)
    failed: np.ndarray  # runs that failed or diverged
    time_text: list[list[str]]
    peak_text: list[list[str]]
    horizon: float
    known: bool  # some run finished (the time scale has a top)


def map_cells(df: Any, ykey: str, xkey: str) -> MapCells:
    """Read a study table's cells over ``ykey`` x ``xkey`` (:func:`cell_statistics`)."""
    cells = _cells(df, [ykey, xkey])
    ys, xs = _levels(df, ykey), _levels(df, xkey)
    shape = (len(ys), len(xs))
    med = np.full(shape, np.nan)
    peak = np.full(shape, np.nan)
    bound = np.zeros(shape, dtype=bool)
    failed = np.zeros(shape, dtype=int)
    t_text = [["" for _ in xs] for _ in ys]
    p_text = [["" for _ in xs] for _ in ys]
    for row in cells.itertuples(index=False):
        a, b = ys.index(row[0]), xs.index(row[1])
        med[a, b], peak[a, b] = row.median_time, row.peak_torque_median
        bound[a, b] = not row.median_known and row.runs > row.failed
        failed[a, b] = row.failed
        ok = row.runs - row.failed
        runs = f"{row.runs} runs" + (
            f", {row.censored} > {row.horizon:g} s" if row.censored else ""
        )
        if ok:
            med_text = (
                f"{row.median_time:.1f} s" if row.median_known else f">= {row.median_time:g} s"
            )
            t_text[a][b] = f"{med_text}\n{_spread(row)}\n{runs}"
            p_text[a][b] = (
                f"{row.peak_torque_median:.3g} N m\n"
                f"[{row.peak_torque_q1:.3g}, {row.peak_torque_q3:.3g}]"
            )
        if row.failed:
            what = f"{row.failed}/{row.runs} failed" if row.failed < row.runs else "all failed"
            t_text[a][b] = (t_text[a][b] + "\n" if t_text[a][b] else "") + what
            p_text[a][b] = (p_text[a][b] + "\n" if p_text[a][b] else "") + what
    known = bool(np.isfinite(cells["horizon"].to_numpy(float)).any())
    horizon = _top(cells["horizon"].to_numpy(float), med)
    return MapCells(ys, xs, med, peak, bound, failed, t_text, p_text, horizon, known)


def draw_map(
    fig: Any,
    ax: Any,
    m: MapCells,
    ykey: str,
    xkey: str,
    *,
    torque: bool = False,
    title: str | None = None,
    fontsize: float = 7.5,
) -> None:
    """One panel of a stability map on ``ax``: the median time to consensus (or, with
    ``torque``, the median peak torque), each cell labelled; red hatch where a run failed
    or diverged, white hatch where the median is only a lower bound."""
    import matplotlib.pyplot as plt

    if torque:
        values, text, cmap_name, top = m.peak, m.peak_text, "magma", _top(m.peak)
        bar_label = "median peak torque [N m] (max over robots)\nscale: from 0"
        title = title or "median peak torque [quartiles]"
    else:
        values, text, cmap_name, top = m.median, m.time_text, "viridis", m.horizon
        scale = f"0 to the horizon {m.horizon:g} s" if m.known else "none: no run finished"
        bar_label = f"median time to 1e-3 rad [s] (Kaplan-Meier)\nscale: {scale}"
        title = title or "median time to consensus (1e-3 rad) [quartiles], runs"
    cmap = plt.get_cmap(cmap_name).with_extremes(bad="lightgray")
    im = ax.imshow(
        np.ma.masked_invalid(values), cmap=cmap, aspect="auto", origin="lower", vmin=0.0, vmax=top
    )
    for a in range(len(m.ys)):
        for b in range(len(m.xs)):
            if m.failed[a, b]:
                ax.add_patch(
                    plt.Rectangle(
                        (b - 0.5, a - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="red", lw=0
                    )
                )
            if not torque and m.bound[a, b]:
                ax.add_patch(
                    plt.Rectangle(
                        (b - 0.5, a - 0.5), 1, 1, fill=False, hatch="//", edgecolor="white", lw=0
                    )
                )
            ax.text(
                b,
                a,
                text[a][b],
                ha="center",
                va="center",
                fontsize=fontsize,
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.8, "lw": 0},
            )
    ax.set_xticks(range(len(m.xs)), [str(v) for v in m.xs])
    ax.set_yticks(range(len(m.ys)), [str(v) for v in m.ys])
    ax.set_xlabel(_axis_label(xkey))
    ax.set_ylabel(_axis_label(ykey))
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label=bar_label, fraction=0.05, pad=0.02)


def _stability_map(df: Any, ykey: str, xkey: str, folder: Path, name: str, plt: Any) -> Path:
    m = map_cells(df, ykey, xkey)
    width = max(1.7 * len(m.xs) + 2.4, 5.5)
    fig, axes = plt.subplots(1, 2, figsize=(2 * width, 1.15 * len(m.ys) + 2.4))
    draw_map(fig, axes[0], m, ykey, xkey)
    draw_map(fig, axes[1], m, ykey, xkey, torque=True)
    fig.suptitle(
        f"{name}: runs that did not reach 1e-3 rad by the horizon count as longer\n"
        "white hatch: the median is only a lower bound; red hatch: a run failed or diverged",
        fontsize=9,
    )
    fig.tight_layout()
    path = _save(fig, folder / "stability_map.png")
    plt.close(fig)
    return path


def has_figures(grid: list[str], sample: list[str]) -> bool:
    """Whether a study design has figures: one or two grid keys and no random sample."""
    return not sample and len(grid) in (1, 2)


def save_study_figures(df: Any, folder: str | os.PathLike[str]) -> list[Path]:
    """Draw the figures of a study table (:func:`~lagcons.study.load_study`) into ``folder``.

    Returns the paths written (each atomically); none for designs without one
    or two grid keys.
    """
    grid = list(df.attrs.get("axes", {}).get("grid", []))
    sample = list(df.attrs.get("axes", {}).get("sample", []))
    name = df.attrs.get("name") or "study"
    if not has_figures(grid, sample) or any(k not in df for k in grid):
        return []  # before matplotlib's import (0.5 s): a study without figures skips it
    from ..viz._plot_common import plt  # the one place the backend is chosen

    if len(grid) == 1:
        return _figures_1d(df, grid[0], Path(folder), name, plt)
    return [_stability_map(df, grid[0], grid[1], Path(folder), name, plt)]
