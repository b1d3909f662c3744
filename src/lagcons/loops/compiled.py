"""The compiled closed loop: a law's C++ form run in whole RK4 steps (the "compiled" backend).

:class:`CompiledLoop` is the kernel's ``ClosedLoop`` (``src/kernel/loop.hpp``) behind the
:class:`~lagcons.loops.protocol.ClosedLoop` protocol. The law's fleet form (numpy) gives
what is not numerics (the state layout, the initial state, the step-size stiffness, the
Lyapunov terms, the names of the outputs); its C++ form runs every stage. The kernel
keeps the delay history itself and executes whole chunks of the step schedule,
switches included (:meth:`CompiledLoop.run_steps`); a user's external torque and
initial history stay Python callables, called from C++ (with the GIL) exactly where the
numpy loop calls them. Robots are split across the fleet's thread pool inside each
stage; results are bit-identical for any thread count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import kernel
from .backends import BackendUnavailable
from .base import FormLoop
from .coupling import delayed_sources
from .history import initial_value
from .numpy_loop import add_external_torque
from .protocol import LoopSpec

if TYPE_CHECKING:  # pragma: no cover
    from ..control.batched import FleetController

__all__ = ["CompiledLoop", "compiled_backend", "MIN_ROBOTS_PER_THREAD", "gain_spec"]

#: A thread takes at least this many robots (fewer: handing out the work costs more than
#: it saves; benchmarks/simulator_performance.py, section threads).
MIN_ROBOTS_PER_THREAD = 12


def gain_spec(gain: Any) -> Any:
    """The kernel's Gain of a :class:`~lagcons.control.gains.FleetGain`."""
    mode, scalar, values = gain.spec()
    return kernel.module().Gain(mode=mode, scalar=scalar, values=[float(v) for v in values])


class _History:
    """The delay history the kernel keeps, as the simulator sees it (``start``, ``count``,
    ``nbytes``)."""

    def __init__(self, native: Any) -> None:
        self._native = native

    def start(self, y0: np.ndarray) -> None:
        """Set y(0), the default history before t = 0, and drop every sample."""
        self._native.history_start(np.ascontiguousarray(y0, dtype=float).reshape(-1))

    @property
    def count(self) -> int:
        """Number of samples held."""
        return int(self._native.history_count)

    @property
    def nbytes(self) -> int:
        """Memory held by the buffers [bytes]."""
        return int(self._native.history_bytes)


