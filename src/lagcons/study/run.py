"""Running a study on Dask distributed: a local cluster by default, or any scheduler.

The study folder ``DIR`` holds ``study.json`` (the study's digest and run ids:
it marks the folder as a study), ``study.toml`` (a copy of the study file),
``runs/<run id>.json`` (one row per finished run, each written atomically as
soon as the run finishes), ``study.parquet`` (the table) and the figures. A
rerun skips every run whose row is on disk; an interruption loses only the runs
in flight.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import math
import os
import re
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._validation import is_integer
from ..errors import ClusterError, OutputError
from .spec import Run, Study

__all__ = [
    "StudyResult",
    "run_study",
    "execute_run",
    "run_metrics",
    "check_study_folder",
    "check_scheduler_address",
]

STUDY_MARKER = "study.json"
"""The file that marks a folder as a study folder (its digest and run ids)."""
_FORMAT = "lagcons-study"
ROWS = "runs"
"""The subfolder of the study folder holding one JSON row per finished run."""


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


def run_metrics(
    trajectory: Any,
    *,
    fit_decay: bool = False,
    topology: Any = None,
    step_check: Any = None,
) -> dict[str, Any]:
    """The metrics of one run, JSON-compatible (NaN for what does not apply).

    ``final_consensus_error`` [rad], ``time_to_consensus`` (1e-3 rad, and stay;
    NaN when never: the run is *censored* at its ``horizon`` [s], the time is
    longer than it, see :func:`lagcons.study.table.censored_times`),
    ``converged``, ``horizon`` [s], ``final_velocity_norm`` [rad/s],
    ``peak_torque`` (per robot, max over time and joints) [N m] and
    ``peak_torque_max``, ``consensus_value`` (m,) [rad], the L2 / L_inf norms of
    :func:`lagcons.analysis.signal_norms`, ``decay_rate`` (measured on the
    consensus error, 1/s) and, with ``fit_decay``, ``l2_fitted`` / ``l1_fitted``
    (eq. (9) fitted to Phi of ``topology`` over the run's horizon: a fit, not a
    prediction) beside ``phi_decay_rate`` (-log |Phi(T, 0)| / T, measured over the
    horizon T). With ``step_check`` (a :class:`~lagcons.sim.step_check.StepCheck`
    of the run): ``step_max_dq`` (max |q(dt) - q(dt/2)| [rad]), ``step_ok``, and the
    dt/2 run's ``time_to_consensus_half`` [s], ``peak_torque_max_half`` [N m] and
    ``final_consensus_error_half`` [rad]. ``messages_sent``, ``messages_lost`` and
    ``loss_fraction``: over all edges of a run with sampled links (NaN otherwise).
    """
    from ..analysis import (
        fit_decay_bound,
        long_run_decay_rate,
        measured_decay_rate,
        signal_norms,
    )
    from ..sim.summary import summarize

    summary = summarize(trajectory)
    ttc = summary["time_to_1e-3"]
    row: dict[str, Any] = {
        "final_consensus_error": summary["final_consensus_error"],
        "time_to_consensus": math.nan if ttc is None else float(ttc),
        "converged": ttc is not None,
        "horizon": float(trajectory.t[-1]),
        "final_velocity_norm": summary["final_velocity_norm"],
        "peak_torque": summary["peak_torque"],
        "peak_torque_max": max(summary["peak_torque"]),
        "consensus_value": summary["consensus_value"],
        # leaders, formations, task space (issue 21): the errors' unit and the leader's
        "error_unit": summary["error_unit"],
        "final_tracking_error": math.nan
        if summary["final_tracking_error"] is None
        else summary["final_tracking_error"],
        **signal_norms(trajectory),
        "decay_rate": measured_decay_rate(trajectory),
        **_network_metrics(summary["network"]),
    }
    if fit_decay:
        bound = fit_decay_bound(topology, float(trajectory.t[-1]))
        row["l2_fitted"], row["l1_fitted"] = bound.l2, bound.l1
        row["phi_decay_rate"] = long_run_decay_rate(topology, float(trajectory.t[-1]))
    if step_check is not None:
        head = step_check.headline
        ttc_half = head["time_to_1e-3"][1]
        row.update(
            step_max_dq=step_check.max_q_difference,
            step_ok=step_check.ok,
            time_to_consensus_half=math.nan if ttc_half is None else float(ttc_half),
            peak_torque_max_half=head["peak_torque_max"][1],
            final_consensus_error_half=head["final_consensus_error"][1],
        )
    return row


_METRIC_KEYS = (
    "final_consensus_error",
    "time_to_consensus",
    "horizon",
    "final_velocity_norm",
    "peak_torque_max",
    "s_L2",
    "s_Linf",
    "qE_L2",
    "qE_Linf",
    "xiE_L2",
    "xiE_Linf",
    "consensus_error_L2",
    "decay_rate",
    "messages_sent",
    "messages_lost",
    "loss_fraction",
)


def _network_metrics(network: dict[str, Any]) -> dict[str, Any]:
    """A row's network columns: messages sent and lost over all edges, the share lost
    (NaN with continuous links)."""
    sent = network["messages_sent"]
    return {
        "messages_sent": math.nan if sent is None else int(sent),
        "messages_lost": math.nan if sent is None else int(network["messages_lost"]),
        "loss_fraction": (
            math.nan if network["loss_fraction"] is None else float(network["loss_fraction"])
        ),
    }


def execute_run(
    document: dict[str, Any],
    scenario_path: str,
    run_id: str,
    fit_decay: bool,
    trajectories: int = 0,
) -> dict[str, Any]:
    """Run one study run (on a Dask worker) and return its row; never raises for the run.

    With ``trajectories = N >= 1`` the row also carries, under ``"_trajectory"``, the
    .npz bytes of the run's trajectory with one sample in N (the client writes them
    to ``runs/<run id>.npz``: the workers need not see the study folder).

    A run that raises (bad combination, step above the limit, divergence) gives
    a row with ``status = "failed"``, the error's type and one-line message, and
    ``diverged``/``diverged_at`` [s] for a :class:`~lagcons.SimulationDiverged`.
    """
    from .. import __version__
    from ..errors import SimulationDiverged
    from ..scenario.parse import parse_scenario_document
    from ..sim.simulate import simulate

    row: dict[str, Any] = {
        "run_id": run_id,
        "status": "ok",
        "error_type": None,
        "error": None,
        "diverged": False,
        "diverged_at": math.nan,
        "worker": socket.gethostname(),
        "pid": os.getpid(),
        "versions": json.dumps({"lagcons": __version__}),
    }
    wall0 = time.perf_counter()
    try:
        scenario = parse_scenario_document(document, scenario_path)
        built = scenario.build()
        # one thread per run: the study already runs one worker process per core
        kwargs = {"threads": 1, **built.simulate_kwargs}
        traj = simulate(built.robots, built.controller, built.topology, progress=False, **kwargs)
        step = None
        if scenario.check_step is not False:
            from ..sim.step_check import check_step

            window = None if scenario.check_step is True else float(scenario.check_step)
            step = check_step(
                built.robots,
                built.controller,
                built.topology,
                trajectory=traj,
                window=window,
                warn=False,
                progress=False,
                **kwargs,
            )
        row.update(run_metrics(traj, fit_decay=fit_decay, topology=built.topology, step_check=step))
        if trajectories:
            row["_trajectory"] = traj.decimate(trajectories).to_npz_bytes()
        row["versions"] = json.dumps(traj.settings.get("versions", {}), sort_keys=True, default=str)
    except Exception as exc:  # recorded in the row: a failing run does not stop the study
        row["status"] = "failed"
        row["error_type"] = type(exc).__name__
        row["error"] = " ".join(str(exc).split())
        if isinstance(exc, SimulationDiverged):
            row["diverged"] = True
            row["diverged_at"] = float(exc.time)
        for key in _METRIC_KEYS:
            row.setdefault(key, math.nan)
        row.setdefault("converged", False)
    row["wall_time"] = time.perf_counter() - wall0
    return row


def _write_bytes(data: bytes, f: Any) -> None:
    f.write(data)


def _row_path(folder: Path, run_id: str) -> Path:
    return folder / ROWS / f"{run_id}.json"


def read_row(folder: Path, run_id: str) -> dict[str, Any] | None:
    """The row of a finished run, or None when there is none (or it is unreadable)."""
    path = _row_path(folder, run_id)
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("run_id") == run_id else None


def check_study_folder(out_dir: str | os.PathLike[str], study: Study, *, force: bool) -> Path:
    """Refuse an output folder a study may not write into; return it absolute.

    Accepted: a new or empty folder, or a study folder of the same study (its
    ``study.json`` digest equal). Refused (:class:`~lagcons.errors.OutputError`)
    unless ``force``: a study folder of another study file (a changed study),
    and a folder holding anything else (then ``force`` writes the study's files
    beside what is there). A file, a link or a path under a file is always refused.
    """
    from .._io import check_file_target

    p = Path(out_dir).absolute()
    if p.is_symlink() or (p.exists() and not p.is_dir()):
        raise OutputError(
            f"{str(p)!r} is not a folder (a file or a link); choose another --out",
            value=str(p),
            valid="a new folder, an empty one, or a study folder",
        )
    check_file_target(p / STUDY_MARKER)  # parents must be folders
    if not p.exists():
        return p
    present = sorted(q.name for q in p.iterdir())
    if not present:
        return p
    marker = p / STUDY_MARKER
    try:
        doc = json.loads(marker.read_text(encoding="utf-8")) if marker.is_file() else None
    except (OSError, ValueError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        if force:
            return p
        raise OutputError(
            f"{str(p)!r} holds files that are not a lagcons study ({', '.join(present[:4])}); "
            "choose another --out, or pass --force to write the study beside them",
            value=str(p),
            valid="a new folder, an empty one, or a study folder",
        )
    if doc.get("digest") != study.digest and not force:
        raise OutputError(
            f"{str(p)!r} holds the study {doc.get('name')!r} of another study file (or of a "
            f"changed one, {doc.get('study_file')!r}); choose another --out, or pass --force "
            "to run this study there (rows of runs with the same scenario are kept)",
            value=str(p),
            valid="the same study file, or --force",
        )
    return p


def _marker(study: Study) -> dict[str, Any]:
    return {
        "format": _FORMAT,
        "version": 1,
        "name": study.name,
        "study_file": str(study.path),
        "scenario": str(study.scenario_path),
        "digest": study.digest,
        "axes": {
            "grid": list(study.grid),
            "sample": list(study.sample),
            "repeat": list(study.repeat),
        },
        "runs": [{"run_id": r.run_id, "varied": dict(r.varied)} for r in study.runs],
    }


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


#: How long a study waits for a worker to connect to its scheduler [s] before it stops
#: (a scheduler whose workers died or were never started).
WORKER_WAIT = 60.0

_ADDRESS = re.compile(
    r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
    r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(?P<port>[0-9]+)$"
)


def check_scheduler_address(address: str) -> str:
    """``address`` as Dask wants it (``tcp://HOST:PORT``; a bare ``HOST:PORT`` is tcp), or
    a :class:`~lagcons.errors.ClusterError` naming it: checked before connecting."""
    valid = "tcp://HOST:PORT (or tls://HOST:PORT), e.g. tcp://127.0.0.1:8786"
    m = _ADDRESS.match(address) if isinstance(address, str) and address.isascii() else None
    scheme = (m.group("scheme") or "tcp").lower() if m else None
    problem = (
        "is not HOST:PORT with an ASCII host name or address"
        if m is None
        else f"uses {scheme}://, not a Dask scheduler's tcp:// or tls://"
        if scheme not in ("tcp", "tls")
        else f"has port {m.group('port')}, not 1..65535"
        if not 1 <= int(m.group("port")) <= 65535
        else None
    )
    if problem is not None:
        raise ClusterError(
            f"--scheduler {address!r} {problem}; give {valid}", value=address, valid=valid
        )
    assert m is not None
    return f"{scheme}://{m.group('host')}:{int(m.group('port'))}"


def silence_distributed() -> dict[str, int]:
    """Silence the loggers of distributed (each has its own level: distributed.client,
    ...), tornado and asyncio; return their levels before, for :func:`_quiet_distributed`.
    ``lagcons sweep`` silences them for good: a client that lost its scheduler logs its
    reconnect errors for seconds after; the command says what went wrong, in one line."""
    import distributed  # noqa: F401 - its loggers exist once it is imported

    names = ["distributed", "tornado", "asyncio"]
    names += [n for n in logging.root.manager.loggerDict if n.split(".")[0] in names]
    levels = {n: logging.getLogger(n).level for n in names}
    for name in names:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    return levels


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """distributed's loggers silent for the block (:func:`silence_distributed`)."""
    levels = silence_distributed()
    try:
        yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


class _Cluster:
    """The Dask client of a study, and the local cluster lagcons started (if any).

    A local cluster binds every listener (scheduler, workers) to 127.0.0.1, has no
    dashboard unless asked (then on 127.0.0.1 too), and keeps its scratch space in a
    private folder of lagcons's own (:func:`lagcons._io.private_folder`), removed when
    the study ends however it ends (a killed study's, by the next one). Starting and
    stopping run with stop signals deferred: a Ctrl-C then cannot leave half a cluster.
    """

    def __init__(self, scheduler: str | None, workers: int | None, dashboard: bool) -> None:
        from .._io import signals_deferred

        self.address = scheduler
        self._dashboard = dashboard
        self._no_workers_since: float | None = None
        self.cluster: Any = None
        self.client: Any = None
        self.scratch: Path | None = None
        try:
            with signals_deferred():  # a signal now is raised once the cluster is whole
                self._start(scheduler, workers, dashboard)
        except BaseException:  # that signal too: close what was started
            self.close()
            raise

    def _start(self, scheduler: str | None, workers: int | None, dashboard: bool) -> None:
        from .. import _phase
        from .._io import private_folder

        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - a dependency
            raise ClusterError(
                f"dask.distributed is not installed ({exc})",
                value=None,
                valid="pip install 'dask[distributed]'",
            ) from exc
        if scheduler is not None:
            try:
                self.client = Client(scheduler, timeout=10, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ClusterError(
                    f"no Dask scheduler answers at {scheduler!r} "
                    f"({' '.join(str(exc).split())}); start one with 'dask scheduler' and "
                    "'dask worker ADDRESS', or leave --scheduler out for a local cluster",
                    value=scheduler,
                    valid="the address of a running scheduler, tcp://HOST:PORT",
                ) from exc
            return
        self.scratch = private_folder("lagcons-dask")
        _phase.enter("sweep.start")
        # without the dashboard the scheduler still serves /health over HTTP: on a free
        # loopback port, not 8787 (no clash with another cluster)
        no_dashboard = None if dashboard else {"dashboard_address": "127.0.0.1:0"}
        with dask.config.set({"temporary-directory": str(self.scratch)}):
            self.cluster = LocalCluster(
                n_workers=workers if workers is not None else (os.cpu_count() or 1),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address="127.0.0.1:0" if dashboard else None,
                scheduler_kwargs=no_dashboard,
                local_directory=str(self.scratch),
                preload=["lagcons.study._worker"],  # workers ignore SIGINT
                silence_logs=logging.CRITICAL,  # the progress line stays readable
            )
            self.client = Client(self.cluster, set_as_default=False)

    def dashboard(self) -> str | None:
        """The dashboard's address, when there is one (asked for, and served)."""
        if not self._dashboard:
            return None
        try:
            served = "dashboard" in self.client.scheduler_info().get("services", {})
        except Exception:
            return None
        return str(self.client.dashboard_link) if served else None

    def lost(self) -> str | None:
        """Why the study cannot go on (the scheduler gone, no worker for WORKER_WAIT), or None."""
        if self.client.status not in ("running", "connecting"):
            return f"the Dask scheduler at {self.client.scheduler.address} stopped answering"
        if self.client.status == "connecting":
            return None  # the client tries to reconnect; its status says when it gives up
        try:
            n = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        except Exception:  # the scheduler is going away
            return None
        now = time.monotonic()
        since = self._no_workers_since
        if n:
            self._no_workers_since = None
        elif since is None:
            self._no_workers_since = now
        elif now - since > WORKER_WAIT:
            return (
                f"no Dask worker has been connected to {self.client.scheduler.address} for "
                f"{WORKER_WAIT:g} s"
            )
        return None

    def close(self) -> None:
        """Close the client and the local cluster, remove the scratch folder (deferred)."""
        from .._io import remove_private_folder, signals_deferred

        with signals_deferred():
            if self.client is not None:
                with contextlib.suppress(Exception):
                    self.client.close(timeout=5)
            if self.cluster is not None:
                with contextlib.suppress(Exception):
                    self.cluster.close(timeout=10)
            if self.scratch is not None:
                remove_private_folder(self.scratch)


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
    :data:`WORKER_WAIT` s, or runs lost with their workers (the finished rows are kept;
    rerun to compute the others).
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
