"""How much a run's numbers depend on its RK4 step: the step-doubling estimate.

A run at step dt is run again at dt / 2 (on the whole run, or on a leading
window [0, window]) through the public :func:`lagcons.simulate`, with the same
inputs, and the two are compared at their common recorded instants:

* ``max |q(dt) - q(dt/2)|`` over robots, joints and instants [rad or m]. For a
  method of order p the error of the dt run is about ``2^p / (2^p - 1)`` times
  this difference (RK4, p = 4: 16/15), and the dt/2 run's error about 1/16 of
  it, once the step is in RK4's asymptotic range; it is an estimate, not a bound;
* the run's headline numbers at both steps: the consensus error at the end of
  the compared span, the time to reach :data:`~lagcons.sim.summary.CONSENSUS_TOLERANCE`
  (and stay), the peak torque and the consensus value.

The difference is compared with a tolerance (default :data:`STEP_TOLERANCE`,
a tenth of the consensus tolerance: a time to 1e-3 rad means little when the
integration error is of the same size); above it a :class:`StepErrorWarning`
says which step would do. ``lagcons run --check-step``, the scenario key
``check_step`` and, through it, every run of a study use :func:`check_step`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from ..errors import InvalidArgumentError

if TYPE_CHECKING:  # pragma: no cover
    from ..control.protocol import Controller
    from ..models.robot import Robot
    from ..network.communication import Communication
    from ..network.graph import Digraph
    from ..network.topology import Topology
    from .trajectory import Trajectory

__all__ = ["StepCheck", "StepErrorWarning", "check_step", "STEP_TOLERANCE", "RK4_ORDER"]

STEP_TOLERANCE = 1e-4
"""[rad or m] default tolerance of max |q(dt) - q(dt/2)|: a tenth of the consensus tolerance."""
RK4_ORDER = 4
"""The integrator's order p: halving the step divides its error by about 2^p = 16."""


class StepErrorWarning(UserWarning):
    """A run's step-doubling estimate exceeds its tolerance: its numbers depend on dt."""


#: the headline numbers compared, in display order: key -> (label, unit)
HEADLINES = {
    "final_consensus_error": ("consensus error at the end", "rad"),
    "time_to_1e-3": ("time to 1e-3 (and stay)", "s"),
    "peak_torque_max": ("peak torque (max over robots)", "N m"),
    "consensus_value": ("consensus value (mean q at the end)", "rad"),
}


@dataclass(frozen=True)
class StepCheck:
    """The step-doubling estimate of one run.

    Attributes
    ----------
    dt:
        The run's RK4 step [s] (the second run used dt / 2).
    window:
        The compared span [0, window] [s]; ``whole_run`` when it is the run's horizon.
    max_q_difference:
        max over robots, joints and common instants of |q(dt) - q(dt/2)| [rad or m].
    at_time, robot:
        Where that maximum is [s] and which robot (0-based).
    tolerance:
        The tolerance of ``max_q_difference`` [rad or m]; ``ok`` says whether it is met.
    headline:
        Name -> (value at dt, value at dt/2) for the keys of :data:`HEADLINES`
        (None where a value does not exist, e.g. a tolerance not reached).
    suggested_dt:
        A step [s] whose estimate should meet the tolerance if RK4 is in its
        asymptotic range (dt (tolerance / difference)^(1/4), rounded down to 2 digits);
        None when ``ok``.
    wall_time:
        Seconds spent on the dt/2 run (and the dt run when it was not given).
    """

    dt: float
    window: float
    whole_run: bool
    max_q_difference: float
    at_time: float
    robot: int
    tolerance: float
    ok: bool
    headline: dict[str, tuple[Any, Any]]
    suggested_dt: float | None
    wall_time: float

    @property
    def error_estimate(self) -> float:
        """The dt run's estimated error [rad or m]: 16/15 max |q(dt) - q(dt/2)| (RK4)."""
        p = 2.0**RK4_ORDER
        return self.max_q_difference * p / (p - 1.0)

    def to_json(self) -> dict[str, Any]:
        """A JSON-compatible dict (the summaries' ``step_check``)."""
        return {
            "dt": self.dt,
            "dt_half": self.dt / 2,
            "window": self.window,
            "whole_run": self.whole_run,
            "max_q_difference": self.max_q_difference,
            "error_estimate": self.error_estimate,
            "at_time": self.at_time,
            "robot": self.robot,
            "tolerance": self.tolerance,
            "ok": self.ok,
            "suggested_dt": self.suggested_dt,
            "headline": {k: [_plain(a), _plain(b)] for k, (a, b) in self.headline.items()},
            "wall_time": self.wall_time,
        }

    def message(self) -> str:
        """One line: the difference, the tolerance and, when exceeded, a step that would do."""
        span = "the whole run" if self.whole_run else f"[0, {self.window:g}] s"
        text = (
            f"step check: max |q(dt) - q(dt/2)| = {self.max_q_difference:.3g} at t = "
            f"{self.at_time:.4g} s (robot {self.robot}), dt = {self.dt:g} s, over {span}"
        )
        if self.ok:
            return text + f"; within the tolerance {self.tolerance:g}"
        hint = f"; try dt <= {self.suggested_dt:g} s" if self.suggested_dt else ""
        return (
            text + f": above the tolerance {self.tolerance:g}, the run's numbers depend on dt{hint}"
        )


