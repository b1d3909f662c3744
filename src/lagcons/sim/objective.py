"""What a run agrees on, and how far it is from it: the errors summaries, figures and
studies report, in the run's own units.

A joint-space law agrees on x_i = q_i - b_i [rad] (b_i its formation offsets, 0 without);
a task-space law on x_i = p_i - d_i [m], the frame positions it records (output ``"p"``).
With a leader (output ``"leader"``: q_0(t) or p_0(t) on every robot's row) the target of
every x_i is the leader's coordinate. The errors, per recorded instant:

* :func:`agreement_error`: in joint space max over joints and pairs of |x_i,c - x_j,c|
  [rad] (the paper's consensus error, :meth:`Trajectory.consensus_error`, when there is
  no offset); in task space max over pairs of the distance |x_i - x_j| [m];
* :func:`tracking_error`: max over robots of |x_i,c - x_0,c| [rad] (joint space) or
  |x_i - x_0| [m] (task space); None without a leader.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .trajectory import Trajectory

__all__ = [
    "agreement_space",
    "agreement_coordinates",
    "agreement_error",
    "tracking_error",
    "time_below",
]


def agreement_space(traj: Trajectory) -> tuple[str, str]:
    """("joint", "rad") or ("task", "m"): where the run's law agrees, and the unit."""
    return ("task", "m") if "p" in traj.outputs else ("joint", "rad")


def agreement_coordinates(traj: Trajectory) -> np.ndarray:
    """x_i (N, n, d): q_i or the frame positions p_i, minus the offsets when recorded."""
    space, _ = agreement_space(traj)
    x = np.asarray(traj.outputs["p"] if space == "task" else traj.q, dtype=float)
    if "offset" in traj.outputs:
        x = x - np.asarray(traj.outputs["offset"], dtype=float)
    return x


def agreement_error(traj: Trajectory) -> np.ndarray:
    """(N,) the disagreement of the x_i (module docstring) [rad or m]."""
    x = agreement_coordinates(traj)
    if agreement_space(traj)[0] == "joint":
        return (x.max(axis=1) - x.min(axis=1)).max(axis=1)
    gaps = x[:, :, None, :] - x[:, None, :, :]
    return np.sqrt(np.einsum("tijc,tijc->tij", gaps, gaps)).max(axis=(1, 2))


def tracking_error(traj: Trajectory) -> np.ndarray | None:
    """(N,) the largest distance of an x_i from the leader [rad or m], or None without one."""
    if "leader" not in traj.outputs:
        return None
    gap = agreement_coordinates(traj) - np.asarray(traj.outputs["leader"], dtype=float)
    if agreement_space(traj)[0] == "joint":
        return np.abs(gap).max(axis=(1, 2))
    return np.linalg.norm(gap, axis=2).max(axis=1)


def time_below(t: np.ndarray, error: np.ndarray, tol: float) -> float | None:
    """The first recorded time after which ``error`` stays below ``tol`` (None when it is
    not below at the end)."""
    above = np.flatnonzero(error >= tol)
    if above.size == 0:
        return float(t[0])
    if above[-1] == error.size - 1:
        return None
    return float(t[above[-1] + 1])
