"""The compiled fleet kernel (``lagcons.sim._kernel``, C++ on Pinocchio): the paper's closed
loop in whole RK4 steps, with the numpy kernel (:class:`NetworkDynamics`) as its reference.

:class:`CompiledNetworkDynamics` is a :class:`NetworkDynamics` whose stage evaluation and
RK4 steps run in C++; everything else (the state layout, the recording, the outputs) is the
numpy kernel's. It covers the paper's controller without delays and without an external
torque; :func:`compiled_support` says why a run cannot use it.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.gains import BoundGains
from .simulator import NetworkDynamics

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


class CompiledNetworkDynamics(NetworkDynamics):
    """:class:`NetworkDynamics` (no delays, no external torque) evaluated by the C++ kernel.

    :meth:`derivative` fills :attr:`tau`, :attr:`s`, :attr:`y` and the s energy like the
    numpy kernel; :meth:`compiled_rk4` is one RK4 step and :meth:`compiled_run` whole
    steps on one graph, in place.
    """

    #: A thread takes at least this many robots (fewer: fork/join costs more than it saves).
    MIN_ROBOTS_PER_THREAD = 12

    def __init__(
        self,
        robots: Sequence[Any],
        gains: BoundGains,
        graphs: Sequence[Any],
        threads: int | None = None,
    ) -> None:
        if _kernel is None:
            raise RuntimeError(compiled_missing())
        super().__init__(robots, gains, graphs)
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
        from scipy.sparse import csr_matrix

        for prep in self._coupling:
            lap = csr_matrix(prep["zd_matrix"])
            lap.sum_duplicates()
            lap.sort_indices()
            kern.add_graph(
                lap.indptr.astype(np.int64), lap.indices.astype(np.int64), lap.data.astype(float)
            )
        kern.finish(self.size)
        self._kernel = kern
        self.threads = 1
        # one thread unless asked: on this shared 2-core machine 2 OpenMP threads ran 5-18x
        # slower than one (benchmarks/simulator_performance.py) whenever another process
        # held a core
        self.set_threads(1 if threads is None else threads)
        self._energy = np.zeros(n)
        self._tau_flat = self.tau.reshape(-1)
        self._s_flat = self._W[0]
        self._xi_flat = self._W[4]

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
            self._x, int(graph_index), dx, self._tau_flat, self._s_flat, self._xi_flat,
            self._energy,
        )  # fmt: skip
        return dx

    def s_energy(self, x: np.ndarray) -> np.ndarray:
        """0.5 s_i^T M_i(q_i) s_i [J], shape (n,) (see :meth:`NetworkDynamics.s_energy`)."""
        if x is self._x or np.array_equal(x, self._x):
            return self._energy.copy()
        return super().s_energy(x)

    def compiled_rk4(
        self, x: np.ndarray, h: float, graph_index: int, k1: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """One RK4 step of length h [s] from x, k1 = f(t, x) given, into ``out``."""
        self._kernel.rk4(x, float(h), int(graph_index), k1, out)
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

    def pinocchio_floor(self, loops: int = 200, repeats: int = 5) -> float:
        """The C++-only floor [s per RK4 step]: the Pinocchio calls of one step (4 stages x
        n robots x 2 regressor calls and aba) timed inside the kernel, on the inputs of the
        last evaluated stage; the best of ``repeats`` timings of ``loops`` steps."""
        return float(self._kernel.pinocchio_floor(int(loops), int(repeats)))
