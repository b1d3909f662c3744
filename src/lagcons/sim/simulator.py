"""The simulator's public names where earlier versions had them (one module, since cut up).

``simulate`` is in :mod:`lagcons.sim.simulate`, ``rk4_step`` in
:mod:`lagcons.sim.integrator`, ``stability_step_limit`` in :mod:`lagcons.sim.stability`
and the run's limits in :mod:`lagcons.sim.budget`; the closed loops (formerly
``NetworkDynamics`` and ``PerRobotDynamics``) are in :mod:`lagcons.loops`.
"""

from .budget import MAX_RECORD_BYTES, MAX_STEPS, MEMORY_FRACTION, MIN_DWELL_STEPS
from .integrator import rk4_step
from .simulate import simulate
from .stability import RK4_STABILITY_CONSTANT, stability_step_limit

__all__ = [
    "simulate",
    "rk4_step",
    "stability_step_limit",
    "RK4_STABILITY_CONSTANT",
    "MAX_STEPS",
    "MEMORY_FRACTION",
    "MAX_RECORD_BYTES",
    "MIN_DWELL_STEPS",
]
