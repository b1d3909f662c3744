"""The recorded result of a simulation, its metrics, and its file format.

Axis order, everywhere: time first, then robot, then joint.
``q.shape == (N, n, m)``: N recorded instants, n robots, m joints.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write
from .._validation import is_integer
from ..errors import InvalidArgumentError, ShapeError
from .trajectory_file import ARRAYS, FORMAT, FORMAT_VERSION, TrajectoryFile, read_v1, read_v2

__all__ = ["Trajectory"]

#: One part of the controller state: its name and its size for each robot.
StateLayout = tuple[tuple[str, tuple[int, ...]], ...]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulation record, for any controller.

    Attributes
    ----------
    t: (N,) recorded times [s].
    q, v: (N, n, m) joint positions [rad or m] and velocities.
    tau: (N, n, m) control torques [N m or N] (without any external torque).
    y: (N, n, k) the signal each robot sent (the paper's xi = v + alpha q).
    x: (N, R) the controllers' states, part by part (see ``state_layout``):
        for each part, robot 0's entries, then robot 1's, ...
    state_layout: ((name, (r_0, ..., r_{n-1})), ...) the parts of the
        controller state and their size on each robot; e.g. the paper's
        controller has ``("z", (m,) * n)`` then ``("theta_hat", (p_i, ...))``.
        :meth:`state` returns a part by name.
    graph_index: (N,) index of the graph active on [t_k, next switch).
    graph_adjacency: (K, n + L, n + L) adjacency matrices of the topology's graphs
        (L leader vertices last, :attr:`n_leaders`); w_ij > 0 means robot i receives
        from vertex j.
    robot_names: (n,) names.
    outputs: other per-robot quantities the controller recorded, by name,
        each (N, n, ...): the adaptive controllers record ``"s"`` (N, n, m)
        and ``"s_energy"`` (N, n), s_i^T M_i(q_i) s_i / 2.
    theta_true: the robots' true parameters (n arrays (p_i,)), for the
        adaptive controllers' Lyapunov function; None otherwise.
    gamma_inverse: Gamma_i^-1 (n arrays (p_i, p_i)), likewise.
    settings: the run's settings (controller, dt, topology and seed, delays,
        library versions, wall time), JSON-compatible.

    The paper's quantities have their own names: :attr:`z`, :attr:`theta_hat`
    (:meth:`theta_hat_of`), :attr:`s`, :attr:`s_energy`.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    y: np.ndarray
    x: np.ndarray
    state_layout: StateLayout
    graph_index: np.ndarray
    graph_adjacency: np.ndarray
    robot_names: list[str]
    outputs: Mapping[str, np.ndarray] = field(default_factory=dict)
    theta_true: list[np.ndarray] | None = None
    gamma_inverse: list[np.ndarray] | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ARRAYS:
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        layout = tuple(
            (str(name), tuple(int(r) for r in sizes)) for name, sizes in self.state_layout
        )
        object.__setattr__(self, "state_layout", layout)
        object.__setattr__(
            self, "outputs", {str(k): _frozen(a) for k, a in dict(self.outputs).items()}
        )
        for name in ("theta_true", "gamma_inverse"):
            arrays = getattr(self, name)
            if arrays is not None:
                object.__setattr__(self, name, [_frozen(a) for a in arrays])
        self._check_shapes()

    def _check_shapes(self) -> None:
        """Each array's shape agrees with N (t), n (robot_names) and m (q); else ShapeError."""
        (N,) = _shape("t", self.t, (None,), "N")
        n = len(self.robot_names)
        m = _shape("q", self.q, (N, n, None), "N n m")[2]
        for name in ("v", "tau"):
            _shape(name, getattr(self, name), (N, n, m), "N n m")
        _shape("y", self.y, (N, n, None), "N n k")
        for name, sizes in self.state_layout:
            _count(f"state_layout part {name!r}", sizes, n)
        R = sum(sum(sizes) for _, sizes in self.state_layout)
        _shape("x", self.x, (N, R), "N R")
        _shape("graph_index", self.graph_index, (N,), "N")
        adj = _shape("graph_adjacency", self.graph_adjacency, (None, None, None), "K V V")
        if adj[1] != adj[2] or adj[1] < n:
            raise ShapeError(
                f"graph_adjacency has shape {adj}, expected (K, V, V) with V = n + L >= n = {n} "
                "(the robots, then the leaders)",
                value=adj,
                valid=(None, n, n),
            )
        for name, a in self.outputs.items():
            if a.ndim < 2 or a.shape[:2] != (N, n):
                raise ShapeError(
                    f"output {name!r} has shape {a.shape}, expected (N, n, ...) = ({N}, {n}, ...)",
                    value=a.shape,
                    valid=(N, n),
                )
        if (self.theta_true is None) != (self.gamma_inverse is None):
            raise ShapeError(
                "theta_true and gamma_inverse are given together or not at all",
                value=(self.theta_true is None, self.gamma_inverse is None),
                valid="both or neither",
            )
        if self.theta_true is not None and self.gamma_inverse is not None:
            _count("theta_true", self.theta_true, n)
            _count("gamma_inverse", self.gamma_inverse, n)
            ps = dict(self.state_layout).get("theta_hat")
            for i, (th, gi) in enumerate(zip(self.theta_true, self.gamma_inverse)):
                p_i = None if ps is None else ps[i]
                _shape(f"theta_true[{i}]", th, (p_i,), "p_i")
                _shape(f"gamma_inverse[{i}]", gi, (p_i, p_i), "p_i p_i")

    # -- sizes ---------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        """n."""
        return int(self.q.shape[1])

    @property
    def n_leaders(self) -> int:
        """L, the leader vertices of the network (the last ones of ``graph_adjacency``)."""
        return int(self.graph_adjacency.shape[1]) - self.n_robots

    @property
    def dof(self) -> int:
        """m."""
        return int(self.q.shape[2])

    @property
    def signal_size(self) -> int:
        """k, the length of each robot's signal y_i."""
        return int(self.y.shape[2])

    @property
    def state_parts(self) -> tuple[str, ...]:
        """The names of the controller state's parts (e.g. ``("z", "theta_hat")``)."""
        return tuple(name for name, _ in self.state_layout)

    @property
    def controller_kind(self) -> str:
        """The recorded controller's kind (``"dynamic_feedback"``, ``"pd"``, ...)."""
        ctrl = self.settings.get("controller")
        kind = ctrl.get("kind") if isinstance(ctrl, dict) else None
        return str(kind) if kind else "unknown"

    # -- the controller state by name ------------------------------------------
    def _part(self, name: str) -> tuple[int, tuple[int, ...]]:
        start = 0
        for part, sizes in self.state_layout:
            if part == name:
                return start, sizes
            start += sum(sizes)
        raise InvalidArgumentError(
            f"this run's controller ({self.controller_kind}) has no state part {name!r}; "
            f"its parts: {', '.join(self.state_parts) or 'none'}",
            value=name,
            valid=list(self.state_parts),
        )

    def state(self, name: str) -> np.ndarray | list[np.ndarray]:
        """A part of the controller state: (N, n, r) when every robot has r entries of it,
        else a list of n arrays (N, r_i)."""
        start, sizes = self._part(name)
        block = self.x[:, start : start + sum(sizes)]
        if len(set(sizes)) == 1:
            return block.reshape(block.shape[0], len(sizes), sizes[0])
        edges = np.concatenate([[0], np.cumsum(sizes)])
        return [block[:, a:b] for a, b in zip(edges[:-1], edges[1:])]

    def state_of(self, name: str, i: int) -> np.ndarray:
        """Robot i's entries of state part ``name``, shape (N, r_i)."""
        start, sizes = self._part(name)
        a = start + sum(sizes[:i])
        return self.x[:, a : a + sizes[i]]

    def output(self, name: str) -> np.ndarray:
        """A recorded output by name, (N, n, ...)."""
        if name not in self.outputs:
            raise InvalidArgumentError(
                f"this run's controller ({self.controller_kind}) recorded no {name!r}; "
                f"it recorded: {', '.join(self.outputs) or 'nothing beyond q, v, tau, y, x'}",
                value=name,
                valid=list(self.outputs),
            )
        return self.outputs[name]

    @property
    def z(self) -> np.ndarray:
        """(N, n, m) the dynamic-feedback states z_i (the paper's controller)."""
        z = self.state("z")
        assert isinstance(z, np.ndarray)  # one size per robot: m
        return z

    @property
    def theta_hat(self) -> np.ndarray | list[np.ndarray]:
        """Parameter estimates: (N, n, p), or n arrays (N, p_i) when p_i differ."""
        return self.state("theta_hat")

    def theta_hat_of(self, i: int) -> np.ndarray:
        """Robot i's parameter estimates, shape (N, p_i)."""
        return self.state_of("theta_hat", i)

    @property
    def s(self) -> np.ndarray:
        """(N, n, m) the adaptive controllers' s_i (the paper's: v_i - z_i)."""
        return self.output("s")

    @property
    def s_energy(self) -> np.ndarray:
        """(N, n) s_i^T M_i(q_i) s_i / 2 at each recorded time."""
        return self.output("s_energy")

    def decimate(self, every: int) -> Trajectory:
        """The same record with one sample in ``every`` (and always the last), e.g. to keep
        many runs of a study on disk. ``every = 1`` returns ``self``."""
        if not is_integer(every, 1):
            raise InvalidArgumentError(
                f"every must be an integer >= 1, got {every!r}", value=every, valid=">= 1"
            )
        if every == 1:
            return self
        keep = np.unique(np.append(np.arange(0, self.t.shape[0], int(every)), self.t.shape[0] - 1))
        return Trajectory(
            t=self.t[keep],
            q=self.q[keep],
            v=self.v[keep],
            tau=self.tau[keep],
            y=self.y[keep],
            x=self.x[keep],
            state_layout=self.state_layout,
            graph_index=self.graph_index[keep],
            graph_adjacency=self.graph_adjacency,
            robot_names=list(self.robot_names),
            outputs={name: a[keep] for name, a in self.outputs.items()},
            theta_true=self.theta_true,
            gamma_inverse=self.gamma_inverse,
            settings={**self.settings, "decimated_every": int(every)},
        )

    # -- metrics -------------------------------------------------------------
    def consensus_error(self) -> np.ndarray:
        """max over i, j and joints of |q_i - q_j|, shape (N,) [rad or m]."""
        return (self.q.max(axis=1) - self.q.min(axis=1)).max(axis=1)

    def velocity_norm(self) -> np.ndarray:
        """max over robots of the Euclidean norm |v_i|, shape (N,)."""
        return np.linalg.norm(self.v, axis=2).max(axis=1)

    def consensus_value(self) -> np.ndarray:
        """The fleet's mean position at the last recorded time, shape (m,)."""
        return self.q[-1].mean(axis=0)

    def time_to_consensus(self, tol: float = 1e-3) -> float | None:
        """First recorded time after which the consensus error stays below ``tol``.

        ``None`` when it is not below ``tol`` at the end.
        """
        from .objective import time_below

        return time_below(self.t, self.consensus_error(), tol)

    # -- what the run agrees on: leaders, formations, task space (sim/objective.py) ------
    @property
    def agreement_space(self) -> str:
        """``"joint"`` (the law agrees on q_i - b_i) or ``"task"`` (on frame positions)."""
        from .objective import agreement_space

        return agreement_space(self)[0]

    @property
    def error_unit(self) -> str:
        """The unit of :meth:`agreement_error` and :meth:`tracking_error`: "rad" or "m"."""
        from .objective import agreement_space

        return agreement_space(self)[1]

    def agreement_error(self) -> np.ndarray:
        """(N,) how far the robots are from agreement on what the law agrees on [rad or m]:
        :meth:`consensus_error` for a joint-space run without offsets; on q_i - b_i with
        offsets; the largest distance between the x_i = p_i - d_i in task space."""
        from .objective import agreement_error

        return agreement_error(self)

    def tracking_error(self) -> np.ndarray | None:
        """(N,) the largest distance of a robot's x_i from the leader [rad or m], or None
        when the run has no leader."""
        from .objective import tracking_error

        return tracking_error(self)

    @property
    def has_lyapunov(self) -> bool:
        """Whether :meth:`lyapunov` is available (an adaptive controller with Gamma_i > 0)."""
        return (
            self.theta_true is not None
            and "s_energy" in self.outputs
            and "theta_hat" in self.state_parts
        )

    def lyapunov(self) -> np.ndarray:
        """V_i = s_i^T M_i s_i / 2 + dtheta_i^T Gamma_i^-1 dtheta_i / 2, shape (N, n).

        dtheta_i = theta_hat_i - theta_i with the robots' true parameters.
        Along a run, dV_i/dt = -s_i^T K_i s_i (proof of Theorem 1). Offered by the
        adaptive controllers (dynamic and static feedback, Gamma_i positive definite).
        """
        if not self.has_lyapunov or self.gamma_inverse is None or self.theta_true is None:
            raise InvalidArgumentError(
                f"lyapunov() needs an adaptive controller's record (s_energy, theta_hat, "
                f"theta_true and Gamma^-1); this run's controller ({self.controller_kind}) "
                "did not record them",
                value=self.controller_kind,
                valid="a run of DynamicFeedbackConsensus or StaticFeedbackConsensus, Gamma > 0",
            )
        out = np.array(self.s_energy, dtype=float, copy=True)
        for i in range(self.n_robots):
            d = self.theta_hat_of(i) - self.theta_true[i]
            out[:, i] += 0.5 * np.einsum("tp,pq,tq->t", d, self.gamma_inverse[i], d)
        return out

    # -- files ---------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the trajectory to ``path`` (.npz, format version 2), atomically; return the
        absolute path.

        The file appears complete or not at all: it is written to a temporary
        file in the same folder, flushed, then renamed over ``path`` (an existing
        file is replaced; a folder, a link or a path under a file is refused with
        :class:`~lagcons.errors.OutputError`). Missing parent folders are created.
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise InvalidArgumentError(
                f"trajectory files end in .npz, got {path.name!r}", value=str(path), valid="*.npz"
            )
        data = self.to_npz_bytes()
        return atomic_write(path, lambda f: f.write(data))

    def to_npz_bytes(self) -> bytes:
        """The bytes of the .npz file :meth:`save` writes (format version 2)."""
        arrays: dict[str, np.ndarray] = {name: np.asarray(getattr(self, name)) for name in ARRAYS}
        for name, a in self.outputs.items():
            arrays[f"output_{name}"] = a
        adaptive = self.theta_true is not None and self.gamma_inverse is not None
        if self.theta_true is not None and self.gamma_inverse is not None:
            for i, (th, gi) in enumerate(zip(self.theta_true, self.gamma_inverse)):
                arrays[f"theta_true_{i}"] = np.asarray(th)
                arrays[f"gamma_inverse_{i}"] = np.asarray(gi)
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "robot_names": list(self.robot_names),
            "settings": self.settings,
            "state_layout": [[name, list(sizes)] for name, sizes in self.state_layout],
            "outputs": list(self.outputs),
            "adaptive": adaptive,
        }
        arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        # numpy's stub types **kwds with its allow_pickle: bool keyword too
        np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
        return buffer.getvalue()

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read a file written by :meth:`save` (format version 1 or 2), checking everything.

        Version 1 files (lagcons 0.1, the dynamic-feedback controller only) are
        converted: z and theta_hat become the state parts, s and s_energy the
        outputs, y = v + alpha q with the recorded alpha.

        Raises
        ------
        TrajectoryFileError
            Naming the file and the problem, when the path is missing, a folder
            or unreadable; the file is not a complete .npz (truncated, bad CRC,
            corrupted zip); it is not a lagcons trajectory or its format
            version is newer than this library reads; an array is missing, has
            the wrong dtype or a shape inconsistent with ``t``, ``robot_names``
            and ``q``; a value is not finite; ``t`` does not strictly increase;
            or a graph index is outside the recorded graphs.
        """
        file = TrajectoryFile(Path(path))
        members = file.members()
        meta = file.meta(members)
        n = len(meta["robot_names"])
        if meta["version"] == 1:
            fields = read_v1(file, members, meta, n)
        else:
            fields = read_v2(file, members, meta, n)
        try:
            traj = cls(robot_names=list(meta["robot_names"]), settings=meta["settings"], **fields)
        except ShapeError as exc:
            file.fail(exc.message, exc.value, exc.valid)
        gi, K = traj.graph_index, traj.graph_adjacency.shape[0]
        file.check(min(traj.q.shape) >= 1, f"it is empty: q has shape {traj.q.shape}", "q")
        file.nowhere(np.diff(traj.t) <= 0, "t does not strictly increase: t[k + 1] <= t[k]")
        file.nowhere((gi < 0) | (gi >= K), f"graph_index is not in [0, K = {K})", gi)
        return traj


def _frozen(a: Any) -> np.ndarray:
    arr = np.asarray(a)
    arr.setflags(write=False)
    return arr


def _shape(
    name: str, array: Any, expected: tuple[int | None, ...], symbols: str
) -> tuple[int, ...]:
    """``array``'s shape, when it matches ``expected`` (None: any size); else ShapeError."""
    shape = tuple(int(d) for d in np.shape(array))
    if len(shape) != len(expected) or any(e not in (None, d) for d, e in zip(shape, expected)):
        want = ", ".join(sym if e is None else str(e) for sym, e in zip(symbols.split(), expected))
        raise ShapeError(
            f"{name} has shape {shape}, expected ({symbols.replace(' ', ', ')}) = ({want})",
            value=shape,
            valid=expected,
        )
    return shape


def _count(name: str, items: Sequence[Any], n: int) -> None:
    """``items`` holds one entry per robot; else ShapeError."""
    if len(items) != n:
        raise ShapeError(
            f"{name} has {len(items)} per-robot arrays, expected n = {n} (one per robot name)",
            value=len(items),
            valid=n,
        )
