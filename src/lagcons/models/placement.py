"""Where a fleet's robots stand: their size (reach) and a default layout of their bases.

Used by the scenario builder (bases not given in the file) and by the 3D
playback (its default scene); it needs only the robots' Pinocchio models,
not a viewer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pinocchio as pin

    from .robot import Robot

__all__ = ["kinematic_reach", "default_base_placements"]


def kinematic_reach(model: pin.Model) -> float:
    """Longest kinematic path from the base to any joint or frame origin [m] (at least 0.1).

    The sum of the joint and frame placement offsets along the tree, so an
    upper bound of how far the arm reaches from its base in any configuration.
    """
    length = np.zeros(model.njoints)
    for k in range(1, model.njoints):
        parent = model.parents[k]
        length[k] = length[parent] + np.linalg.norm(model.jointPlacements[k].translation)
    best = float(length.max(initial=0.0))
    for frame in model.frames:
        best = max(best, length[frame.parentJoint] + np.linalg.norm(frame.placement.translation))
    return max(best, 0.1)


def default_base_placements(robots: Sequence[Robot]) -> np.ndarray:
    """Circle layout, centred at the origin, sized so neighbouring arms cannot touch.

    Robot i stands at angle 2 pi i / n on a circle whose chord between
    neighbours is 1.6 times the largest :func:`kinematic_reach`. Returns
    (n, 4, 4) homogeneous transforms [m] (identity rotations).
    """
    n = len(robots)
    reach = max(kinematic_reach(r.model) for r in robots)
    spacing = 1.6 * reach
    radius = 0.0 if n == 1 else spacing / (2.0 * np.sin(np.pi / n))
    out = np.tile(np.eye(4), (n, 1, 1))
    angles = 2.0 * np.pi * np.arange(n) / n
    out[:, 0, 3] = radius * np.cos(angles)
    out[:, 1, 3] = radius * np.sin(angles)
    return out
