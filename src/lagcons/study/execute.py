"""One study run on a Dask worker: :func:`execute_run` parses the run's scenario document,
simulates it (and its dt/2 check) and returns its row, recording a failure in the row.

The study submits this function by reference (``lagcons.study.execute.execute_run``):
its workers import it from here.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from typing import Any

from .metrics import _METRIC_KEYS, run_metrics

__all__ = ["execute_run"]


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
