"""Initial parameter estimates theta_hat_i(0) of the adaptive controllers: zeros (the
paper's), each robot's nominal parameters, or one array per robot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .._validation import plural, real_array
from ..errors import ControllerError

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot

__all__ = [
    "ThetaHat0",
    "check_theta_hat0",
    "expand_theta_hat0",
    "initial_theta_hat",
    "theta_hat0_json",
]

#: theta_hat0: None (zeros), "nominal", or one array (p_i,) per robot.
ThetaHat0 = Literal["nominal"] | Sequence[Any] | None


def check_theta_hat0(theta_hat0: Any) -> None | str | tuple[np.ndarray, ...]:
    """Refuse a malformed ``theta_hat0`` whatever the fleet; keep its form."""
    if theta_hat0 is None:
        return None
    if isinstance(theta_hat0, str):
        if theta_hat0 != "nominal":
            raise ControllerError(
                f"theta_hat0 = {theta_hat0!r} is not a known choice",
                value=theta_hat0,
                valid="None (zeros), 'nominal' or one array (p_i,) per robot",
            )
        return "nominal"
    if not isinstance(theta_hat0, (list, tuple)) or not theta_hat0:
        raise ControllerError(
            f"theta_hat0 must be None, 'nominal' or a non-empty list of arrays, got "
            f"{type(theta_hat0).__name__}",
            value=theta_hat0,
            valid="None (zeros), 'nominal' or one array (p_i,) per robot",
        )
    out = []
    for i, th in enumerate(theta_hat0):
        arr = real_array(th, f"theta_hat0[{i}]", shape=(None,), error=ControllerError).copy()
        arr.setflags(write=False)
        out.append(arr)
    return tuple(out)


def expand_theta_hat0(form: None | str | tuple[np.ndarray, ...], robots: Sequence[Robot]) -> None:
    """Check a per-robot ``theta_hat0`` against the fleet's parameter counts p_i."""
    if not isinstance(form, tuple):
        return
    n = len(robots)
    if len(form) != n:
        raise ControllerError(
            f"theta_hat0 lists {plural(len(form), 'array')} for a fleet of {plural(n, 'robot')}",
            value=len(form),
            valid=f"{plural(n, 'array')} (one per robot)",
        )
    for i, (th, robot) in enumerate(zip(form, robots)):
        if th.shape != (robot.n_parameters,):
            raise ControllerError(
                f"theta_hat0[{i}] has shape {th.shape}, but robot {i} ({robot.name!r}) has "
                f"{plural(robot.n_parameters, 'parameter')}",
                value=th.shape,
                valid=(robot.n_parameters,),
            )


def initial_theta_hat(
    form: None | str | tuple[np.ndarray, ...], i: int, robot: Robot
) -> np.ndarray:
    """theta_hat_i(0), shape (p_i,)."""
    if form is None:
        return np.zeros(robot.n_parameters)
    if isinstance(form, str):
        return np.array(robot.nominal_parameters, dtype=float)
    return np.array(form[i], dtype=float)


def theta_hat0_json(form: None | str | tuple[np.ndarray, ...]) -> Any:
    if form is None:
        return "zeros"
    if isinstance(form, str):
        return form
    return [th.tolist() for th in form]
