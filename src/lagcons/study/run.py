"""Running a study on Dask distributed: a local cluster by default, or any scheduler.

The study folder ``DIR`` holds ``study.json`` (the study's digest and run ids:
it marks the folder as a study), ``study.toml`` (a copy of the study file),
``runs/<run id>.json`` (one row per finished run, each written atomically as
soon as the run finishes), ``study.parquet`` (the table) and the figures. A
rerun skips every run whose row is on disk; an interruption loses only the runs
in flight.

The pieces live beside it: :mod:`~lagcons.study.execute` (one run, on a worker),
:mod:`~lagcons.study.metrics` (a run's metrics), :mod:`~lagcons.study.folder` (the
study folder and its rows) and :mod:`~lagcons.study.cluster` (the Dask client and
cluster); this module runs the study and re-exports the names it always offered.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._validation import is_integer
from ..errors import ClusterError
from .cluster import _Cluster, _quiet_distributed, check_scheduler_address
from .cluster import silence_distributed as silence_distributed
from .execute import execute_run
from .folder import _FORMAT as _FORMAT
from .folder import ROWS, STUDY_MARKER, _marker, _row_path, check_study_folder, read_row
from .metrics import run_metrics
from .spec import Run, Study

__all__ = [
    "StudyResult",
    "run_study",
    "execute_run",
    "run_metrics",
    "check_study_folder",
    "check_scheduler_address",
]


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` did: the folder, counts of runs, the wall time [s] and files."""

    out_dir: Path
    total: int
    skipped: int
    ok: int
    failed: int
    wall_time: float
    files: tuple[str, ...]


def _write_bytes(data: bytes, f: Any) -> None:
    f.write(data)


