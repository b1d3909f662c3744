"""The compiled fleet kernel (``lagcons.sim._kernel``, C++ on Pinocchio): the paper's closed
loop in whole RK4 steps, with the numpy kernel (:class:`NetworkDynamics`) as its reference.

:class:`CompiledNetworkDynamics` is a :class:`NetworkDynamics` whose stage evaluation and
RK4 steps run in C++; everything else (the state layout, the recording, the outputs) is the
numpy kernel's. It covers the paper's controller with everything simulate gives it:
switching graphs, constant delays (the kernel keeps the Hermite history of xi itself, like
:class:`~lagcons.sim.history.XiHistory`), an initial history and an external torque (both
Python callables, called from C++ at every stage, exactly where the numpy kernel calls
them). Robots are split across a thread pool inside each stage; results are bit-identical
for any thread count.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.gains import BoundGains
from .simulator import ExternalTorque, NetworkDynamics

__all__ = [
    "CompiledKernelUnavailable",
    "CompiledNetworkDynamics",
    "compiled_available",
    "compiled_missing",
]

_kernel: Any = None
_import_error: str | None = None
try:
    import pinocchio as _pin  # noqa: F401  (loads libpinocchio_default before the kernel)

    from . import _kernel  # type: ignore[attr-defined,no-redef]
except ImportError as exc:  # not built (install without a compiler, LAGCONS_BUILD_KERNEL=0)
    _import_error = f"{type(exc).__name__}: {exc}"


class CompiledKernelUnavailable(UserWarning):
    """The compiled kernel is not built: lagcons runs the paper's controller on numpy."""


_warned = False


def compiled_available() -> bool:
    """Whether the compiled kernel was built and imports."""
    return _kernel is not None


def compiled_missing() -> str:
    """Why the compiled kernel is unavailable, naming the missing piece ('' when it is built)."""
    if _kernel is not None:
        return ""
    return (
        "the compiled kernel lagcons.sim._kernel is not built or does not import "
        f"({_import_error}); reinstall lagcons with a C++17 compiler "
        "(pip install -e . builds it against the installed pin, with pybind11 and "
        "cmeel-eigen as build requirements; LAGCONS_BUILD_KERNEL=0 skips it)"
    )


def warn_numpy_fallback() -> None:
    """Say once per process that the paper's controller runs on numpy, and why."""
    global _warned
    if _warned:
        return
    _warned = True
    warnings.warn(
        f"lagcons runs on its numpy kernel: {compiled_missing()}",
        CompiledKernelUnavailable,
        stacklevel=4,
    )


def default_threads() -> int:
    """The machine's cores available to this process."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _gain_mode(scalar: float | None, mats: Sequence[np.ndarray]) -> tuple[int, float, np.ndarray]:
    """(mode, scalar, negated values): 0 scalar k I, 1 diagonal, 2 full matrices."""
    if scalar is not None:
        return 0, float(scalar), np.zeros(0)
    if all(np.all(G == np.diag(np.diag(G))) for G in mats):
        return 1, 0.0, -np.concatenate([np.diag(G) for G in mats])
    return 2, 0.0, -np.concatenate([np.asarray(G, dtype=float).ravel() for G in mats])


class _KernelHistory:
    """The delay history held by the C++ kernel, as simulate sees it (``start``, ``count``,
    ``nbytes``); samples are pushed by :meth:`CompiledNetworkDynamics.compiled_push_history`
    and by the kernel's own runs of steps."""

    def __init__(self, kernel: Any, n: int, m: int) -> None:
        self._kernel = kernel
        self.n, self.m = n, m

    def start(self, xi0: np.ndarray) -> None:
        """Set xi(0), the default history for t < 0, and drop every sample."""
        self._kernel.history_start(np.ascontiguousarray(xi0, dtype=float).reshape(-1))

    @property
    def count(self) -> int:
        """Number of samples held."""
        return int(self._kernel.history_count)

    @property
    def nbytes(self) -> int:
        """Memory held by the buffers [bytes]."""
        return int(self._kernel.history_bytes)


