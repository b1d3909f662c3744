"""The metrics of one study run: :func:`run_metrics` (a row's metric columns, from a
trajectory), the network columns, and the metric keys a failed run's row fills with NaN.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["run_metrics"]


def run_metrics(
    trajectory: Any,
    *,
    fit_decay: bool = False,
    topology: Any = None,
    step_check: Any = None,
) -> dict[str, Any]:
    """The metrics of one run, JSON-compatible (NaN for what does not apply).

    ``final_consensus_error`` [rad], ``time_to_consensus`` (1e-3 rad, and stay;
    NaN when never: the run is *censored* at its ``horizon`` [s], the time is
    longer than it, see :func:`lagcons.study.table.censored_times`),
    ``converged``, ``horizon`` [s], ``final_velocity_norm`` [rad/s],
    ``peak_torque`` (per robot, max over time and joints) [N m] and
    ``peak_torque_max``, ``consensus_value`` (m,) [rad], the L2 / L_inf norms of
    :func:`lagcons.analysis.signal_norms`, ``decay_rate`` (measured on the
    consensus error, 1/s) and, with ``fit_decay``, ``l2_fitted`` / ``l1_fitted``
    (eq. (9) fitted to Phi of ``topology`` over the run's horizon: a fit, not a
    prediction) beside ``phi_decay_rate`` (-log |Phi(T, 0)| / T, measured over the
    horizon T). With ``step_check`` (a :class:`~lagcons.sim.step_check.StepCheck`
    of the run): ``step_max_dq`` (max |q(dt) - q(dt/2)| [rad]), ``step_ok``, and the
    dt/2 run's ``time_to_consensus_half`` [s], ``peak_torque_max_half`` [N m] and
    ``final_consensus_error_half`` [rad]. ``messages_sent``, ``messages_lost`` and
    ``loss_fraction``: over all edges of a run with sampled links (NaN otherwise).
    """
    from ..analysis import (
        fit_decay_bound,
        long_run_decay_rate,
        measured_decay_rate,
        signal_norms,
    )
    from ..sim.summary import summarize

    summary = summarize(trajectory)
    ttc = summary["time_to_1e-3"]
    row: dict[str, Any] = {
        "final_consensus_error": summary["final_consensus_error"],
        "time_to_consensus": math.nan if ttc is None else float(ttc),
        "converged": ttc is not None,
        "horizon": float(trajectory.t[-1]),
        "final_velocity_norm": summary["final_velocity_norm"],
        "peak_torque": summary["peak_torque"],
        "peak_torque_max": max(summary["peak_torque"]),
        "consensus_value": summary["consensus_value"],
        # leaders, formations, task space (issue 21): the errors' unit and the leader's
        "error_unit": summary["error_unit"],
        "final_tracking_error": math.nan
        if summary["final_tracking_error"] is None
        else summary["final_tracking_error"],
        **signal_norms(trajectory),
        "decay_rate": measured_decay_rate(trajectory),
        **_network_metrics(summary["network"]),
    }
    if fit_decay:
        bound = fit_decay_bound(topology, float(trajectory.t[-1]))
        row["l2_fitted"], row["l1_fitted"] = bound.l2, bound.l1
        row["phi_decay_rate"] = long_run_decay_rate(topology, float(trajectory.t[-1]))
    if step_check is not None:
        head = step_check.headline
        ttc_half = head["time_to_1e-3"][1]
        row.update(
            step_max_dq=step_check.max_q_difference,
            step_ok=step_check.ok,
            time_to_consensus_half=math.nan if ttc_half is None else float(ttc_half),
            peak_torque_max_half=head["peak_torque_max"][1],
            final_consensus_error_half=head["final_consensus_error"][1],
        )
    return row


_METRIC_KEYS = (
    "final_consensus_error",
    "time_to_consensus",
    "horizon",
    "final_velocity_norm",
    "peak_torque_max",
    "s_L2",
    "s_Linf",
    "qE_L2",
    "qE_Linf",
    "xiE_L2",
    "xiE_Linf",
    "consensus_error_L2",
    "decay_rate",
    "messages_sent",
    "messages_lost",
    "loss_fraction",
)


def _network_metrics(network: dict[str, Any]) -> dict[str, Any]:
    """A row's network columns: messages sent and lost over all edges, the share lost
    (NaN with continuous links)."""
    sent = network["messages_sent"]
    return {
        "messages_sent": math.nan if sent is None else int(sent),
        "messages_lost": math.nan if sent is None else int(network["messages_lost"]),
        "loss_fraction": (
            math.nan if network["loss_fraction"] is None else float(network["loss_fraction"])
        ),
    }
