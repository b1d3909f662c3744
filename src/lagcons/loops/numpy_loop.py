"""The closed loop of a law in fleet form, in numpy: the "numpy" and "per_robot" backends.

:class:`NumpyLoop` runs any :class:`~lagcons.control.batched.FleetController` (a law
written for the whole fleet, or a per-robot :class:`~lagcons.control.protocol.Controller`
adapted by :mod:`lagcons.loops.per_robot`). A stage:

1. y = law.signal(t, q, v, x) for every robot;
2. e = the disagreement of y over the active graph, delayed signals from the history
   (:class:`~lagcons.loops.coupling.Coupling`);
3. (tau, x') = law.control(t, q, v, x, e);
4. v' = the plant's forward dynamics under tau (+ an external torque), friction
   included (:meth:`lagcons.Fleet.forward_dynamics`); q' = v.

:meth:`NumpyLoop.step` is the classical RK4 step on these stages.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import real_array
from ..errors import ControllerError, InvalidArgumentError
from .base import FormLoop
from .coupling import Coupling
from .history import SignalHistory, initial_value
from .messages import ARRIVE, SAMPLE, SEND, Messages
from .protocol import LoopSpec

if TYPE_CHECKING:  # pragma: no cover
    from ..control.batched import FleetController

__all__ = ["NumpyLoop", "numpy_backend", "add_external_torque", "rk4_step"]


class NumpyLoop(FormLoop):
    """The closed loop of ``law`` (fleet form) on ``spec``'s fleet and network.

    ``backend`` names the path for the record ("numpy", or "per_robot" for an adapted
    per-robot controller).
    """

    runs_steps = False

    def __init__(self, spec: LoopSpec, law: FleetController, backend: str = "numpy") -> None:
        self.backend = backend
        self.threads = 1
        fleet = spec.fleet
        law.bind(fleet)
        n, m = fleet.n, fleet.m
        k = int(law.signal_size(fleet))
        if k < 1:
            raise ControllerError(
                f"{type(law).__name__}.signal_size = {k}: every robot must send something",
                value=k,
                valid="k >= 1",
            )
        super().__init__(spec, law, k)
        self._check = not getattr(law, "trusted", False)
        self._x = np.zeros(self.size)
        self._q = self.layout.q(self._x)
        self._v = self.layout.v(self._x)
        self._parts = self.layout.parts_of(self._x)
        self._e = np.zeros((n, k))
        self._t = 0.0
        self._tau_eff = np.zeros((n, m))
        self.history: SignalHistory | None = None
        self.messages: Messages | None = None
        if spec.messages is not None:  # sampled: delays act on the messages, not a history
            self.messages = Messages(spec.messages, n, k, spec.graphs)
        else:
            self.coupling = Coupling(
                n, k, spec.graphs, spec.delays, spec.varying_delays, spec.t_final
            )
            if spec.delays is not None:
                max_delay = float(np.max(spec.delays))
                self.history = SignalHistory(n, k, max_delay, initial_history=spec.initial_history)
                self.coupling.history = self.history
        # a sampled-data controller: tau, the state's rates and e held between samples
        self._held: tuple[np.ndarray, list[np.ndarray], np.ndarray] | None = None
        self._sampling = False
        self._stage_buffers = tuple(np.zeros(self.size) for _ in range(4))
        self._out_views: dict[int, tuple[np.ndarray, ...]] = {}

    def _checked(self, value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
        if (
            type(value) is np.ndarray
            and value.shape == shape
            and value.dtype == np.float64
            and (not self._check or np.isfinite(value).all())
        ):
            return value
        if not self._check and isinstance(value, np.ndarray) and value.shape == shape:
            return value
        return real_array(
            value,
            f"{type(self.law).__name__}.{what}",
            shape=shape,
            hint=" (one row per robot)",
        )

    # -- a stage ------------------------------------------------------------------------
    def _views(self, dx: np.ndarray) -> tuple[np.ndarray, ...]:
        views = self._out_views.get(id(dx))
        if views is None or views[0] is not dx:
            lay = self.layout
            views = (dx, lay.q(dx), lay.v(dx), *(lay.part(dx, name) for name in lay.names))
            if len(self._out_views) > 16:
                self._out_views.clear()
            self._out_views[id(dx)] = views
        return views

    def derivative(
        self, t: float, x: np.ndarray, graph: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """x' at time t [s] with graph ``graph`` active; fills :attr:`tau`, :attr:`y`."""
        dx = np.empty(self.size) if out is None else out
        if x is not self._x:
            np.copyto(self._x, x)
        self._stage(t, graph, self._views(dx))
        return dx

    def _stage(self, t: float, graph: int, views: tuple[np.ndarray, ...]) -> None:
        law, fleet = self.law, self.fleet
        q, v, xs = self._q, self._v, self._parts
        y = law.signal(fleet, t, q, v, xs)
        if self._check:
            y = self._checked(y, self._y.shape, "signal")
        np.copyto(self._y, y)
        _, dq, dv, *dparts = views
        if self.spec.control_period is not None and not self._sampling:
            if self._held is None:  # the first stage of a run: the sample at t = 0
                self._sample(t, graph)
            assert self._held is not None
            tau_held, rates_held, e_held = self._held
            np.copyto(self._tau, tau_held)
            for target, rate in zip(dparts, rates_held):
                np.copyto(target, rate)
            np.copyto(self._e, e_held)
        else:
            self._control(t, graph, dparts)
        ext = self.spec.external_torque
        tau_in = self._tau
        if ext is not None:
            tau_in = self._tau_eff
            np.copyto(tau_in, self._tau)
            add_external_torque(ext, t, q, v, fleet.dofs, tau_in)
        fleet.forward_dynamics(q, v, tau_in, out=dv)
        np.copyto(dq, v)

    def _disagreement(self, t: float, graph: int) -> np.ndarray:
        if self.messages is not None:
            return self.messages.disagreement(graph, self._y)
        return self.coupling.disagreement(t, graph, self._y)

    def _control(self, t: float, graph: int, dparts: list[np.ndarray]) -> None:
        """e over the network, then the law: tau into :attr:`tau`, the rates into dparts."""
        law, fleet = self.law, self.fleet
        np.copyto(self._e, self._disagreement(t, graph))
        self._t = t
        result = law.control(fleet, t, self._q, self._v, self._parts, self._e)
        if self._check:
            if not (isinstance(result, tuple) and len(result) == 2):
                raise InvalidArgumentError(
                    f"{type(law).__name__}.control returned {type(result).__name__}; expected "
                    "a tuple (tau (n, m), {part: rate})",
                    value=type(result).__name__,
                    valid="(tau, dict of part rates)",
                )
        tau, rates = result
        if self._check:
            tau = self._checked(tau, self._tau.shape, "control (tau)")
        np.copyto(self._tau, tau)
        if not fleet.uniform:
            self._tau *= fleet.mask
        names = self.layout.names
        if self._check:
            if not isinstance(rates, Mapping) or set(rates) != set(names):
                got = sorted(rates) if isinstance(rates, Mapping) else type(rates).__name__
                raise InvalidArgumentError(
                    f"{type(law).__name__}.control gave state rates for {got}; expected one "
                    f"per state part {list(names)}",
                    value=got,
                    valid=list(names),
                )
        for name, target in zip(names, dparts):
            rate = rates[name]
            if self._check:
                rate = self._checked(rate, target.shape, f"control (rate of {name!r})")
            np.copyto(target, rate)

    def _sample(self, t: float, graph: int) -> None:
        """A sample of the sampled-data controller at the state in the stage buffer: e,
        tau and the state's rates, held until the next sample."""
        dparts = [np.zeros_like(self.layout.part(self._x, name)) for name in self.layout.names]
        y = self.law.signal(self.fleet, t, self._q, self._v, self._parts)  # y at the sample
        np.copyto(self._y, self._checked(y, self._y.shape, "signal") if self._check else y)
        self._sampling = True
        try:
            self._control(t, graph, dparts)
        finally:
            self._sampling = False
        self._held = (self._tau.copy(), dparts, self._e.copy())

    def handle_events(self, t: float, x: np.ndarray, graph: int, lo: int, hi: int) -> None:
        """The run's events lo .. hi - 1, all at time t [s] (state x, graph ``graph``
        active): messages leave (carrying y(t)), arrive, then the controller samples."""
        events = self.spec.events
        kinds = events.kinds[lo:hi]
        payload = events.payload[lo:hi]
        if x is not self._x:
            np.copyto(self._x, x)
        if self.messages is not None:
            sends = payload[kinds == SEND]
            if sends.size:
                y = self.law.signal(self.fleet, t, self._q, self._v, self._parts)
                if self._check:
                    y = self._checked(y, self._y.shape, "signal")
                self.messages.send(sends, y)
            arrivals = payload[kinds == ARRIVE]
            if arrivals.size:
                self.messages.arrive(arrivals)
        if np.any(kinds == SAMPLE):
            self._sample(t, graph)

    def start_network(self, y0: np.ndarray) -> None:
        """At t = 0: the history's default past, and what every receiver holds first
        (y(0), or the initial history's value at t = 0)."""
        if self.history is not None:
            self.history.start(y0)
        if self.messages is not None:
            phi = self.spec.initial_history
            held0 = y0 if phi is None else initial_value(phi, 0.0, self.fleet.n, self.k)
            self.messages.start(held0)
        self._held = None

    def step(
        self, t: float, x: np.ndarray, h: float, graph: int, k1: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """One classical RK4 step of length h [s] from (t, x), k1 = f(t, x), into ``out``."""
        return rk4_step(self._stage_into, self._x, self._stage_buffers, t, x, h, graph, k1, out)

    def _stage_into(self, t: float, graph: int, dx: np.ndarray) -> None:
        self._stage(t, graph, self._views(dx))

    # -- the history and the record -------------------------------------------------------
    def push_history(
        self, t: float, x: np.ndarray, k1: np.ndarray, left: np.ndarray | None
    ) -> None:
        """The history's sample at t: y from the last stage (that of x), its rates from k1
        (and from ``left``, the old graph's derivative, at a switch)."""
        hist = self.history
        assert hist is not None
        y, d_left, d_right = hist.next_slot(t)
        np.copyto(y, self._y)
        d_right[...] = self._signal_rate(t, x, k1)
        if left is None:
            np.copyto(d_left, d_right)
        else:
            d_left[...] = self._signal_rate(t, x, left)

    def _signal_rate(self, t: float, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        lay = self.layout
        rate = self.law.signal_rate(
            self.fleet, t, lay.q(x), lay.v(x), lay.parts_of(x), lay.v(dx), lay.parts_of(dx)
        )
        return self._checked(rate, self._y.shape, "signal_rate") if self._check else rate

    def outputs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The law's outputs at x, after :meth:`derivative` of x (its t and e)."""
        lay = self.layout
        got = self.law.outputs(self.fleet, self._t, lay.q(x), lay.v(x), lay.parts_of(x), self._e)
        out = {}
        for name, value in got.items():
            arr = np.asarray(value, dtype=float)
            if arr.ndim == 0 or arr.shape[0] != self.fleet.n:
                raise InvalidArgumentError(
                    f"{type(self.law).__name__}.outputs[{name!r}] has shape {arr.shape}; "
                    f"expected (n, ...) = ({self.fleet.n}, ...)",
                    value=arr.shape,
                    valid=f"({self.fleet.n}, ...)",
                )
            out[str(name)] = arr
        if self.messages is not None:  # what each robot holds from its in-neighbours
            out["received"] = self.messages.received()
        return out

    def run_steps(self, x: np.ndarray, schedule: Any, recorder: Any) -> int:  # pragma: no cover
        """Not offered (:attr:`runs_steps` is False): the integrator steps this loop."""
        raise NotImplementedError("NumpyLoop does not run steps itself")


def rk4_step(
    stage: Callable[[float, int, np.ndarray], None],
    stage_x: np.ndarray,
    buffers: tuple[np.ndarray, ...],
    t: float,
    x: np.ndarray,
    h: float,
    graph: int,
    k1: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """The classical RK4 step of length h from (t, x) given k1 = f(t, x): ``stage(t, g, dx)``
    evaluates f at the state held in ``stage_x`` into dx; x + h/6 (k1 + 2 k2 + 2 k3 + k4)
    goes into ``out`` (not x)."""
    _, k2, k3, k4 = buffers
    half = 0.5 * h
    np.multiply(k1, half, out=stage_x)
    stage_x += x
    stage(t + half, graph, k2)
    np.multiply(k2, half, out=stage_x)
    stage_x += x
    stage(t + half, graph, k3)
    np.multiply(k3, h, out=stage_x)
    stage_x += x
    stage(t + h, graph, k4)
    # x + h/6 (k1 + 2 (k2 + k3) + k4), accumulated in k2
    k2 += k3
    k2 *= 2.0
    k2 += k1
    k2 += k4
    np.multiply(k2, h / 6.0, out=out)
    out += x
    return out


def add_external_torque(
    ext: Callable[..., Any], t: float, q: np.ndarray, v: np.ndarray, dofs: Any, out: np.ndarray
) -> None:
    """out[i, :m_i] += ext(t, i, q_i, v_i) for every robot, each value checked."""
    for i, d in enumerate(dofs):
        d = int(d)
        extra = ext(t, i, q[i, :d].copy(), v[i, :d].copy())
        if not (
            type(extra) is np.ndarray
            and extra.dtype == np.float64
            and extra.shape == (d,)
            and np.isfinite(extra).all()
        ):
            extra = real_array(
                extra,
                f"external_torque(t={t:.6g}, i={i}, q, v)",
                shape=(d,),
                hint=": one torque per joint [N m]",
            )
        out[i, :d] += extra


def numpy_backend(
    form: Callable[[LoopSpec], FleetController], backend: str = "numpy"
) -> Callable[[LoopSpec], NumpyLoop]:
    """A backend-table builder: the numpy loop of the fleet form ``form(spec)``."""

    def build(spec: LoopSpec) -> NumpyLoop:
        from .leaders import numpy_loop  # leader vertices: lagcons.loops.leaders

        return numpy_loop(spec, form(spec), backend=backend)

    return build
