"""The numbers that summarise a run: consensus error, time to consensus, torques, wall time."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .step_check import StepCheck
    from .trajectory import Trajectory

import numpy as np

from ..network.record import network_record
from .objective import agreement_coordinates, time_below

__all__ = ["summarize", "format_summary", "CONSENSUS_TOLERANCE"]

CONSENSUS_TOLERANCE = 1e-3
"""The tolerance [rad or m] of "time to consensus" in summaries."""


def summarize(
    trajectory: Trajectory,
    *,
    wall_time: float | None = None,
    step_check: StepCheck | None = None,
) -> dict[str, Any]:
    """A JSON-compatible summary of a :class:`~lagcons.Trajectory`.

    Keys: ``robots`` (names), ``t_final`` [s], ``dt`` [s], ``steps``,
    ``agreement_space`` ("joint" or "task") and ``error_unit`` ("rad" or "m"),
    ``final_consensus_error`` (the agreement error at t_final, in ``error_unit``: max
    |q_i - q_j| [rad] for the paper's problem, on q_i - b_i with formation offsets, the
    largest distance between the p_i - d_i [m] in task space;
    :meth:`Trajectory.agreement_error`), ``time_to_1e-3`` (first time after which it
    stays below 1e-3 [s], None if never), ``final_tracking_error`` (the largest distance
    from the leader at t_final, None without a leader), ``leader`` (its description,
    or None), ``consensus_value`` (mean of what is agreed on at t_final, [rad] or [m]),
    ``peak_torque`` ((n,) max |tau_i| over time and joints [N m]),
    ``final_velocity_norm`` [rad/s], ``network`` (delays, communication, messages sent
    and lost in total and per edge, control period, whether the run is the paper's
    setting: :meth:`lagcons.network.record.NetworkRecord.summary`), ``wall_time`` [s]
    (the given one, else the simulator's), ``backend`` ("compiled" or "numpy") and
    ``threads`` (what ran);
    with ``step_check`` (:func:`lagcons.sim.step_check.check_step` of this run),
    ``step_check``: its :meth:`~lagcons.sim.step_check.StepCheck.to_json` (the
    difference to the same run at dt/2 and the headline numbers at both steps).
    """
    settings = trajectory.settings
    tau = np.abs(np.asarray(trajectory.tau))
    wall = wall_time if wall_time is not None else settings.get("wall_time")
    err = trajectory.agreement_error()
    ttc = time_below(trajectory.t, err, CONSENSUS_TOLERANCE)
    tracking = trajectory.tracking_error()
    leaders = settings.get("leaders") or []
    return {
        "robots": list(trajectory.robot_names),
        "t_final": float(trajectory.t[-1]),
        "dt": settings.get("dt"),
        "steps": settings.get("n_steps"),
        "agreement_space": trajectory.agreement_space,
        "error_unit": trajectory.error_unit,
        "final_consensus_error": float(err[-1]),
        "time_to_1e-3": ttc,
        "final_tracking_error": None if tracking is None else float(tracking[-1]),
        "leader": None if not leaders else _describe_leader(leaders[0]),
        "consensus_value": [float(x) for x in agreement_coordinates(trajectory)[-1].mean(axis=0)],
        "peak_torque": [float(x) for x in tau.max(axis=(0, 2))],
        "final_velocity_norm": float(trajectory.velocity_norm()[-1]),
        "network": network_record(settings).summary(),
        "wall_time": None if wall is None else float(wall),
        "backend": settings.get("backend"),
        "threads": settings.get("threads"),
        **({} if step_check is None else {"step_check": step_check.to_json()}),
    }


def _network_rows(network: dict[str, Any] | None) -> list[tuple[str, str]]:
    """The summary's rows about the network (none for a summary of an earlier version)."""
    if not network:
        return []
    rows = [("delays", network["delays"]), ("communication", network["communication"])]
    if network.get("messages_sent") is not None:
        sent, lost = network["messages_sent"], network["messages_lost"]
        share = f" ({lost / sent:.1%})" if sent else ""
        rows.append(("messages sent, lost (all edges)", f"{sent}, {lost}{share}"))
        worst = max(network["per_edge"], key=lambda e: e["lost"] / max(e["sent"], 1), default=None)
        if worst is not None and worst["lost"]:
            i, j = worst["edge"]
            rows.append(
                (
                    "edge losing most (robot i hears j)",
                    f"({i}, {j}): {worst['lost']} of {worst['sent']} lost",
                )
            )
    if network.get("control_period") is not None:
        rows.append(("control", f"sampled-data, torque held {network['control_period']:g} s"))
    return rows


def _describe_leader(recorded: dict[str, Any]) -> str:
    """One line of a leader's record (``settings["leaders"][k]``)."""
    motion = recorded.get("motion", {})
    kind = motion.get("kind", "?")
    return f"{recorded.get('name', 'leader')}: {kind}"


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a short Markdown table (also readable as plain text)."""
    ttc = summary["time_to_1e-3"]
    wall = summary["wall_time"]
    unit = summary.get("error_unit", "rad")
    task = summary.get("agreement_space") == "task"
    what = "frame positions p_i - d_i, distance" if task else "max over i, j, joints"
    rows = [
        ("scenario", summary.get("scenario", "")),
        (
            "t_final, dt, steps",
            f"{summary['t_final']:g} s, {summary['dt']:g} s, {summary['steps']}",
        ),
        (
            f"final consensus error ({what})",
            f"{summary['final_consensus_error']:.3g} {unit}",
        ),
        ("time to reach 1e-3 (and stay)", "not reached" if ttc is None else f"{ttc:.3f} s"),
    ]
    if summary.get("final_tracking_error") is not None:
        rows.append(
            (
                f"final tracking error ({summary.get('leader') or 'leader'})",
                f"{summary['final_tracking_error']:.3g} {unit}",
            )
        )
    rows += [
        (
            "consensus value (mean " + ("p - d" if task else "q") + " at t_final)",
            "[" + ", ".join(f"{x:.4f}" for x in summary["consensus_value"]) + f"] {unit}",
        ),
        ("final max speed (norm of v_i)", f"{summary['final_velocity_norm']:.3g} rad/s"),
    ]
    rows += _network_rows(summary.get("network"))
    if summary.get("parameter_basis"):
        bases = sorted(set(summary["parameter_basis"]))
        rows.append(("basis of Gamma (parameters)", ", ".join(bases)))
    for name, peak in zip(summary["robots"], summary["peak_torque"]):
        rows.append((f"peak torque {name}", f"{peak:.3g} N m"))
    if summary.get("step_check"):
        from .step_check import format_step_check

        rows += format_step_check(summary["step_check"])
    ran = summary.get("backend")
    if ran is not None:
        threads = summary.get("threads") or 1
        ran += f", {threads} thread{'s' if threads != 1 else ''}" if ran == "compiled" else ""
    rows.append(
        ("wall time", ("-" if wall is None else f"{wall:.2f} s") + (f" ({ran})" if ran else ""))
    )
    width = max(len(k) for k, _ in rows)
    lines = [f"| {'quantity':<{width}} | value |", f"|{'-' * (width + 2)}|-------|"]
    lines += [f"| {k:<{width}} | {v} |" for k, v in rows]
    return "\n".join(lines)
