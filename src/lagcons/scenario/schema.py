"""The scenario file's schema: the keys each table accepts, and the limits on its counts.

One home for the format's key tables (the network keys' own are in
:mod:`.network_keys`): the top level, ``[controller]`` per kind (the tracking and
task-space kinds of issue 21 too), ``[[robots]]`` and its ``base``, ``perturb`` and
``tool``, ``[topology]`` and its graphs, ``[[pushes]]``, ``[leader]`` and its motions;
and the most robots, graphs and pushes a scenario may have, with
:func:`_counts_problem`, the counts of a run (steps, recorded samples, switches) that
no machine can do. The format itself is documented in :mod:`lagcons.scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .._validation import plural
from .network_keys import NETWORK_KEYS

_TOP_KEYS = (
    "name",
    "description",
    "t_final",
    "dt",
    "record_every",
    "step_check",
    "check_step",
    "gravity",
    *NETWORK_KEYS,
    "controller",
    "robots",
    "topology",
    "pushes",
    "leader",
)

# [controller]: the joint-space kinds, and those of issue 21 (a leader, task space)
#: The controller kinds that agree on a frame's position (robots of any dof).
TASK_KINDS = ("task_dynamic_feedback", "task_tracking", "task_pd")
#: Every controller kind of issue 21.
ISSUE21_KINDS = ("distributed_tracking", *TASK_KINDS)
_ADAPTIVE_KEYS = ("kind", "alpha", "K", "Gamma", "theta_hat0")
_TASK_REFERENCE_KEYS = ("reference_gain", "null_space_damping", "pinv_threshold", "pinv_damping")
#: ``[controller] kind`` -> the keys that kind accepts
_CONTROLLER_KEYS = {
    "dynamic_feedback": _ADAPTIVE_KEYS,
    "static_feedback": _ADAPTIVE_KEYS,
    "pd": ("kind", "Kp", "Kd", "gravity"),
    "distributed_tracking": (*_ADAPTIVE_KEYS, "beta", "boundary_layer"),
    "task_dynamic_feedback": (*_ADAPTIVE_KEYS, "frame", *_TASK_REFERENCE_KEYS),
    "task_tracking": (
        *_ADAPTIVE_KEYS,
        "frame",
        "beta",
        "boundary_layer",
        *_TASK_REFERENCE_KEYS,
    ),
    "task_pd": ("kind", "Kp", "Kd", "gravity", "frame", "orientation", "Kr"),
}

# [[robots]], [topology], [[pushes]]
_ROBOT_KEYS = (
    "paper_arm",
    "example",
    "urdf",
    "name",
    "q0",
    "v0",
    "base",
    "count",
    "spacing",
    "perturb",
    "locked_joints",
    "parameterization",
    "armature",
    "plane",
    "structural_zeros",
    "basis",
    "frame",
    "tool",
    "offset",
)
_BASE_KEYS = ("xyz", "rpy")
_PERTURB_KEYS = ("spread", "seed")
_TOPOLOGY_KEYS = ("kind", "paper", "graphs", "period", "dwell", "seed", "switch_times", "sequence")
_GRAPH_KEYS = ("edges", "weights", "adjacency")
_PUSH_KEYS = ("robot", "start", "stop", "torque")
_KINDS = ("fixed", "schedule", "random")
_TOOL_KEYS = ("name", "parent", "xyz", "rpy")

# [leader] (issue 21)
#: ``[leader] motion`` -> its parameters (:mod:`lagcons.motions`), the required ones first.
_MOTION_PARAMS = {
    "rest": ("position",),
    "constant_velocity": ("start", "velocity"),
    "sine": ("center", "amplitude", "period", "phase"),
    "smooth_step": ("start", "stop", "t0", "duration"),
    "circle": ("center", "radius", "period", "normal", "phase"),
    "samples": ("times", "positions"),
}
_MOTION_OPTIONAL = ("phase", "t0", "duration", "normal")
_LEADER_KEYS = (
    "name",
    "motion",
    "receivers",
    "weight",
    "graphs",
    *sorted({k for keys in _MOTION_PARAMS.values() for k in keys}),
)


#: The most robots a scenario may have (copies counted): a dense n x n graph per graph
#: of the topology, and ~10 us per robot and RK4 step.
MAX_ROBOTS = 2_000
#: The most graphs a topology may list, and the most adjacency entries (graphs x n^2,
#: 8 bytes each) they may hold.
MAX_GRAPHS = 1_000
MAX_GRAPH_ENTRIES = 10**8
#: The most [[pushes]] (each is looked at for every robot at every RK4 stage).
MAX_PUSHES = 1_000


def _counts_problem(
    t_final: float, dt: float, record_every: int, n: int, kind: str, options: Mapping[str, Any]
) -> tuple[str, str, Any, str] | None:
    """The first count of a run that no machine can do (steps, recorded samples, switches),
    as ``(message, key, value, valid)``, or None. Checked before anything is loaded."""
    from ..network.topology import MAX_SWITCHES
    from ..sim.budget import MAX_RECORD_BYTES, MAX_STEPS

    steps = t_final / dt
    if not steps <= MAX_STEPS:
        return (
            f"t_final / dt = {t_final:g} s / {dt:g} s = {steps:.3g} RK4 steps, more than "
            f"MAX_STEPS = {MAX_STEPS:.0e}; use t_final <= {MAX_STEPS * dt:.4g} s or a larger dt",
            "t_final",
            t_final,
            f"t_final / dt <= {MAX_STEPS:.0e}",
        )
    samples = math.floor(steps / record_every) + 1
    least = samples * n * 3 * 8  # q, v and tau of one joint per robot, float64
    if least > MAX_RECORD_BYTES:
        every = math.ceil(steps * n * 24 / MAX_RECORD_BYTES)
        return (
            f"{samples:,} recorded samples of {plural(n, 'robot')} need more than "
            f"{least / 2**30:.3g} GiB (MAX_RECORD_BYTES = {MAX_RECORD_BYTES / 2**30:g} GiB); "
            f"use record_every >= {every}",
            "record_every",
            record_every,
            f">= {every}",
        )
    if kind == "random":
        shortest = options.get("period") or (options.get("dwell") or (0.0,))[0]
        if shortest and t_final / shortest > MAX_SWITCHES:
            key = "topology.period" if "period" in options else "topology.dwell"
            return (
                f"switch instants {shortest:g} s apart over t_final = {t_final:g} s are "
                f"{t_final / shortest:.3g} switches, more than MAX_SWITCHES = {MAX_SWITCHES:,}; "
                f"switch at most every {t_final / MAX_SWITCHES:.3g} s or shorten t_final",
                key,
                shortest,
                f">= {t_final / MAX_SWITCHES:.3g} s",
            )
    return None
