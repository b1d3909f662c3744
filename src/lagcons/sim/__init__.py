"""Simulation: ``simulate``, the integrator and its step schedule, the budget, the record.

``simulate.py`` (the public function and its checks), ``integrator.py`` (RK4 over the
schedule), ``schedule.py`` (steps cut at switch instants), ``budget.py`` (steps,
memory, switching refused before a run), ``stability.py`` (the RK4 step limit),
``recorder.py``, ``progress.py``, ``trajectory.py`` (the record and its file),
``summary.py``. The closed loops themselves are in :mod:`lagcons.loops`.
"""
