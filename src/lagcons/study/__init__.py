"""Studies: parameter sweeps and Monte Carlo over a scenario, run on Dask distributed.

A study file (TOML, :mod:`lagcons.study.spec`) names a scenario, overrides
some of its keys, and lists the runs: a full-factorial ``[grid]`` over dotted
scenario keys, ``[repeat]`` values (Monte Carlo over ``topology.seed``...) and
random ``[sample]`` designs. :func:`read_study` validates every run with the
scenario parser before anything runs; :func:`run_study` runs them on a Dask
cluster (a local one by default), writing each run's row as soon as it
finishes and skipping finished runs on a rerun; :func:`load_study` returns the
table as a pandas DataFrame. The ``lagcons sweep`` and ``lagcons plot-study``
commands wrap them. dask, pandas and matplotlib are imported only when used.
"""

from __future__ import annotations

from .run import StudyResult, run_study
from .spec import Run, Study, read_study
from .table import load_run_trajectory, load_study

__all__ = [
    "Run",
    "Study",
    "StudyResult",
    "load_run_trajectory",
    "load_study",
    "read_study",
    "run_study",
]
