"""A study's table: one row per run, from the rows on disk, as pandas and Parquet; and the
statistics of times-to-threshold, which are censored data.

A run that does not reach the consensus tolerance by its horizon T has a time to
consensus *longer than T*, not a missing one: the median of the runs that did
reach it is biased low (it drops the slowest runs). :func:`censored_times` gives the
Kaplan-Meier estimate of the median and quartiles, which counts such a run as
"still running at T"; a quantile that half (or a quarter) of the runs did not
reach is reported as a lower bound (">= T"). :func:`cell_statistics` applies it per
cell of a study (with the repeat count, the runs that failed and the peak torque).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..sim.trajectory import Trajectory

from ..errors import InvalidArgumentError

__all__ = [
    "load_study",
    "study_info",
    "write_outputs",
    "TABLE",
    "CensoredTimes",
    "censored_times",
    "cell_statistics",
]

TABLE = "study.parquet"
"""The Parquet table of a study folder."""


def study_info(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``study.json`` of a study folder (name, digest, axes, run ids); checked."""
    from .folder import _FORMAT, STUDY_MARKER

    p = Path(folder)
    marker = p / STUDY_MARKER
    valid = "a folder written by 'lagcons sweep'"
    try:
        doc = json.loads(marker.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InvalidArgumentError(
            f"{str(p)!r} is not a study folder (no {STUDY_MARKER})", value=str(p), valid=valid
        ) from None
    except (OSError, ValueError) as exc:
        raise InvalidArgumentError(
            f"cannot read {str(marker)!r}: {exc}", value=str(marker), valid=valid
        ) from exc
    if (
        not isinstance(doc, dict)
        or doc.get("format") != _FORMAT
        or not isinstance(doc.get("runs"), list)
        or not isinstance(doc.get("axes"), dict)
    ):
        raise InvalidArgumentError(
            f"{str(marker)!r} is not a study description", value=str(marker), valid=valid
        )
    return doc


def load_study(folder: str | os.PathLike[str]) -> Any:
    """The study in ``folder`` as a pandas DataFrame, one row per finished run.

    Columns: ``run_id``, ``index`` (the run's place in the study), the varied
    keys (dotted, e.g. ``controller.alpha``), ``status`` (``"ok"``/``"failed"``),
    ``error_type``, ``error``, ``diverged``, ``diverged_at`` [s], the metrics of
    :func:`lagcons.study.metrics.run_metrics`, ``wall_time`` [s], ``worker``,
    ``versions`` (JSON). Runs not finished yet have no row; rows are read from
    ``runs/`` (so a study still running, or interrupted, loads too), in study order.
    A row file that cannot be read (cut short, edited) leaves its run out too; those
    runs are listed in ``df.attrs["unreadable"]`` and named in a ``RuntimeWarning``
    (running the study again recomputes them).
    """
    import pandas as pd

    from .folder import _row_path, read_row

    info = study_info(folder)
    rows = [read_row(Path(folder), r["run_id"]) for r in info["runs"]]
    unreadable = [
        r["run_id"]
        for r, row in zip(info["runs"], rows)
        if row is None and _row_path(Path(folder), r["run_id"]).exists()
    ]
    if unreadable:
        import warnings

        shown = ", ".join(unreadable[:5]) + (" ..." if len(unreadable) > 5 else "")
        warnings.warn(
            f"{len(unreadable)} run row file(s) of the study in {str(folder)!r} cannot be "
            f"read and are left out of the table ({shown}); run the study again "
            "('lagcons sweep' on the same folder) to recompute them",
            RuntimeWarning,
            stacklevel=2,
        )
    df = pd.DataFrame([r for r in rows if r is not None])
    if len(df):
        # the run's decimated trajectory file (a study with trajectories = N), or None
        df["trajectory"] = [
            str(p) if (p := Path(folder) / "runs" / f"{run_id}.npz").is_file() else None
            for run_id in df["run_id"]
        ]
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    df.attrs["name"] = info.get("name")
    df.attrs["axes"] = info["axes"]
    df.attrs["total"] = len(info["runs"])
    df.attrs["unreadable"] = unreadable
    return df


def load_run_trajectory(folder: str | os.PathLike[str], run_id: str) -> Trajectory:
    """The decimated trajectory a study with ``trajectories = N`` kept for run ``run_id``.

    Raises :class:`~lagcons.errors.TrajectoryFileError` naming the file when the
    study kept none for that run (``trajectories`` off, the run failed, or an
    unknown id), and :class:`~lagcons.errors.InvalidArgumentError` for a ``run_id``
    that is not one (16 hex digits: never a path).
    """
    from ..errors import InvalidArgumentError
    from ..sim.trajectory import Trajectory
    from .folder import _row_path
    from .spec import RUN_ID

    if not (isinstance(run_id, str) and RUN_ID.fullmatch(run_id)):
        raise InvalidArgumentError(  # never a path: "../x" must not reach outside runs/
            f"run_id = {run_id!r} is not a run id (16 hex digits, as in the run_id column of "
            "load_study(folder))",
            value=run_id,
            valid="16 hex digits, as in the run_id column of load_study(folder)",
        )
    return Trajectory.load(_row_path(Path(folder), run_id).with_suffix(".npz"))


def write_outputs(folder: str | os.PathLike[str], *, figures: bool = True) -> tuple[str, ...]:
    """Write ``study.parquet`` (atomically) and, with ``figures``, the study's figures.

    Returns the names of the files written (relative to ``folder``).
    """
    from .._io import atomic_write

    df = load_study(folder)
    path = Path(folder) / TABLE
    atomic_write(path, lambda f: df.to_parquet(f, index=False))
    files = [TABLE]
    if figures and len(df):
        from .figures import save_study_figures

        files += [p.name for p in save_study_figures(df, folder)]
    return tuple(files)


@dataclass(frozen=True)
class CensoredTimes:
    """Kaplan-Meier quantiles of times-to-threshold [s], some runs censored at their horizon.

    ``median``, ``q1``, ``q3`` (the 50 %, 25 % and 75 % points of the time to reach
    the threshold); where a quantile was not reached by enough runs within their
    horizons it is only known to be at least the largest horizon, and
    ``median_known`` (``q1_known``, ``q3_known``) is False (the value is then that
    lower bound). ``runs`` counts the runs used, ``reached`` those that reached the
    threshold, ``censored`` those that did not by their horizon (``horizon``: the
    largest).
    """

    median: float
    median_known: bool
    q1: float
    q1_known: bool
    q3: float
    q3_known: bool
    runs: int
    reached: int
    censored: int
    horizon: float

    def label(self, value: str = "median", digits: int = 1) -> str:
        """``"19.3 s"``, or ``">= 40 s"`` where only a lower bound is known."""
        x, known = getattr(self, value), getattr(self, f"{value}_known")
        if not math.isfinite(x):
            return "-"
        return f"{x:.{digits}f} s" if known else f">= {x:.{digits}f} s"


def _km_quantile(events: np.ndarray, censors: np.ndarray, p: float) -> tuple[float, bool]:
    """The Kaplan-Meier time by which a fraction p reached: (time, known) or (lower bound, False).

    The smallest event time at which the survival S(t) (the fraction not yet
    reached) falls below 1 - p; where S equals 1 - p on an interval, its midpoint
    (the usual convention: with every run reached, the sample median). Runs censored
    at c count as at risk for every t <= c. When S stays above 1 - p up to the
    last event, or the interval's end is censored, only a lower bound is known.
    """
    alive = 1.0
    times = np.unique(events)
    top = float(censors.max(initial=-math.inf))
    for k, t in enumerate(times):
        at_risk = int(np.sum(events >= t) + np.sum(censors >= t))
        alive *= 1.0 - np.sum(events == t) / at_risk
        if alive < 1.0 - p - 1e-12:
            return float(t), True
        if alive <= 1.0 - p + 1e-12:  # S = 1 - p from t on, up to the next event
            if k + 1 < times.size:
                return 0.5 * (float(t) + float(times[k + 1])), True
            return 0.5 * (float(t) + max(top, float(t))), False
    return max(float(events.max(initial=-math.inf)), top), False


def censored_times(times: Sequence[float] | np.ndarray, horizons: Any) -> CensoredTimes:
    """Kaplan-Meier median and quartiles of times-to-threshold [s] with censored runs.

    ``times`` (R,): each run's time to reach the threshold, NaN for a run that
    did not reach it by its horizon; ``horizons``: each run's horizon [s], (R,) or
    one for all. A run without a time is censored at its horizon (it would reach
    the threshold later, if ever). With every run reached, the median is the
    sample median.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    h = np.broadcast_to(np.asarray(horizons, dtype=float), t.shape)
    reached = np.isfinite(t)
    if np.any(~reached & ~np.isfinite(h)):
        raise InvalidArgumentError(
            "a run without a time has no finite horizon",
            value=h[~reached].tolist(),
            valid="the horizon [s] of every run that did not reach the threshold",
        )
    events, censors = t[reached], h[~reached]
    if t.size == 0:
        nan = math.nan
        return CensoredTimes(nan, False, nan, False, nan, False, 0, 0, 0, nan)
    med, q1, q3 = (_km_quantile(events, censors, p) for p in (0.5, 0.25, 0.75))
    return CensoredTimes(
        median=med[0],
        median_known=med[1],
        q1=q1[0],
        q1_known=q1[1],
        q3=q3[0],
        q3_known=q3[1],
        runs=int(t.size),
        reached=int(reached.sum()),
        censored=int((~reached).sum()),
        horizon=float(np.nanmax(h)) if np.isfinite(h).any() else math.nan,
    )


def cell_statistics(df: Any, keys: Sequence[str]) -> Any:
    """One row per combination of ``keys`` (in study order): censored times and peak torque.

    Columns: the keys; ``runs`` (rows in the cell), ``failed`` (runs that raised or
    diverged: no time, not counted as censored), ``reached``, ``censored``;
    ``median_time`` / ``q1_time`` / ``q3_time`` [s] with ``*_known`` (False: a lower
    bound, see :func:`censored_times`); ``horizon`` [s]; ``peak_torque_median``,
    ``peak_torque_q1``, ``peak_torque_q3`` [N m] over the runs that finished. A row
    without ``horizon`` (an older study) is censored at the largest time seen.
    """
    import pandas as pd

    keys = list(keys)
    out = []
    ordered = df.sort_values("index", kind="stable") if "index" in df else df
    for values, cell in ordered.groupby(keys, sort=False, dropna=False):
        values = values if isinstance(values, tuple) else (values,)
        ok = cell["status"].eq("ok") & ~cell["diverged"].astype(bool)
        good = cell[ok]
        times = good["time_to_consensus"].astype(float).to_numpy()
        if "horizon" in good:
            horizon = good["horizon"].astype(float).to_numpy()
        else:
            horizon = np.full(times.shape, np.nanmax(times) if np.isfinite(times).any() else 0.0)
        stats = censored_times(times, horizon)
        peak = good["peak_torque_max"].astype(float).to_numpy()
        peak = peak[np.isfinite(peak)]
        q = np.quantile(peak, [0.25, 0.5, 0.75]) if peak.size else [math.nan] * 3
        out.append(
            {
                **dict(zip(keys, values)),
                "runs": len(cell),
                "failed": int((~ok).sum()),
                "reached": stats.reached,
                "censored": stats.censored,
                "median_time": stats.median,
                "median_known": stats.median_known,
                "q1_time": stats.q1,
                "q1_known": stats.q1_known,
                "q3_time": stats.q3,
                "q3_known": stats.q3_known,
                "horizon": stats.horizon,
                "peak_torque_q1": float(q[0]),
                "peak_torque_median": float(q[1]),
                "peak_torque_q3": float(q[2]),
            }
        )
    return pd.DataFrame(out)
