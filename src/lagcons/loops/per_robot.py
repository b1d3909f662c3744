"""The per-robot form of a law run in the numpy loop: the "per_robot" backend.

Any :class:`~lagcons.control.protocol.Controller` runs through its per-robot methods
only (``signal``, ``control``, ``signal_rate``, ``outputs``): :class:`PerRobotForm`
presents them as a :class:`~lagcons.control.batched.FleetController` (one call per
robot and method, every value it returns checked, the robot's own rows as read-only
views), which :class:`~lagcons.loops.numpy_loop.NumpyLoop` then runs like any law in
fleet form. It is the definition of the closed loop, used for every controller that
offers no faster form and, for the shipped laws, to test the faster ones.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from ..control.batched import FleetController
from ..control.protocol import Controller
from ..errors import ControllerError, InvalidArgumentError
from .numpy_loop import NumpyLoop
from .protocol import LoopSpec

if TYPE_CHECKING:  # pragma: no cover
    from ..fleet import Fleet
    from ..models.robot import Robot

__all__ = ["PerRobotForm", "fleet_state_layout", "per_robot_backend"]


def fleet_state_layout(
    controller: Controller, robots: Sequence[Robot]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """The controller state's parts and their size on each robot, checked.

    Every robot must list the same part names in the same order, with sizes
    summing to its ``state_size``; else :class:`ControllerError`.
    """
    per_robot = []
    for i, r in enumerate(robots):
        parts = [(str(name), int(size)) for name, size in controller.state_parts(r)]
        total = int(controller.state_size(r))
        if sum(size for _, size in parts) != total or any(size < 0 for _, size in parts):
            raise ControllerError(
                f"{type(controller).__name__}.state_parts(robot {i}) = {parts} does not add up "
                f"to state_size = {total}",
                value=parts,
                valid=f"named parts of sizes >= 0 summing to {total}",
            )
        per_robot.append(parts)
    names = [name for name, _ in per_robot[0]]
    for i, parts in enumerate(per_robot):
        if [name for name, _ in parts] != names:
            raise ControllerError(
                f"{type(controller).__name__}: robot {i} has state parts "
                f"{[name for name, _ in parts]}, robot 0 {names}: every robot needs the same",
                value=parts,
                valid=names,
            )
    return tuple((name, tuple(parts[p][1] for parts in per_robot)) for p, name in enumerate(names))


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.setflags(write=False)
    return view


class PerRobotForm(FleetController):
    """``controller``'s per-robot methods as a law in fleet form, on ``fleet``."""

    def __init__(self, controller: Controller, fleet: Fleet) -> None:
        self.controller = controller
        self.kind = controller.kind
        self.robots = list(fleet.robots)
        self.dofs = [int(d) for d in fleet.dofs]
        controller.bind_fleet(fleet)
        self.leader_smoothness = int(controller.leader_smoothness)
        self.mixed_dof = bool(getattr(controller, "mixed_dof", False))
        self.space = str(getattr(controller, "space", "joint"))
        sizes = {int(controller.signal_size(r)) for r in self.robots}
        if len(sizes) != 1 or min(sizes) < 1:
            raise ControllerError(
                f"{type(controller).__name__}.signal_size differs across the fleet or is < 1 "
                f"({sorted(sizes)}): every robot must send a signal of one length",
                value=sorted(sizes),
                valid="one size k >= 1",
            )
        self.k = sizes.pop()
        self.parts = fleet_state_layout(controller, self.robots)
        self.offsets = {
            name: np.concatenate([[0], np.cumsum(s)]).astype(np.intp) for name, s in self.parts
        }
        self._views: dict[tuple[int, bool], tuple[np.ndarray, list[np.ndarray]]] = {}

    # -- the fleet form of the protocol ----------------------------------------------
    def signal_size(self, fleet: Fleet) -> int:
        return self.k

    def state_parts(self, fleet: Fleet) -> Sequence[tuple[str, Sequence[int]]]:
        return [(name, list(sizes)) for name, sizes in self.parts]

    def _robot_state(self, x: Mapping[str, np.ndarray], i: int) -> np.ndarray:
        pieces = []
        for name, _ in self.parts:
            off = self.offsets[name]
            pieces.append(x[name][off[i] : off[i + 1]])
        if not pieces:
            return np.zeros(0)
        return _read_only(np.concatenate(pieces)) if len(pieces) > 1 else _read_only(pieces[0])

    def _scatter(self, rows: list[np.ndarray], n: int) -> dict[str, np.ndarray]:
        """Per-robot state vectors (r_i,) -> {part: flat, robot by robot}."""
        out: dict[str, np.ndarray] = {}
        start = [0] * n
        for name, sizes in self.parts:
            chunks = []
            for i in range(n):
                chunks.append(rows[i][start[i] : start[i] + sizes[i]])
                start[i] += sizes[i]
            out[name] = np.concatenate(chunks) if chunks else np.zeros(0)
        return out

    def _checked(self, value: Any, shape: tuple[int, ...], method: str, i: int) -> np.ndarray:
        """``value`` as a float array of ``shape``, or one line naming the method and the
        robot. Finiteness is checked once for the fleet (:meth:`_finite`), not per robot."""
        if type(value) is np.ndarray and value.shape == shape and value.dtype == np.float64:
            return value
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            self._refuse(value, shape, method, i)
        if arr.shape != shape:
            self._refuse(arr, shape, method, i)
        return arr

    def _refuse(self, value: Any, shape: tuple[int, ...], method: str, i: int) -> NoReturn:
        shown = np.array2string(np.asarray(value, dtype=object), threshold=8)
        raise InvalidArgumentError(
            f"{type(self.controller).__name__}.{method}(robot {i}) returned {shown}; expected a "
            f"finite array of shape {shape}",
            value=np.shape(value),
            valid=shape,
        )

    def _finite(
        self, rows: Sequence[np.ndarray], stacked: Sequence[np.ndarray], method: str
    ) -> None:
        """One check of every robot's value at once (``stacked``: the rows as the fleet's
        arrays); the first robot with a NaN or inf named."""
        if all(np.isfinite(a).all() for a in stacked):
            return
        for i, row in enumerate(rows):
            if not np.isfinite(row).all():
                self._refuse(row, row.shape, method, i)

    def _rows(self, a: np.ndarray, full: bool = False) -> list[np.ndarray]:
        """Robot i's read-only row of ``a`` (its dof, or the whole row with ``full``). The
        loop hands the same arrays every stage, so their views are made once and kept (with
        the array, so that its id stays its own)."""
        key = (id(a), full)
        cached = self._views.get(key)
        if cached is not None and cached[0] is a:
            return cached[1]
        rows = [_read_only(a[i] if full else a[i, :d]) for i, d in enumerate(self.dofs)]
        if len(self._views) < 16:
            self._views[key] = (a, rows)
        return rows

    def initial_state(self, fleet: Fleet, q0: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
        rows = []
        for i, r in enumerate(self.robots):
            d = self.dofs[i]
            size = int(self.controller.state_size(r))
            x_i = self.controller.initial_state(i, r, q0[i, :d].copy(), v0[i, :d].copy())
            rows.append(self._checked(np.asarray(x_i), (size,), "initial_state", i))
        self._finite(rows, rows, "initial_state")
        return self._scatter(rows, len(self.robots))

    def signal(self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: Any) -> np.ndarray:
        ctrl, k = self.controller, self.k
        qs, vs = self._rows(q), self._rows(v)
        rows = [
            self._checked(
                ctrl.signal_at(i, r, t, qs[i], vs[i], self._robot_state(x, i)), (k,), "signal", i
            )
            for i, r in enumerate(self.robots)
        ]
        y = np.stack(rows)
        self._finite(rows, [y], "signal")
        return y

    def control(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: Any, e: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        ctrl = self.controller
        n = len(self.robots)
        qs, vs, es = self._rows(q), self._rows(v), self._rows(e, full=True)
        tau = np.zeros(q.shape)
        taus, rates = [], []
        for i, r in enumerate(self.robots):
            d = self.dofs[i]
            x_i = self._robot_state(x, i)
            result = ctrl.control(i, r, t, qs[i], vs[i], x_i, es[i])
            if not (isinstance(result, tuple) and len(result) == 2):
                raise InvalidArgumentError(
                    f"{type(ctrl).__name__}.control(robot {i}) returned {type(result).__name__}; "
                    "expected a tuple (tau_i, x_i')",
                    value=type(result).__name__,
                    valid="(tau (m,), x_dot (r_i,))",
                )
            taus.append(self._checked(result[0], (d,), "control (tau)", i))
            tau[i, :d] = taus[-1]
            rates.append(self._checked(result[1], (x_i.size,), "control (x')", i))
        self._finite(taus, [tau], "control (tau)")
        scattered = self._scatter(rates, n)
        self._finite(rates, list(scattered.values()), "control (x')")
        return tau, scattered

    def signal_rate(
        self,
        fleet: Fleet,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        x: Any,
        a: np.ndarray,
        x_dot: Any,
    ) -> np.ndarray:
        ctrl, k = self.controller, self.k
        out = np.zeros((len(self.robots), k))
        rows = []
        for i, r in enumerate(self.robots):
            d = self.dofs[i]
            rate = ctrl.signal_rate_at(
                i,
                r,
                t,
                q[i, :d],
                v[i, :d],
                self._robot_state(x, i),
                a[i, :d],
                self._robot_state(x_dot, i),
            )
            rows.append(self._checked(rate, (k,), "signal_rate", i))
            out[i] = rows[-1]
        self._finite(rows, [out], "signal_rate")
        return out

    def outputs(
        self, fleet: Fleet, t: float, q: np.ndarray, v: np.ndarray, x: Any, e: np.ndarray
    ) -> dict[str, np.ndarray]:
        rows: list[dict[str, np.ndarray]] = []
        for i, r in enumerate(self.robots):
            d = self.dofs[i]
            got = self.controller.outputs(
                i, r, t, q[i, :d], v[i, :d], self._robot_state(x, i), e[i]
            )
            rows.append({str(name): np.asarray(a, dtype=float) for name, a in got.items()})
        names = list(rows[0])
        for i, row in enumerate(rows):
            if list(row) != names or any(row[k].shape != rows[0][k].shape for k in names):
                raise InvalidArgumentError(
                    f"{type(self.controller).__name__}.outputs(robot {i}) gave "
                    f"{ {k: a.shape for k, a in row.items()} }, robot 0 "
                    f"{ {k: a.shape for k, a in rows[0].items()} }: every robot needs the same",
                    value=list(row),
                    valid=names,
                )
        return {name: np.stack([row[name] for row in rows]) for name in names}

    def stiffness(self, fleet: Fleet) -> np.ndarray:
        return np.array([float(self.controller.stiffness(i, r)) for i, r in enumerate(self.robots)])

    # -- leaders: robot 0 stands in for the model a leader's signal may need ---------------
    def leader_size(self, fleet: Fleet) -> int:
        return int(self.controller.leader_size(self.robots[0]))

    def leader_signal(
        self, fleet: Fleet, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        return self._leader("leader_signal", t, q0, v0, a0)

    def leader_signal_rate(
        self, fleet: Fleet, t: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
    ) -> np.ndarray:
        return self._leader("leader_signal_rate", t, q0, v0, a0)

    def _leader(self, method: str, t: float, *motion: np.ndarray) -> np.ndarray:
        """The controller's ``method`` (what a leader sends, or its rate), checked."""
        value = getattr(self.controller, method)(self.robots[0], t, *motion)
        value = self._checked(value, (self.k,), method, 0)
        self._finite([value], [value], method)
        return value

    def check_network(self, spec: Any) -> None:
        self.controller.check_network(spec)

    def lyapunov_terms(self, fleet: Fleet) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        return self.controller.lyapunov_terms(self.robots)

    def to_dict(self) -> dict[str, Any]:
        return self.controller.to_dict()


def per_robot_backend(controller: Controller) -> Callable[[LoopSpec], NumpyLoop]:
    """A backend-table builder: ``controller``'s per-robot methods in the numpy loop (with
    the leaders' vertices when the run has leaders, :mod:`lagcons.loops.leaders`)."""

    def build(spec: LoopSpec) -> NumpyLoop:
        from .leaders import numpy_loop

        return numpy_loop(spec, PerRobotForm(controller, spec.fleet), backend="per_robot")

    return build
