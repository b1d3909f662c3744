"""The argument checks and small array helpers of :class:`~lagcons.models.robot.Robot` and its
loading: the valid option names of :meth:`Robot.from_urdf`, a choice among them, a finite
vector (a scalar repeated) and a read-only array.

Their one home: :mod:`lagcons.models.robot`, :mod:`lagcons.models.robot_variants`,
:mod:`lagcons.models.robot_parameters`, :mod:`lagcons.models.regressor_layout` and
:mod:`lagcons.models.loading` import them from here.
"""

from __future__ import annotations

import numpy as np

from .._validation import real_array
from ..errors import InvalidArgumentError

__all__ = [
    "PARAMETERIZATIONS",
    "COULOMB_MODES",
    "JOINT_TERMS",
    "read_only",
    "choice",
    "finite_vector",
]

PARAMETERIZATIONS = ("base", "full")
COULOMB_MODES = ("smooth", "ignore", "refuse")
JOINT_TERMS = ("present", "all")


def read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def choice(value: object, name: str, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise InvalidArgumentError(
            f"{name}={value!r} is not valid; choose one of {', '.join(map(repr, valid))}",
            value=value,
            valid=valid,
        )


def finite_vector(
    value: object, name: str, size: int, unit: str = "", hint: str = ""
) -> np.ndarray:
    """A finite real vector of shape (size,); a scalar is repeated."""
    return real_array(
        value, name, shape=(size,), broadcast_scalar=True, unit=unit, hint=hint
    ).copy()
