"""RK4 over a run's step schedule, on any closed loop: the simulator's time loop.

:func:`integrate` executes a :class:`~lagcons.sim.schedule.StepSchedule` on a
:class:`~lagcons.loops.protocol.ClosedLoop`: at the start of every interval it
handles the events at its start (messages, controller samples), evaluates k1 = f(t, x)
(and, at a switch or an event with delays, the derivative just before it for the
history's left rate), records a sample where the schedule says, keeps the delay
history, and takes one RK4 step (``loop.step``). A loop that runs steps itself (the
compiled kernel, ``loop.runs_steps``) is handed whole chunks of the schedule instead.
After every step the state is checked: a non-finite or exploding state raises
:class:`~lagcons.errors.SimulationDiverged` naming the time and the robot.

:func:`rk4_step` is one step on its own (public, for tests and experiments).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SimulationDiverged
from .schedule import END, EVENTS, RECORD, SWITCH, StepSchedule

if TYPE_CHECKING:  # pragma: no cover
    from ..loops.protocol import ClosedLoop
    from .recorder import Recorder

__all__ = ["integrate", "rk4_step", "COMPILED_CHUNK", "PYTHON_CHUNK"]

#: A loop that runs steps itself gets at most this many steps per call (between calls
#: the progress bar moves; inside one, the kernel checks for signals every 16 steps).
COMPILED_CHUNK = 256
#: Steps per schedule chunk on the Python path.
PYTHON_CHUNK = 1024
#: |x| above this is divergence.
BLOW_UP = 1e10


def rk4_step(
    loop: ClosedLoop,
    t: float,
    x: np.ndarray,
    h: float,
    graph: int,
    k1: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """One classical RK4 step of length h [s] from (t, x) with graph ``graph`` active.

    ``k1`` may be given when f(t, x) was already evaluated; the new state is written
    into ``out`` (which must not be ``x``) when given, else returned new.
    """
    if k1 is None:
        k1 = loop.derivative(t, x, graph, out=np.empty_like(x))
    return loop.step(t, x, h, graph, k1, np.empty_like(x) if out is None else out)


def _finite(x: np.ndarray) -> bool:
    # min/max are plain reductions (np.dot would wake BLAS threads on large fleets)
    return bool(-BLOW_UP < x.min() and x.max() < BLOW_UP) or bool(np.abs(x).max() < BLOW_UP)


def raise_diverged(loop: ClosedLoop, x: np.ndarray, t: float) -> None:
    """SimulationDiverged at time t [s], naming the first robot whose state blew up."""
    lay = loop.layout
    for i in range(lay.n):
        block = lay.robot_state(x, i)
        if not (np.abs(block).max() < BLOW_UP):
            raise SimulationDiverged(
                f"the simulation diverged at t = {t:.6g} s: robot {i} "
                f"({loop.fleet.robots[i].name}) has non-finite or exploding state "
                f"(max |x| = {np.abs(block).max():.3g}). Reduce dt or the gains.",
                time=t,
                robot=i,
                value=float(np.abs(block).max()),
            )
    raise SimulationDiverged(
        f"the simulation diverged at t = {t:.6g} s", time=t, robot=None
    )  # pragma: no cover


def integrate(
    loop: ClosedLoop,
    x: np.ndarray,
    schedule: StepSchedule,
    recorder: Recorder,
    callback: Callable[[float, float], None] | None,
) -> np.ndarray:
    """Run the whole schedule from state x (at t = 0); the samples go to ``recorder``
    (the final state's too); returns the final state."""
    t_final = schedule.t_final
    if loop.runs_steps:
        for chunk in schedule.chunks(COMPILED_CHUNK):
            done = loop.run_steps(x, chunk, recorder)
            if done < len(chunk) or not _finite(x):
                raise_diverged(loop, x, float(chunk.b[max(done - 1, 0)]))
            if callback is not None:
                callback(float(chunk.b[-1]), t_final)
    else:
        x = _python_loop(loop, x, schedule, recorder, callback)
    g = int(schedule.topology.index_at(t_final))
    loop.derivative(t_final, x, g)
    recorder.record(t_final, x, loop, g)
    return x


def _python_loop(
    loop: ClosedLoop,
    x: np.ndarray,
    schedule: StepSchedule,
    recorder: Recorder,
    callback: Callable[[float, float], None] | None,
) -> np.ndarray:
    hist = loop.history
    k1 = np.zeros_like(x)
    left = np.zeros_like(x)
    x_next = np.zeros_like(x)
    g_prev: int | None = None
    t_final = schedule.t_final
    derivative, step = loop.derivative, loop.step
    for chunk in schedule.chunks(PYTHON_CHUNK):
        for a, b, g, f, lo, hi in zip(
            chunk.a.tolist(),
            chunk.b.tolist(),
            chunk.g.tolist(),
            chunk.flags.tolist(),
            chunk.ev_lo.tolist(),
            chunk.ev_hi.tolist(),
        ):
            # the dynamics jump here (a switch, a message, a sample): with delays the
            # history needs the left derivative too, taken before the jump
            switched = hist is not None and g_prev is not None and f & (SWITCH | EVENTS)
            if switched and g_prev is not None:
                derivative(a, x, g_prev, out=left)
            if f & EVENTS:
                loop.handle_events(a, x, g, lo, hi)
            derivative(a, x, g, out=k1)
            if f & RECORD:
                recorder.record(a, x, loop, g)
            if hist is not None:
                loop.push_history(a, x, k1, left if switched else None)
            step(a, x, b - a, g, k1, x_next)
            x, x_next = x_next, x
            g_prev = g
            if f & END:
                if not _finite(x):
                    raise_diverged(loop, x, b)
                if callback is not None:
                    callback(b, t_final)
    return x
