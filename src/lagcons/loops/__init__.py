"""Closed loops: a law, the fleet's plant and the network as one x' = f(t, x).

``protocol.py`` (:class:`ClosedLoop`, the state layout, the run's spec),
``backends.py`` (the backend table and the choice), ``coupling.py`` (the
disagreement over the graph, delayed signals), ``history.py`` (the Hermite history
of the sent signal), ``numpy_loop.py`` (a law in fleet form, in numpy),
``per_robot.py`` (a per-robot law in that loop), ``compiled.py`` (the C++ kernel's
loop), ``laws/`` (the shipped laws' fleet and compiled forms).
"""

from .backends import BACKENDS, BackendUnavailable, build_loop
from .protocol import ClosedLoop, LoopSpec, StateLayout

__all__ = ["BACKENDS", "BackendUnavailable", "ClosedLoop", "LoopSpec", "StateLayout", "build_loop"]