class CompiledLoop(FormLoop):
    """The compiled closed loop of a law (module docstring).

    ``form`` is the law's fleet form on ``spec.fleet``; ``native_law(fleet_model, form)``
    builds its C++ form; ``output_names`` names the C++ form's outputs in order.
    """

    runs_steps = True
    backend = "compiled"

    def __init__(
        self,
        spec: LoopSpec,
        form: FleetController,
        native_law: Callable[[Any, Any], Any],
        output_names: Sequence[str],
    ) -> None:
        fleet = spec.fleet
        form.bind(fleet)
        super().__init__(spec, form, int(form.signal_size(fleet)))
        native_fleet = fleet.native_model()
        law = native_law(native_fleet, form)
        if 2 * fleet.n * fleet.m + int(law.n_state) != self.size or self.k != int(law.k):
            raise AssertionError("the compiled law's layout differs from its fleet form's")
        self.output_names: tuple[str, ...] = tuple(output_names)
        if len(self.output_names) != len(law.output_widths):
            raise AssertionError("the compiled law's outputs differ from the names given")
        self.native = kernel.module().ClosedLoop(fleet=native_fleet, law=law)
        self.history: _History | None = None
        self._setup_network()
        if spec.external_torque is not None:
            self.native.set_external(external=self._external_into)
        threads = kernel.default_threads() if spec.threads is None else int(spec.threads)
        self.threads = max(1, min(threads, fleet.n // MIN_ROBOTS_PER_THREAD))
        self.native.set_threads(threads=self.threads)
        n = fleet.n
        self._outputs = [np.zeros((n, w)) if w > 1 else np.zeros(n) for w in law.output_widths]
        if spec.messages is not None:  # what each robot holds from its in-neighbours
            self.output_names += ("received",)
            self._outputs.append(np.zeros((n, int(self.native.received_width), self.k)))

    def _setup_network(self) -> None:
        """The coupling the kernel evaluates: the graphs as CSR over its sources, the delayed
        sources (constant or varying delays) and the history, or the messages of a sampled
        network; the events; a sampled-data controller."""
        spec, n = self.spec, self.fleet.n
        column: Callable[[int, int, float], int]
        if spec.messages is not None:  # sampled: delays act on the messages, no history
            self.native.set_delays(values=[], robots=[], max_delay=0.0)
            column, n_sources = (lambda i, j, d: j), 0
        elif spec.varying_delays is not None:
            from ..network.delay_models import DelayTable

            models = spec.varying_delays.models
            edges = sorted(e for e, m in models.items() if m.upper > 0)
            table = DelayTable([models[e] for e in edges], spec.t_final)
            self.native.set_delays(
                values=[models[e].upper for e in edges],
                robots=[j for _, j in edges],
                max_delay=max((models[e].upper for e in edges), default=0.0),
            )
            slot = {e: n + s for s, e in enumerate(edges)}
            column, n_sources = (lambda i, j, d: slot.get((i, j), j)), len(edges)
        else:
            sources = delayed_sources(spec.graphs, spec.delays)
            self.native.set_delays(
                values=[d for d, _ in sources],
                robots=[j for _, j in sources],
                max_delay=float(np.max(spec.delays)) if spec.delays is not None else 0.0,
            )
            pairs = {pair: n + p for p, pair in enumerate(sources)}
            column, n_sources = (lambda i, j, d: pairs[(d, j)] if d > 0 else j), len(sources)
        for g in spec.graphs:
            self._add_graph(g, column, n_sources)
        if spec.varying_delays is not None and n_sources:
            self._set_table(table)
        if spec.messages is not None:
            self._set_messages(spec.messages)
        elif n_sources:
            self.history = _History(self.native)
            if spec.initial_history is not None:
                phi, k = spec.initial_history, self.k
                self.native.set_initial_history(
                    phi=lambda t: np.ascontiguousarray(initial_value(phi, t, n, k)).reshape(-1)
                )
        if spec.events is not None:
            self.native.set_events(
                kinds=spec.events.kinds.tolist(), payload=spec.events.payload.tolist()
            )
        self.native.sampled_control = spec.control_period is not None

    def _add_graph(self, graph: Any, column: Callable[[int, int, float], int], extra: int) -> None:
        """e = [D - A] over the sources [y; the delayed sources], as CSR (``column(i, j, T)``:
        the source edge (i, j) with constant delay T reads)."""
        from scipy.sparse import csr_matrix

        n = self.fleet.n
        rows, cols, w = (np.asarray(a) for a in graph.edge_arrays())
        w = np.asarray(w, dtype=float)
        deg = np.zeros(n)
        np.add.at(deg, rows, w)
        delays = self.spec.delays
        d = delays[rows, cols].tolist() if delays is not None else [0.0] * rows.size
        src = [column(int(i), int(j), float(a)) for i, j, a in zip(rows, cols, d)]
        lap = csr_matrix(
            (
                np.concatenate([deg, -w]),
                (
                    np.concatenate([np.arange(n), rows]),
                    np.array(list(range(n)) + src, dtype=np.int64),
                ),
            ),
            shape=(n, n + extra),
        )
        lap.sum_duplicates()
        lap.sort_indices()
        self.native.add_graph(
            indptr=lap.indptr.tolist(), indices=lap.indices.tolist(), values=lap.data.tolist()
        )

    def _set_table(self, table: Any) -> None:
        """The delay table in C++; user functions stay a Python hook (once per stage)."""
        spec = table.spec()
        fun = spec["fun"]
        knots = spec.get("rnd_knots", np.zeros(0))
        self.native.set_delay_table(
            constant=spec["constant"],
            slots=list(range(len(spec["constant"]))),
            sin_e=spec["sin"],
            sin_mean=spec["sin_mean"],
            sin_amp=spec["sin_amp"],
            sin_w=spec["sin_w"],
            sin_phase=spec["sin_phase"],
            rnd_e=spec["rnd"],
            rnd_tc=spec.get("rnd_tc", []),
            rnd_mean=spec.get("rnd_mean", []),
            rnd_amp=spec.get("rnd_amp", []),
            rnd_knots=np.ascontiguousarray(knots, dtype=float).reshape(-1),
            fun_e=fun,
            functions=(lambda t: np.array(table.at(float(t))[fun], dtype=float)) if fun else None,
        )

    def _set_messages(self, plan: Any) -> None:
        """The sampled network in C++: its edges, messages, and per graph the CSR of the
        held values' sum (as :class:`~lagcons.loops.messages.Messages`)."""
        n = self.fleet.n
        index = {(int(i), int(j)): e for e, (i, j) in enumerate(plan.edges)}
        graphs = []
        for g in self.spec.graphs:
            rows, cols, w = (np.asarray(a) for a in g.edge_arrays())
            deg = np.zeros(n)
            np.add.at(deg, rows, np.asarray(w, float))
            indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))])
            edges = [index[(int(i), int(j))] for i, j in zip(rows, cols)]
            graphs.append((indptr.tolist(), edges, np.asarray(w, float).tolist(), deg.tolist()))
        self.native.set_messages(
            edge_receiver=plan.edges[:, 0].tolist(),
            edge_sender=plan.edges[:, 1].tolist(),
            edge=plan.edge.tolist(),
            source=plan.source.tolist(),
            send=plan.send.tolist(),
            lost=plan.lost.tolist(),
            graphs=graphs,
        )

    def _external_into(self, t: float, q: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """The kernel's external-torque hook: every robot's torque at time t into out (n, m)."""
        out[...] = 0.0
        add_external_torque(self.spec.external_torque, t, q, v, self.fleet.dofs, out)  # type: ignore[arg-type]

    # -- the protocol -------------------------------------------------------------------
    def derivative(
        self, t: float, x: np.ndarray, graph: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        dx = np.empty(self.size) if out is None else out
        self.native.derivative(x=x, t=float(t), graph=int(graph), dx=dx)
        self.native.last_stage(tau=self._tau, y=self._y)
        return dx

    def step(
        self, t: float, x: np.ndarray, h: float, graph: int, k1: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        self.native.rk4(x=x, k1=k1, t=float(t), h=float(h), graph=int(graph), out=out)
        return out

    def start_network(self, y0: np.ndarray) -> None:
        if self.history is not None:
            self.history.start(y0)
        held0 = y0
        phi = self.spec.initial_history
        if self.spec.messages is not None and phi is not None:
            held0 = initial_value(phi, 0.0, self.fleet.n, self.k)
        self.native.start_network(y0=np.ascontiguousarray(held0, dtype=float).reshape(-1))

    def handle_events(self, t: float, x: np.ndarray, graph: int, lo: int, hi: int) -> None:
        self.native.handle_events(x=x, t=float(t), graph=int(graph), lo=int(lo), hi=int(hi))

    def push_history(
        self, t: float, x: np.ndarray, k1: np.ndarray, left: np.ndarray | None
    ) -> None:
        self.native.push_history(t=float(t), dx=k1, dx_left=left)

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        self.native.outputs(out=self._outputs)
        return {name: a.copy() for name, a in zip(self.output_names, self._outputs)}

    def run_steps(self, x: np.ndarray, schedule: Any, recorder: Any) -> int:
        """Run a chunk of the schedule in place on x, recording into ``recorder``'s arrays."""
        record = self.native.record(
            t=recorder.t,
            q=recorder.q,
            v=recorder.v,
            tau=recorder.tau,
            y=recorder.y,
            x=recorder.x,
            g=recorder.g,
            outputs=[recorder.outputs[name] for name in self.output_names],
            k=recorder.k,
        )
        done, k = self.native.run(
            x=x,
            a=schedule.a,
            b=schedule.b,
            g=schedule.g,
            flags=schedule.flags,
            ev_lo=schedule.ev_lo,
            ev_hi=schedule.ev_hi,
            record=record,
        )
        recorder.k = int(k)
        # the last stage evaluated is inside the step: tau and y are those of x only after
        # the integrator's next derivative (the final sample is recorded after one)
        return int(done)


def compiled_backend(
    form: Callable[[LoopSpec], FleetController],
    native_law: Callable[[Any, Any], Any],
    output_names: Sequence[str],
    refuse: Callable[[LoopSpec], str | None] | None = None,
) -> Callable[[LoopSpec], CompiledLoop]:
    """A backend-table builder: the compiled loop of a law whose fleet form is
    ``form(spec)`` and C++ form ``native_law(fleet_model, form)``; ``refuse(spec)`` names
    what of a run the C++ form cannot do (None: it can)."""

    def build(spec: LoopSpec) -> CompiledLoop:
        if not kernel.available():
            raise BackendUnavailable(kernel.missing(), kernel_missing=True)
        if spec.leaders:
            raise BackendUnavailable(
                "the compiled kernel has no leader vertices yet (leaders run on numpy)"
            )
        reason = refuse(spec) if refuse is not None else None
        if reason:
            raise BackendUnavailable(reason)
        return CompiledLoop(spec, form(spec), native_law, output_names)

    return build
