"""A study's table: one row per run, from the rows on disk, as pandas and Parquet."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ..sim.trajectory import Trajectory

from ..errors import InvalidArgumentError

__all__ = ["load_study", "study_info", "write_outputs", "TABLE"]

TABLE = "study.parquet"
"""The Parquet table of a study folder."""


def study_info(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``study.json`` of a study folder (name, digest, axes, run ids); checked."""
    from .run import _FORMAT, STUDY_MARKER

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
    :func:`lagcons.study.run.run_metrics`, ``wall_time`` [s], ``worker``,
    ``versions`` (JSON). Runs not finished yet have no row; rows are read from
    ``runs/`` (so a study still running, or interrupted, loads too), in study order.
    A row file that cannot be read (cut short, edited) leaves its run out too; those
    runs are listed in ``df.attrs["unreadable"]`` and named in a ``RuntimeWarning``
    (running the study again recomputes them).
    """
    import pandas as pd

    from .run import _row_path, read_row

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
    unknown id).
    """
    from ..sim.trajectory import Trajectory

    return Trajectory.load(Path(folder) / "runs" / f"{run_id}.npz")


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
