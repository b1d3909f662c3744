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

from collections.abc import Callable, Mapping, Sequence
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
        self.output_names = tuple(output_names)
        if len(self.output_names) != len(law.output_widths):
            raise AssertionError("the compiled law's outputs differ from the names given")
        self.native = kernel.module().ClosedLoop(fleet=native_fleet, law=law)
        sources = delayed_sources(spec.graphs, spec.delays)
        self.native.set_delays(
            values=[d for d, _ in sources],
            robots=[j for _, j in sources],
            max_delay=float(np.max(spec.delays)) if spec.delays is not None else 0.0,
        )
        slot = {pair: fleet.n + p for p, pair in enumerate(sources)}
        for g in spec.graphs:
            self._add_graph(g, slot)
        self.history = _History(self.native) if sources else None
        if spec.initial_history is not None and sources:
            phi, n, k = spec.initial_history, fleet.n, self.k
            self.native.set_initial_history(
                phi=lambda t: np.ascontiguousarray(initial_value(phi, t, n, k)).reshape(-1)
            )
        if spec.external_torque is not None:
            self.native.set_external(external=self._external_into)
        threads = kernel.default_threads() if spec.threads is None else int(spec.threads)
        self.threads = max(1, min(threads, fleet.n // MIN_ROBOTS_PER_THREAD))
        self.native.set_threads(threads=self.threads)
        n = fleet.n
        self._outputs = [np.zeros((n, w)) if w > 1 else np.zeros(n) for w in law.output_widths]
        self._widths = list(law.output_widths)

    def _add_graph(self, graph: Any, slot: Mapping[tuple[float, int], int]) -> None:
        """e = [D - A_0, -A_delayed] over the sources [y; delayed (T, j)], as CSR."""
        from scipy.sparse import csr_matrix

        n = self.fleet.n
        rows, cols, w = (np.asarray(a) for a in graph.edge_arrays())
        w = np.asarray(w, dtype=float)
        deg = np.zeros(n)
        np.add.at(deg, rows, w)
        delays = self.spec.delays
        if delays is not None:
            d = delays[rows, cols].tolist()
            src = [slot[(float(a), int(j))] if a > 0 else int(j) for a, j in zip(d, cols.tolist())]
        else:
            src = cols.tolist()
        lap = csr_matrix(
            (
                np.concatenate([deg, -w]),
                (
                    np.concatenate([np.arange(n), rows]),
                    np.array(list(range(n)) + src, dtype=np.int64),
                ),
            ),
            shape=(n, n + len(slot)),
        )
        lap.sum_duplicates()
        lap.sort_indices()
        self.native.add_graph(
            indptr=lap.indptr.tolist(), indices=lap.indices.tolist(), values=lap.data.tolist()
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
            x=x, a=schedule.a, b=schedule.b, g=schedule.g, flags=schedule.flags, record=record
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