def _eta(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class _Progress:
    """One line on stderr (a terminal): runs done / total, failed, ETA."""

    def __init__(self, total: int, skipped: int, enabled: bool) -> None:
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.done = self.failed = 0
        self.t0 = time.monotonic()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        todo = self.total - self.skipped
        rate = self.done / max(time.monotonic() - self.t0, 1e-9)
        eta = (todo - self.done) / rate if rate > 0 else math.inf
        sys.stderr.write(
            f"\rruns {self.skipped + self.done}/{self.total} done, {self.failed} failed, "
            f"ETA {_eta(eta)} "
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _warm_imports(figures: bool) -> None:
    """Import what the table phase needs (pandas, and matplotlib if a figure will be drawn:
    about 0.8 s) in a thread while the runs go on, where the main process only waits for
    rows; the table phase's own imports then find them loaded (an import that fails here
    fails there again, and is said there)."""

    def work() -> None:
        with contextlib.suppress(Exception):
            import pandas  # noqa: F401

            if figures:
                from ..viz import _plot_common  # noqa: F401

    threading.Thread(target=work, name="lagcons-warm-imports", daemon=True).start()


def run_study(
    study: Study,
    out_dir: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    force: bool = False,
    progress: bool | None = None,
    figures: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    dashboard: bool = False,
    on_dashboard: Callable[[str], None] | None = None,
) -> StudyResult:
    """Run every run of ``study`` not yet finished in ``out_dir``, then write the table.

    ``scheduler`` (``tcp://HOST:PORT``, checked before connecting) submits to an
    existing Dask cluster (its workers must import the same lagcons and reach the
    scenario's URDF files); otherwise a ``LocalCluster`` of ``workers`` (default: the
    cores) single-threaded worker processes is started and stopped here, every listener
    on 127.0.0.1, its scratch space in a private temporary folder removed at the end,
    no dashboard unless ``dashboard`` (then on 127.0.0.1; its address goes to
    ``on_dashboard``). The study folder is claimed (:class:`lagcons._io.FolderLock`)
    for the whole study: a second writer is refused at once. Each finished run's row is
    written atomically to ``out_dir/runs/<run id>.json`` at once; a failing run is
    recorded with its error. ``progress`` (default: stderr is a terminal) shows runs done
    / failed and the ETA. Raises :class:`~lagcons.errors.OutputError` for a refused
    folder (:func:`check_study_folder`) and :class:`~lagcons.errors.ClusterError` for a
    bad or unreachable scheduler, one that stops answering, no worker for
    :data:`~lagcons.study.cluster.WORKER_WAIT` s, or runs lost with their workers (the
    finished rows are kept; rerun to compute the others).
    """
    from .. import _phase
    from .._io import FolderLock, atomic_write_text, signals_deferred
    from .figures import has_figures
    from .table import write_outputs

    if workers is not None and (not is_integer(workers, 1)):
        raise ClusterError(
            f"workers = {workers!r} is not an integer >= 1", value=workers, valid=">= 1"
        )
    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    folder = check_study_folder(out_dir, study, force=force)
    lock = FolderLock(folder, hint="another --out").acquire()
    try:
        _phase.enter("sweep.setup")
        wall0 = time.perf_counter()
        (folder / ROWS).mkdir(parents=True, exist_ok=True)
        atomic_write_text(
            folder / STUDY_MARKER, json.dumps(_marker(study), indent=1, default=str) + "\n"
        )
        atomic_write_text(folder / "study.toml", study.text)
        todo: list[Run] = [r for r in study.runs if read_row(folder, r.run_id) is None]
        skipped = len(study.runs) - len(todo)
        shown = sys.stderr.isatty() if progress is None else progress
        bar = _Progress(len(study.runs), skipped, shown)
        lost: list[str] = []
        why: str | None = None
        if todo:
            _phase.enter("sweep.cluster")
            with _quiet_distributed():  # distributed's errors are said by lagcons, once
                cluster = _Cluster(scheduler, workers, dashboard)
                try:
                    link = cluster.dashboard()
                    if link is not None and on_dashboard is not None:
                        on_dashboard(link)
                    bar.t0 = time.monotonic()  # the ETA counts run time, not the start
                    _phase.enter("sweep.runs")
                    _warm_imports(figures and has_figures(list(study.grid), list(study.sample)))
                    lost, why = _run_all(cluster, study, todo, folder, bar, on_row)
                finally:
                    with signals_deferred():  # a signal now waits for the cluster's close
                        bar.close()
                        _phase.enter("sweep.close")
                        cluster.close()
        _phase.enter("sweep.table")
        files = write_outputs(folder, figures=figures)
        rows = [read_row(folder, r.run_id) for r in study.runs]
        failed = sum(1 for r in rows if r is not None and r["status"] != "ok")
        ok = sum(1 for r in rows if r is not None and r["status"] == "ok")
    finally:
        with signals_deferred():
            lock.release()
    if lost:
        again = " (start the scheduler and its workers again first)" if scheduler else ""
        raise ClusterError(
            f"{len(lost)} of {len(todo)} runs did not finish: {why}; the {ok + failed} "
            f"finished rows are kept in {str(folder)!r}: rerun the command to run the "
            f"others{again}",
            value=lost,
            valid="a scheduler and workers that stay up",
        )
    return StudyResult(
        folder, len(study.runs), skipped, ok, failed, time.perf_counter() - wall0, files
    )


def _run_all(
    cluster: _Cluster,
    study: Study,
    todo: list[Run],
    folder: Path,
    bar: _Progress,
    on_row: Callable[[dict[str, Any]], None] | None,
) -> tuple[list[str], str | None]:
    """Submit the runs, write each finished row at once; return (the runs lost, why)."""
    from dask.distributed import as_completed

    from .. import _phase
    from .._io import atomic_write, atomic_write_text

    client = cluster.client
    futures: dict[Any, Run] = {}
    for run in todo:
        fut = client.submit(
            execute_run,
            dict(run.document),
            str(study.scenario_path),
            run.run_id,
            study.fit_decay,
            study.trajectories,
            key=f"lagcons-run-{run.run_id}",
            pure=False,
        )
        futures[fut] = run
    lost: list[str] = []
    why: str | None = None
    finished = as_completed(list(futures), loop=client.loop)
    checked = time.monotonic()
    while futures:
        done = finished.next_batch(block=False)
        if not done:
            time.sleep(0.05)
        for fut in done:
            run = futures.pop(fut)
            if fut.status != "finished":  # the worker died or the scheduler lost it
                lost.append(run.run_id)
                continue
            _phase.enter("sweep.row")
            row = {**fut.result(), "index": run.index, **_varied_columns(run)}
            data = row.pop("_trajectory", None)
            if data is not None:  # before the row: a row on disk means the run is complete
                path = _row_path(folder, run.run_id).with_suffix(".npz")
                atomic_write(path, functools.partial(_write_bytes, bytes(data)))
            atomic_write_text(_row_path(folder, run.run_id), json.dumps(row, default=str) + "\n")
            bar.update(row["status"] != "ok")
            if on_row is not None:
                on_row(row)
        if futures and time.monotonic() - checked > 1.0:  # is anyone still there?
            checked = time.monotonic()
            why = cluster.lost()
        if why is not None:
            lost.extend(run.run_id for run in futures.values())
            break
    if lost and why is None:  # cancelled: the scheduler went away, or their workers died
        gone = client.status != "running"
        why = (
            f"the Dask scheduler at {client.scheduler.address} stopped answering"
            if gone
            else "their workers died"
        )
    return lost, why


def _varied_columns(run: Run) -> dict[str, Any]:
    """The varied keys as columns; lists (a delay matrix, a vector) as JSON text."""
    return {k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in run.varied.items()}