def _plain(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [float(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return float(x)
    return x


def _headline(traj: Trajectory, upto: int) -> dict[str, Any]:
    """The headline numbers of the first ``upto`` recorded samples of ``traj``."""
    from .summary import CONSENSUS_TOLERANCE

    err = np.asarray(traj.consensus_error())[:upto]
    above = np.flatnonzero(err >= CONSENSUS_TOLERANCE)
    if above.size == 0:
        ttc: float | None = float(traj.t[0])
    elif above[-1] == err.size - 1:
        ttc = None
    else:
        ttc = float(traj.t[above[-1] + 1])
    return {
        "final_consensus_error": float(err[-1]),
        "time_to_1e-3": ttc,
        "peak_torque_max": float(np.abs(np.asarray(traj.tau)[:upto]).max()),
        "consensus_value": [float(x) for x in np.asarray(traj.q)[upto - 1].mean(axis=0)],
    }


def _common_instants(coarse: np.ndarray, fine: np.ndarray, end: float) -> tuple[np.ndarray, ...]:
    """Indices (into coarse, into fine) of the instants both recorded, up to ``end`` [s]."""
    tol = 1e-9 * max(1.0, abs(float(coarse[-1])))
    pick = np.flatnonzero(coarse <= end + tol)
    where = np.clip(np.searchsorted(fine, coarse[pick] - tol), 0, fine.size - 1)
    same = np.abs(fine[where] - coarse[pick]) <= tol
    return pick[same], where[same]


def compare_runs(
    coarse: Trajectory,
    fine: Trajectory,
    *,
    dt: float,
    window: float,
    whole_run: bool,
    tolerance: float = STEP_TOLERANCE,
    wall_time: float = 0.0,
) -> StepCheck:
    """The :class:`StepCheck` of a run at ``dt`` (``coarse``) against the same at dt/2 (``fine``).

    Compares the instants both recorded on [0, window] [s]; raises
    :class:`~lagcons.errors.InvalidArgumentError` when they share fewer than two.
    """
    ic, jf = _common_instants(np.asarray(coarse.t), np.asarray(fine.t), window)
    if ic.size < 2:
        raise InvalidArgumentError(
            f"the runs at dt = {dt:g} s and dt/2 share {ic.size} recorded instants on "
            f"[0, {window:g}] s",
            value=ic.size,
            valid="runs recording the same instants (record_every r at dt, 2r at dt/2)",
        )
    diff = np.abs(np.asarray(coarse.q)[ic] - np.asarray(fine.q)[jf])  # (C, n, m)
    k, robot, _ = np.unravel_index(int(np.argmax(diff)), diff.shape)
    largest = float(diff.max())
    a, b = _headline(coarse, int(ic[-1]) + 1), _headline(fine, int(jf[-1]) + 1)
    ok = bool(largest <= tolerance)
    suggested = None
    if not ok:
        raw = dt * (tolerance / largest) ** (1.0 / RK4_ORDER)
        digits = -int(math.floor(math.log10(raw))) + 1
        suggested = math.floor(raw * 10**digits) / 10**digits
    return StepCheck(
        dt=float(dt),
        window=float(window),
        whole_run=bool(whole_run),
        max_q_difference=largest,
        at_time=float(np.asarray(coarse.t)[ic][k]),
        robot=int(robot),
        tolerance=float(tolerance),
        ok=ok,
        headline={key: (a[key], b[key]) for key in HEADLINES},
        suggested_dt=suggested,
        wall_time=float(wall_time),
    )


def _window(window: float | None, t_final: float) -> float:
    if window is None:
        return float(t_final)
    if isinstance(window, bool) or not isinstance(window, (int, float)):
        raise InvalidArgumentError(
            f"window = {window!r} is not a number", value=window, valid="None or 0 < window [s]"
        )
    if not (math.isfinite(window) and window > 0):
        raise InvalidArgumentError(
            f"window = {window!r} s is not > 0", value=window, valid="None or 0 < window [s]"
        )
    return float(min(window, t_final))


def check_step(
    robots: Sequence[Robot],
    controller: Controller,
    topology: Topology | Digraph,
    q0: npt.ArrayLike,
    *,
    t_final: float,
    dt: float,
    window: float | None = None,
    trajectory: Trajectory | None = None,
    tolerance: float = STEP_TOLERANCE,
    warn: bool = True,
    v0: npt.ArrayLike | None = None,
    delays: Any = None,
    record_every: int = 1,
    external_torque: Callable[..., np.ndarray] | None = None,
    z0: npt.ArrayLike | None = None,
    theta_hat0: str | Sequence[npt.ArrayLike] | None = None,
    initial_history: Callable[[float], np.ndarray] | None = None,
    step_check: Literal["error", "warn", "off"] = "error",
    backend: str = "auto",
    threads: int | None = None,
    communication: Communication | None = None,
    control_period: float | None = None,
    leader: Any = None,
    base_placements: npt.ArrayLike | None = None,
    progress: Any = False,
) -> StepCheck:
    """Run the same simulation at dt / 2 and compare it with the run at dt.

    The arguments after ``warn`` are :func:`lagcons.simulate`'s, as for the run being
    checked (its delays, network, leader and placements too): both runs take them, with
    only the step changed. ``window`` [s]
    (default: the whole run, ``t_final``) limits both runs to [0, window] (cheaper; the
    headline numbers are then those of the window). ``trajectory``, when given, is that
    run at ``dt`` (already simulated with these arguments; only the dt/2 run is made); its
    first recorded instants up to ``window`` are compared. The dt/2 run records
    one step in ``2 record_every``, so that both record the same instants.
    ``warn`` issues a :class:`StepErrorWarning` when the difference exceeds
    ``tolerance`` [rad or m].
    """
    import lagcons

    tolerance = float(tolerance)
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise InvalidArgumentError(
            f"tolerance = {tolerance!r} is not > 0", value=tolerance, valid="a tolerance > 0 [rad]"
        )
    span = _window(window, t_final)
    whole = span >= float(t_final) * (1 - 1e-12)

    def run(step: float, every: int) -> Trajectory:
        return lagcons.simulate(
            robots,
            controller,
            topology,
            q0,
            v0=v0,
            t_final=span,
            dt=step,
            delays=delays,
            record_every=every,
            external_torque=external_torque,
            progress=progress,
            z0=z0,
            theta_hat0=theta_hat0,
            initial_history=initial_history,
            step_check=step_check,
            backend=backend,  # type: ignore[arg-type]
            threads=threads,
            communication=communication,
            control_period=control_period,
            leader=leader,
            base_placements=base_placements,
        )

    wall0 = time.perf_counter()
    if trajectory is not None:
        given = trajectory.settings.get("dt")
        if given is not None and not math.isclose(float(given), float(dt), rel_tol=1e-12):
            raise InvalidArgumentError(
                f"trajectory was run at dt = {given:g} s, not dt = {dt:g} s",
                value=given,
                valid=f"the run at dt = {dt:g} s",
            )
        coarse = trajectory
    else:
        coarse = run(float(dt), int(record_every))
    fine = run(float(dt) / 2, 2 * int(record_every))
    result = compare_runs(
        coarse,
        fine,
        dt=float(dt),
        window=span,
        whole_run=whole,
        tolerance=tolerance,
        wall_time=time.perf_counter() - wall0,
    )
    if warn and not result.ok:
        warnings.warn(result.message(), StepErrorWarning, stacklevel=2)
    return result


def format_step_check(check: dict[str, Any]) -> list[tuple[str, str]]:
    """Rows (quantity, value) of a summary's ``step_check`` dict, for :func:`format_summary`."""
    span = "whole run" if check["whole_run"] else f"[0, {check['window']:g}] s"
    rows = [
        (
            "step check: max abs(q(dt) - q(dt/2))",
            f"{check['max_q_difference']:.3g} at t = {check['at_time']:.4g} s, robot "
            f"{check['robot']} (dt = {check['dt']:g} s vs {check['dt_half']:g} s, {span}); "
            + (
                f"within {check['tolerance']:g}"
                if check["ok"]
                else f"ABOVE the tolerance {check['tolerance']:g}"
                + (f": try dt <= {check['suggested_dt']:g} s" if check["suggested_dt"] else "")
            ),
        )
    ]
    for key, (label, unit) in HEADLINES.items():
        a, b = check["headline"][key]
        rows.append((f"  {label}, dt vs dt/2", f"{_show(a)} vs {_show(b)} {unit}"))
    return rows


def _show(x: Any) -> str:
    if x is None:
        return "not reached"
    if isinstance(x, list):
        return "[" + ", ".join(f"{v:.6g}" for v in x) + "]"
    return f"{x:.6g}"
