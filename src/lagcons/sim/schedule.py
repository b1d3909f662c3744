"""The step schedule of a run: RK4 steps on a grid, cut where the graph switches and where
events happen.

Step k covers [k dt, min((k + 1) dt, t_final)] (the last one is shortened to end at
t_final). A switch instant or an event instant (a message sent or arriving, a sample of
a sampled-data controller: the closed loop's business) strictly inside a step (farther
than ``tol`` = 1e-9 dt from its ends) cuts it, so no RK4 step straddles a jump and the
scheme keeps its order; an instant within ``tol`` of a step boundary falls on it and
costs nothing. Every piece is an *interval* with one active graph (the topology's graph
at its midpoint). The schedule hands the intervals out in chunks of whole steps, as flat
arrays, so that the Python loop (:mod:`lagcons.sim.integrator`) and the compiled kernel
execute the same plan:

* ``a``, ``b`` (N,) the interval's ends [s]; ``g`` (N,) its graph;
* ``flags`` (N,): :data:`START` (it starts a step), :data:`END` (it ends one: the
  divergence check and the progress), :data:`RECORD` (a sample is recorded at its
  start), :data:`SWITCH` (its graph differs from the previous interval's: the delay
  history then needs the left derivative too), :data:`EVENTS` (events happen at its
  start: ``ev_lo``, ``ev_hi`` index them in the sorted ``event_times``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["START", "END", "RECORD", "SWITCH", "EVENTS", "Chunk", "StepSchedule"]

START, END, RECORD, SWITCH, EVENTS = 1, 2, 4, 8, 16


@dataclass(frozen=True)
class Chunk:
    """Steps ``first`` .. ``last - 1`` as intervals (see the module docstring)."""

    first: int
    last: int
    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    flags: np.ndarray
    ev_lo: np.ndarray
    ev_hi: np.ndarray

    def __len__(self) -> int:
        return int(self.a.shape[0])


class StepSchedule:
    """The intervals of a run of ``n_steps`` steps of ``dt`` up to ``t_final`` [s] on a
    topology whose switch instants (sorted, in (0, t_final)) are ``switches``; a sample
    is recorded at the start of every step k with k % ``record_every`` == 0; the sorted
    ``event_times`` [s] (those at or after t_final never happen) are cut points too."""

    def __init__(
        self,
        dt: float,
        t_final: float,
        n_steps: int,
        switches: np.ndarray,
        topology: Any,
        record_every: int,
        event_times: np.ndarray | None = None,
    ) -> None:
        self.dt, self.t_final, self.n_steps = float(dt), float(t_final), int(n_steps)
        self.record_every = int(record_every)
        self.topology = topology
        self.tol = 1e-9 * self.dt
        self.switches = np.asarray(switches, dtype=float)
        self._graphs: dict[int, int] = {}
        self._last_g: int | None = None
        self.owner, self.is_cut = self._assign(self.switches)
        self.event_times = np.zeros(0) if event_times is None else np.asarray(event_times, float)
        if self.event_times.size and np.any(np.diff(self.event_times) < 0):
            raise ValueError("event_times must be sorted")
        self.ev_owner, self.ev_cut = self._assign(self.event_times)
        #: intervals (RK4 steps) handed out so far: n_steps plus one per cut
        self.intervals = 0

    def step_end(self, k: int) -> float:
        """The end of step k [s]."""
        return min((k + 1) * self.dt, self.t_final)

    def _assign(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each instant, the step that meets it (the first k with s < b_k - tol; past
        the last step: n_steps) and whether it cuts that step (s > k dt + tol)."""
        dt, tol, last = self.dt, self.tol, self.n_steps - 1
        k = np.maximum(np.floor((s + tol) / dt).astype(np.int64) - 1, 0)
        k = np.minimum(k, last)
        for _ in range(4):  # the float estimate is at most one step off either way
            up = ~(s < np.minimum((k + 1) * dt, self.t_final) - tol) & (k < last)
            k[up] += 1
            down = (k > 0) & (s < np.minimum(k * dt, self.t_final) - tol)
            k[down] -= 1
        beyond = ~(s < np.minimum((k + 1) * dt, self.t_final) - tol)
        cut = (s > k * dt + tol) & ~beyond
        k[beyond] = self.n_steps
        return k, cut

    def graph_at(self, when: np.ndarray) -> np.ndarray:
        """The active graph at each time (the topology's, constant between switches)."""
        segment = np.searchsorted(self.switches, when, side="right")
        out = np.empty(when.shape[0], dtype=np.int64)
        for idx, (seg, t) in enumerate(zip(segment.tolist(), when.tolist())):
            g = self._graphs.get(seg)
            if g is None:
                g = self._graphs[seg] = int(self.topology.index_at(t))
            out[idx] = g
        return out

    def chunk(self, first: int, last: int) -> Chunk:
        """The intervals of steps ``first`` .. ``last - 1`` (chunks must be asked in order,
        without gaps: the SWITCH flag compares with the previous chunk's last graph)."""
        dt, tol = self.dt, self.tol
        ks = np.arange(first, last, dtype=np.int64)
        a_steps = ks * dt
        b_steps = np.minimum((ks + 1) * dt, self.t_final)
        lo, hi = np.searchsorted(self.owner, [first, last], side="left")
        cut = self.is_cut[lo:hi]
        cut_times = [self.switches[lo:hi][cut]]
        cut_steps = [self.owner[lo:hi][cut]]
        elo, ehi = np.searchsorted(self.ev_owner, [first, last], side="left")
        if ehi > elo:
            ecut = self.ev_cut[elo:ehi]
            cut_times.append(self.event_times[elo:ehi][ecut])
            cut_steps.append(self.ev_owner[elo:ehi][ecut])
        starts = np.concatenate([a_steps, *cut_times])
        steps = np.concatenate([ks, *cut_steps])
        is_start = np.zeros(starts.shape[0], bool)
        is_start[: ks.shape[0]] = True
        order = np.lexsort((~is_start, starts, steps))
        starts, steps, is_start = starts[order], steps[order], is_start[order]
        # one interval per instant: cut points within tol of each other (or of the step's
        # start) are one
        keep = np.ones(starts.shape[0], bool)
        keep[1:] = ~((steps[1:] == steps[:-1]) & (starts[1:] - starts[:-1] <= tol))
        starts, steps, is_start = starts[keep], steps[keep], is_start[keep]
        ends = np.empty_like(starts)
        ends[:-1] = starts[1:]
        last_of_step = np.ones(starts.shape[0], bool)
        last_of_step[:-1] = steps[1:] != steps[:-1]
        ends[last_of_step] = b_steps[steps[last_of_step] - first]
        g = self.graph_at(0.5 * (starts + ends))
        flags = np.where(is_start, START, 0) | np.where(last_of_step, END, 0)
        flags |= np.where(is_start & (steps % self.record_every == 0), RECORD, 0)
        prev = np.empty_like(g)
        prev[1:] = g[:-1]
        prev[0] = g[0] if self._last_g is None else self._last_g
        flags |= np.where(g != prev, SWITCH, 0)
        self._last_g = int(g[-1]) if g.shape[0] else self._last_g
        # the events at each interval's start: an event that cuts a step starts its own
        # interval, the others fall on their step's start
        ev_lo = np.full(starts.shape[0], elo, dtype=np.int64)
        ev_hi = np.full(starts.shape[0], elo, dtype=np.int64)
        if ehi > elo:
            times = self.event_times[elo:ehi]
            owners = self.ev_owner[elo:ehi]
            anchor = np.where(self.ev_cut[elo:ehi], times, owners * dt)
            where = np.searchsorted(starts, anchor + tol, side="right") - 1
            counts = np.bincount(where, minlength=starts.shape[0])
            ev_hi = elo + np.cumsum(counts)
            ev_lo = ev_hi - counts
            flags |= np.where(counts > 0, EVENTS, 0)
        self.intervals += int(starts.shape[0])
        return Chunk(first, last, starts, ends, g, flags.astype(np.int64), ev_lo, ev_hi)

    def chunks(self, size: int) -> Any:
        """The whole run in chunks of at most ``size`` steps."""
        for first in range(0, self.n_steps, size):
            yield self.chunk(first, min(first + size, self.n_steps))
