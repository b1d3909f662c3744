"""The recorded result of a simulation, its metrics, and its file format.

Axis order, everywhere: time first, then robot, then joint.
``q.shape == (N, n, m)``: N recorded instants, n robots, m joints.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidArgumentError, ShapeError, TrajectoryFileError

__all__ = ["Trajectory", "atomic_write_bytes"]

_FORMAT = "lagcons-trajectory"
_FORMAT_VERSION = 1
_ARRAYS = ("t", "q", "v", "z", "s", "tau", "graph_index", "graph_adjacency", "s_energy")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulation record.

    Attributes
    ----------
    t: (N,) recorded times [s].
    q, v: (N, n, m) joint positions [rad or m] and velocities.
    z: (N, n, m) the dynamic-feedback states z_i.
    s: (N, n, m) s_i = v_i - z_i.
    tau: (N, n, m) control torques [N m or N] (without any external torque).
    theta_hat: (N, n, p) parameter estimates, or a list of n arrays (N, p_i)
        when the robots have different parameter counts.
    graph_index: (N,) index of the graph active on [t_k, next switch).
    graph_adjacency: (K, n, n) adjacency matrices of the topology's graphs;
        w_ij > 0 means robot i receives from robot j.
    s_energy: (N, n) s_i^T M_i(q_i) s_i / 2 at each recorded time.
    theta_true: the robots' true parameters (n arrays (p_i,)).
    gamma_inverse: Gamma_i^-1 (n arrays (p_i, p_i)).
    robot_names: (n,) names.
    settings: the run's settings (gains, dt, topology and seed, delays,
        library versions, wall time), JSON-compatible.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    z: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray | list[np.ndarray]
    graph_index: np.ndarray
    graph_adjacency: np.ndarray
    s_energy: np.ndarray
    theta_true: list[np.ndarray]
    gamma_inverse: list[np.ndarray]
    robot_names: list[str]
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            arr = np.asarray(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if isinstance(self.theta_hat, np.ndarray):
            self.theta_hat.setflags(write=False)
        else:
            for a in self.theta_hat:
                a.setflags(write=False)
        self._check_shapes()

    def _check_shapes(self) -> None:
        """Each array's shape agrees with N (t), n (robot_names) and m (q); else ShapeError."""
        (N,) = _shape("t", self.t, (None,), "N")
        n = len(self.robot_names)
        m = _shape("q", self.q, (N, n, None), "N n m")[2]
        for name in ("v", "z", "s", "tau"):
            _shape(name, getattr(self, name), (N, n, m), "N n m")
        if isinstance(self.theta_hat, np.ndarray):
            p = _shape("theta_hat", self.theta_hat, (N, n, None), "N n p")[2]
            ps = [p] * n
        else:
            _count("theta_hat", self.theta_hat, n)
            ps = [
                _shape(f"theta_hat[{i}]", a, (N, None), "N p_i")[1]
                for i, a in enumerate(self.theta_hat)
            ]
        _shape("graph_index", self.graph_index, (N,), "N")
        _shape("graph_adjacency", self.graph_adjacency, (None, n, n), "K n n")
        _shape("s_energy", self.s_energy, (N, n), "N n")
        _count("theta_true", self.theta_true, n)
        _count("gamma_inverse", self.gamma_inverse, n)
        for i, (p_i, th, gi) in enumerate(zip(ps, self.theta_true, self.gamma_inverse)):
            _shape(f"theta_true[{i}]", th, (p_i,), "p_i")
            _shape(f"gamma_inverse[{i}]", gi, (p_i, p_i), "p_i p_i")

    # -- sizes ---------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        """n."""
        return int(self.q.shape[1])

    @property
    def dof(self) -> int:
        """m."""
        return int(self.q.shape[2])

    def theta_hat_of(self, i: int) -> np.ndarray:
        """Robot i's parameter estimates, shape (N, p_i)."""
        if isinstance(self.theta_hat, np.ndarray):
            return self.theta_hat[:, i, :]
        return self.theta_hat[i]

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
        err = self.consensus_error()
        above = np.flatnonzero(err >= tol)
        if above.size == 0:
            return float(self.t[0])
        if above[-1] == err.size - 1:
            return None
        return float(self.t[above[-1] + 1])

    def lyapunov(self) -> np.ndarray:
        """V_i = s_i^T M_i s_i / 2 + dtheta_i^T Gamma_i^-1 dtheta_i / 2, shape (N, n).

        dtheta_i = theta_hat_i - theta_i with the robots' true parameters.
        Along a run, dV_i/dt = -s_i^T K_i s_i (proof of Theorem 1).
        """
        out = np.array(self.s_energy, dtype=float, copy=True)
        for i in range(self.n_robots):
            d = self.theta_hat_of(i) - self.theta_true[i]
            out[:, i] += 0.5 * np.einsum("tp,pq,tq->t", d, self.gamma_inverse[i], d)
        return out

    # -- files ---------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the trajectory to ``path`` (.npz), atomically.

        The file appears complete or not at all: it is written to a temporary
        file in the same folder, flushed, then renamed over ``path``.
        """
        path = Path(path)
        if path.is_dir():
            raise InvalidArgumentError(
                f"cannot save a trajectory to {str(path)!r}: it is a directory",
                value=str(path),
                valid="a file path ending in .npz",
            )
        if path.suffix != ".npz":
            raise InvalidArgumentError(
                f"trajectory files end in .npz, got {path.name!r}", value=str(path), valid="*.npz"
            )
        arrays: dict[str, np.ndarray] = {name: np.asarray(getattr(self, name)) for name in _ARRAYS}
        if isinstance(self.theta_hat, np.ndarray):
            arrays["theta_hat"] = self.theta_hat
        else:
            for i, a in enumerate(self.theta_hat):
                arrays[f"theta_hat_{i}"] = a
        for i, (th, gi) in enumerate(zip(self.theta_true, self.gamma_inverse)):
            arrays[f"theta_true_{i}"] = np.asarray(th)
            arrays[f"gamma_inverse_{i}"] = np.asarray(gi)
        meta = {
            "format": _FORMAT,
            "version": _FORMAT_VERSION,
            "robot_names": list(self.robot_names),
            "theta_hat_stacked": isinstance(self.theta_hat, np.ndarray),
            "settings": self.settings,
        }
        arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)

        def write(f: Any) -> None:
            # numpy's stub types **kwds with its allow_pickle: bool keyword too
            np.savez_compressed(f, **arrays)  # type: ignore[arg-type]

        atomic_write(path, write)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise TrajectoryFileError(
                f"no trajectory file at {str(path)!r}", value=str(path), valid="an existing .npz"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(bytes(data["meta_json"]).decode())
                if meta.get("format") != _FORMAT:
                    raise TrajectoryFileError(
                        f"{str(path)!r} is not a lagcons trajectory",
                        value=meta.get("format"),
                        valid=_FORMAT,
                    )
                n = len(meta["robot_names"])
                arrays = {name: data[name] for name in _ARRAYS}
                if meta["theta_hat_stacked"]:
                    theta_hat: Any = data["theta_hat"]
                else:
                    theta_hat = [data[f"theta_hat_{i}"] for i in range(n)]
                theta_true = [data[f"theta_true_{i}"] for i in range(n)]
                gamma_inverse = [data[f"gamma_inverse_{i}"] for i in range(n)]
        except (KeyError, ValueError, OSError) as exc:
            raise TrajectoryFileError(
                f"cannot read trajectory {str(path)!r}: {exc}",
                value=str(path),
                valid="a file written by Trajectory.save",
            ) from exc
        return cls(
            theta_hat=theta_hat,
            theta_true=theta_true,
            gamma_inverse=gamma_inverse,
            robot_names=list(meta["robot_names"]),
            settings=meta["settings"],
            **arrays,
        )


def atomic_write(path: Path, write: Any) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + rename)."""
    p = Path(path)
    atomic_write(p, lambda f: f.write(data))
    return p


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
