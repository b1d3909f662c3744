"""The variants of a :class:`~lagcons.models.robot.Robot`: the same arm with its links' masses
and inertias scaled (:meth:`~Robot.with_parameters_scaled`), with another basis of its
parameters (:meth:`~Robot.with_basis`) or with one more frame, a tool point
(:meth:`~Robot.with_frame`).

A mixin of :class:`~lagcons.models.robot.Robot`, kept apart so that the class file holds its
construction; a variant on a changed Pinocchio model is built by the robot's
``_with_model`` (robot.py), which keeps its joints, options and nominal parameters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pinocchio as pin

from .._validation import is_integer
from ..errors import InvalidArgumentError
from .basis import ParameterBasis
from .robot_checks import finite_vector

if TYPE_CHECKING:  # pragma: no cover
    from .robot import Robot

__all__ = ["RobotVariants"]


class RobotVariants:
    """The variants part of :class:`~lagcons.models.robot.Robot` (module docstring)."""

    # what the mixin reads of the Robot it is part of
    model: Any
    name: str
    link_names: tuple[str, ...]
    _set_basis: Callable[[ParameterBasis | str | None], None]
    _with_model: Callable[[pin.Model], Robot]

    def with_parameters_scaled(
        self,
        scale: float | Sequence[float] | None = None,
        *,
        seed: int | None = None,
        spread: float = 0.1,
    ) -> Robot:
        """The same arm built slightly differently: each link's mass and inertia scaled.

        Parameters
        ----------
        scale:
            Factor per link (shape (n_links,), ordered as :attr:`link_names`)
            or one for all, > 0. Default: ``1 + spread * U(-1, 1)`` per link,
            drawn from ``numpy.random.default_rng(seed)``.
        seed:
            Seed of the random factors (reproducible); ignored when ``scale`` is given.
        spread:
            Half-width of the random factors, in [0, 1).

        The centres of mass stay put (all 10 parameters of a body scale by its
        factor); joint damping, friction and armature are unchanged. The new
        robot's :attr:`nominal_parameters` are this robot's nominal ones, so a
        controller can start from theta_hat(0) = nominal.
        """
        n_links = len(self.link_names)
        if scale is None:
            if not (
                isinstance(spread, (int, float))
                and not isinstance(spread, bool)
                and 0.0 <= spread < 1.0
            ):
                raise InvalidArgumentError(
                    f"spread={spread!r} must be in [0, 1)", value=spread, valid="[0, 1)"
                )
            if seed is not None and (not is_integer(seed, 0)):
                raise InvalidArgumentError(
                    f"seed={seed!r} is not a non-negative integer (nor None)",
                    value=seed,
                    valid="None or an integer >= 0",
                )
            rng = np.random.default_rng(seed)
            factors = 1.0 + spread * rng.uniform(-1.0, 1.0, n_links)
        else:
            per_link = f": one factor per link ({', '.join(self.link_names)})"
            factors = finite_vector(scale, "scale", n_links, hint=per_link)
            if np.any(factors <= 0):
                raise InvalidArgumentError(
                    f"scale={factors.tolist()} must be positive", value=factors, valid="> 0"
                )
        model = self.model.copy()
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            s = float(factors[j - 1])
            model.inertias[j] = pin.Inertia(s * inertia.mass, inertia.lever, s * inertia.inertia)
        return self._with_model(model)

    def with_basis(self, basis: ParameterBasis | str | None) -> Robot:
        """The same robot with another :attr:`basis` (checked, as in :meth:`from_urdf`)."""
        import copy

        out = cast("Robot", copy.copy(self))  # this mixin is only ever part of a Robot
        out._set_basis(basis)
        return out

    def with_frame(
        self,
        name: str,
        parent: str,
        translation: Sequence[float],
        *,
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> Robot:
        """The same robot with one more frame: ``name``, rigidly attached to frame ``parent``
        at ``translation`` [m] (and roll-pitch-yaw ``rpy`` [rad]) in that frame: a tool point
        for task-space laws on a model that has none (the paper's arms end at ``link2``'s
        origin; their tip is ``with_frame("tip", "link2", [1, 0, 0])``). The dynamics are
        unchanged."""
        from ..errors import JointNotFoundError

        if not isinstance(name, str) or not name or self.model.existFrame(name):
            raise InvalidArgumentError(
                f"frame name {name!r} is empty or already a frame of {self.name}",
                value=name,
                valid="a new, non-empty frame name",
            )
        if not isinstance(parent, str) or not self.model.existFrame(parent):
            available = [f.name for f in self.model.frames][1:]
            raise JointNotFoundError(
                f"{self.name} has no frame {parent!r}; its frames: {', '.join(available)}",
                value=parent,
                valid=available,
            )
        xyz = finite_vector(translation, "translation", 3, "m")
        angles = finite_vector(rpy, "rpy", 3, "rad")
        model = self.model.copy()
        parent_id = model.getFrameId(parent)
        frame = model.frames[parent_id]
        placement = frame.placement * pin.SE3(pin.rpy.rpyToMatrix(*angles), xyz)
        model.addFrame(
            pin.Frame(name, frame.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
        )
        return self._with_model(model)