class CompiledNetworkDynamics(NetworkDynamics):
    """:class:`NetworkDynamics` evaluated by the C++ kernel.

    :meth:`derivative` fills :attr:`tau`, :attr:`s`, :attr:`y` and the s energy like the
    numpy kernel; :meth:`compiled_rk4` is one RK4 step, :meth:`compiled_run` whole steps
    on one graph, in place, and :meth:`compiled_push_history` the delay history's sample
    at a step boundary. Arguments as for :class:`NetworkDynamics`, plus ``threads`` (None:
    the machine's cores, :func:`default_threads`).
    """

    #: A thread takes at least this many robots (fewer: handing out the work costs more
    #: than it saves; benchmarks/simulator_performance.py, section threads).
    MIN_ROBOTS_PER_THREAD = 12

    def __init__(
        self,
        robots: Sequence[Any],
        gains: BoundGains,
        graphs: Sequence[Any],
        threads: int | None = None,
        delays: np.ndarray | None = None,
        external_torque: ExternalTorque | None = None,
        initial_history: Any = None,
    ) -> None:
        if _kernel is None:
            raise RuntimeError(compiled_missing())
        super().__init__(
            robots,
            gains,
            graphs,
            delays=delays,
            external_torque=external_torque,
            initial_history=initial_history,
        )
        n, m = self.n, self.m
        k_mode, k_scalar, neg_k = _gain_mode(gains.K_scalar, gains.K)
        g_mode, g_scalar, neg_g = _gain_mode(gains.Gamma_scalar, gains.Gamma)
        kern = _kernel.Kernel(
            n, m, float(self.alpha), k_mode, k_scalar, neg_k, g_mode, g_scalar, neg_g,
            bool(self._friction),
        )  # fmt: skip
        texts: dict[int, str] = {}
        armature = self._armature if self._armature is not None else np.zeros((n, m))
        for i, r in enumerate(self.robots):
            lay = r.layout
            text = texts.get(id(r.model))
            if text is None:
                text = texts[id(r.model)] = r.model.saveToString()
            kern.add_robot(
                text, self.p[i], int(self.theta_offsets[i]), lay.columns, lay.n_body,
                lay.p_full, lay.damping_rows, lay.damping_flat, lay.coulomb_rows,
                lay.coulomb_flat, lay.armature_rows, lay.armature_flat,
                float(lay.friction_velocity), lay.plain_q, lay.plain_v, lay.cos_q, lay.sin_q,
                lay.cont_v, self._D[i], self._Fc[i], self._inv_vf[i], armature[i],
            )  # fmt: skip
        delayed = self._add_graphs(kern, graphs, delays)
        kern.finish(self.size)
        self._kernel = kern
        numpy_history = self.history
        if not delayed:  # no positive delay on any edge (delays=0): no history to keep
            self.history = None
        elif numpy_history is not None:
            # the kernel keeps the samples; phi(t) is validated as the numpy history does
            self.history = _KernelHistory(kern, n, m)  # type: ignore[assignment]
            if initial_history is not None:
                kern.set_initial_history(
                    lambda t: np.ascontiguousarray(numpy_history._initial(t), float).reshape(-1)
                )
        if external_torque is not None:
            kern.set_external(self._external_into)
        self.threads = 1
        self.set_threads(default_threads() if threads is None else threads)
        self._energy = np.zeros(n)
        self._tau_flat = self.tau.reshape(-1)
        self._s_flat = self._W[0]
        self._xi_flat = self._W[4]

    def _add_graphs(self, kern: Any, graphs: Sequence[Any], delays: np.ndarray | None) -> int:
        """Each graph's z' rows as CSR over the kernel's sources: -alpha v (columns 0..n-1),
        xi (n..2n-1), then the delayed sources xi_j(t - T) (2n + p), one per distinct (T, j)
        on the edges of any graph: z'_i = -alpha v_i - deg_i xi_i + sum_j w_ij xi_j(t - T_ij).
        Returns the number of delayed sources."""
        n = self.n
        edges = [tuple(np.asarray(a) for a in g.edge_arrays()) for g in graphs]
        pairs: set[tuple[float, int]] = set()
        for rows, cols, _ in edges:
            if delays is not None:
                for d, j in zip(delays[rows, cols].tolist(), cols.tolist()):
                    if d > 0:
                        pairs.add((float(d), int(j)))
        ordered = sorted(pairs)
        slot = {pair: 2 * n + p for p, pair in enumerate(ordered)}
        kern.set_delays(
            np.array([d for d, _ in ordered], dtype=float),
            np.array([j for _, j in ordered], dtype=np.int64),
            float(np.max(delays)) if delays is not None else 0.0,
        )
        from scipy.sparse import csr_matrix

        for rows, cols, w in edges:
            w = np.asarray(w, dtype=float)
            deg = np.zeros(n)
            np.add.at(deg, rows, w)
            if delays is not None:
                d = delays[rows, cols].tolist()
                src = [slot[(float(a), int(j))] if a > 0 else n + int(j) for a, j in zip(d, cols)]
            else:
                src = (n + cols).tolist()
            lap = csr_matrix(
                (
                    np.concatenate([np.ones(n), -deg, w]),
                    (
                        np.concatenate([np.arange(n), np.arange(n), rows]),
                        np.concatenate([np.arange(n), n + np.arange(n), src]).astype(np.int64),
                    ),
                ),
                shape=(n, 2 * n + len(ordered)),
            )
            lap.sum_duplicates()
            lap.sort_indices()
            kern.add_graph(
                lap.indptr.astype(np.int64), lap.indices.astype(np.int64), lap.data.astype(float)
            )
        return len(ordered)

    def _external_into(self, t: float, q: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """The kernel's external-torque hook: every robot's torque at time t into out (n, m)."""
        out[...] = 0.0
        self._add_external_to(t, q, v, out)

    def set_threads(self, threads: int) -> int:
        """Split the robots across up to ``threads`` threads inside a stage (at least
        :attr:`MIN_ROBOTS_PER_THREAD` robots each; results are the same for any count);
        returns the count used."""
        used = max(1, min(int(threads), self.n // self.MIN_ROBOTS_PER_THREAD))
        self._kernel.threads = used
        self.threads = used
        return used

    def derivative(
        self, t: float, x: np.ndarray, graph_index: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph_index`` active; fills :attr:`tau`, :attr:`s`."""
        dx = np.empty(self.size) if out is None else out
        if x is not self._x:
            np.copyto(self._x, x)
        self._kernel.derivative(
            self._x, float(t), int(graph_index), dx, self._tau_flat, self._s_flat,
            self._xi_flat, self._energy,
        )  # fmt: skip
        return dx

    def compiled_push_history(self, t: float, k1: np.ndarray, left: np.ndarray | None) -> None:
        """The delay history's sample at step boundary t [s], after :meth:`derivative` there
        gave ``k1`` (and ``left``, the old graph's derivative at a switch, or None)."""
        self._kernel.push_history(float(t), k1, left)

    def s_energy(self, x: np.ndarray) -> np.ndarray:
        """0.5 s_i^T M_i(q_i) s_i [J], shape (n,) (see :meth:`NetworkDynamics.s_energy`)."""
        if x is self._x or np.array_equal(x, self._x):
            return self._energy.copy()
        return super().s_energy(x)

    def compiled_rk4(
        self,
        t: float,
        x: np.ndarray,
        h: float,
        graph_index: int,
        k1: np.ndarray,
        out: np.ndarray,
    ) -> np.ndarray:
        """One RK4 step of length h [s] from (t, x), k1 = f(t, x) given, into ``out``."""
        self._kernel.rk4(x, float(t), float(h), int(graph_index), k1, out)
        return out

    def compiled_run(
        self, x: np.ndarray, first: int, last: int, dt: float, t_final: float, graph_index: int
    ) -> int:
        """Steps ``first`` .. ``last - 1`` (step k from k dt to min((k + 1) dt, t_final)) on
        one graph, in place on x; returns the steps done (it stops after a step where the
        state leaves (-1e10, 1e10))."""
        return int(self._kernel.run(x, first, last, float(dt), float(t_final), int(graph_index)))

    def compiled_run_recording(
        self,
        x: np.ndarray,
        first: int,
        last: int,
        dt: float,
        t_final: float,
        graph_index: int,
        every: int,
        rec: Any,
    ) -> int:
        """:meth:`compiled_run`, recording the steps with ``step % every == 0`` (at their
        start) into the simulator's recorder ``rec`` (its arrays; ``rec.k`` advances)."""
        done, written = self._kernel.run_recording(
            x, first, last, float(dt), float(t_final), int(graph_index), int(every), rec.k,
            rec.t, rec.q, rec.v, rec.tau, rec.y, rec.x, rec.g, rec.outputs["s"],
            rec.outputs["s_energy"],
        )  # fmt: skip
        rec.k += int(written)
        return int(done)

    def pinocchio_floor(self, loops: int = 200, repeats: int = 5, *, form_y: bool = False) -> float:
        """The C++-only floor [s per RK4 step]: the rigid-body work of one step (4 stages x
        n robots) timed inside the kernel, on the inputs of the last evaluated stage; the
        best of ``repeats`` timings of ``loops`` steps. What runs: the O(n) Slotine-Li pass
        and aba; ``form_y=True``: two computeJointTorqueRegressor calls and aba instead
        (forming Y, as the numpy kernel and issue 13's C++ prototype do)."""
        return float(self._kernel.pinocchio_floor(int(loops), int(repeats), int(form_y)))
