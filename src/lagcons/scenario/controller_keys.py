"""The ``[controller]`` table: each kind's keys, validated, defaults filled in.

The joint-space kinds (``dynamic_feedback``, the paper's law, ``static_feedback``,
``pd``) and those of issue 21 (``distributed_tracking`` and the task-space kinds), and
:func:`_check_issue21_robots`, which of the ``[[robots]]`` keys ``frame`` and ``offset``
each kind reads. The keys each kind accepts are in :mod:`.schema`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .._validation import plural
from .reader import _Reader
from .schema import _CONTROLLER_KEYS, _TASK_REFERENCE_KEYS, ISSUE21_KINDS, TASK_KINDS

if TYPE_CHECKING:  # pragma: no cover
    from .spec import RobotSpec


def _parse_controller(r: _Reader, raw: Any) -> dict[str, Any]:
    """The ``[controller]`` table: its kind's keys, validated, defaults filled in."""
    if not isinstance(raw, dict):
        r.error(f"{raw!r} is not a table", "controller", raw, "a TOML table")
    kind = r.choice(raw.get("kind", "dynamic_feedback"), "controller.kind", list(_CONTROLLER_KEYS))
    ctrl = r.table(raw, "controller", _CONTROLLER_KEYS[kind])
    if kind in ISSUE21_KINDS:
        return _parse_issue21_controller(r, ctrl, kind)
    out: dict[str, Any] = {"kind": kind}
    if kind == "pd":
        _pd_gains(r, ctrl, out)
        return out
    _adaptive_gains(r, ctrl, out, zero_gamma=False)
    return out


def _parse_issue21_controller(r: _Reader, ctrl: dict[str, Any], kind: str) -> dict[str, Any]:
    """The tracking and task-space ``[controller]`` kinds, validated, defaults filled in."""
    out: dict[str, Any] = {"kind": kind}
    if kind == "task_pd":
        _pd_gains(r, ctrl, out)
        orientation = ctrl.get("orientation", False)
        if not isinstance(orientation, bool):
            r.error(
                f"{orientation!r} is not true or false",
                "controller.orientation",
                orientation,
                "true or false",
            )
        out["orientation"] = orientation
        if "Kr" in ctrl:
            out["Kr"] = r.gain(ctrl["Kr"], "controller.Kr")
        elif orientation:
            r.error(
                "orientation = true needs Kr [N m/rad]", "controller.Kr", None, "a positive gain"
            )
    else:
        _adaptive_gains(r, ctrl, out, zero_gamma=True)
        if kind != "task_dynamic_feedback":
            if "beta" not in ctrl:
                r.error(
                    "required key is missing: the sliding-mode gain, above the leader's "
                    "acceleration bound",
                    "controller.beta",
                    None,
                    "a number > 0",
                )
            out["beta"] = r.positive(ctrl["beta"], "controller.beta")
            layer = r.number(ctrl.get("boundary_layer", 0.0), "controller.boundary_layer")
            if layer < 0:
                r.error(f"{layer!r} is negative", "controller.boundary_layer", layer, ">= 0")
            out["boundary_layer"] = layer
        for key in _TASK_REFERENCE_KEYS:
            if key in ctrl:
                out[key] = r.positive(ctrl[key], f"controller.{key}")
    if kind in TASK_KINDS and "frame" in ctrl:
        if not isinstance(ctrl["frame"], str) or not ctrl["frame"]:
            r.error(
                f"{ctrl['frame']!r} is not a frame name",
                "controller.frame",
                ctrl["frame"],
                "a frame name",
            )
        out["frame"] = ctrl["frame"]
    return out


def _pd_gains(r: _Reader, ctrl: dict[str, Any], out: dict[str, Any]) -> None:
    """``Kp`` and ``Kd`` (required gains) and ``gravity`` (the compensation) of the PD
    kinds (``pd``, ``task_pd``), into ``out``."""
    for key in ("Kp", "Kd"):
        if key not in ctrl:
            r.error("required key is missing", f"controller.{key}", None, "a positive gain")
        out[key] = r.gain(ctrl[key], f"controller.{key}")
    out["gravity"] = r.choice(
        ctrl.get("gravity", "none"), "controller.gravity", ("none", "nominal", "exact")
    )


def _adaptive_gains(
    r: _Reader, ctrl: dict[str, Any], out: dict[str, Any], *, zero_gamma: bool
) -> None:
    """``alpha``, ``K`` and ``Gamma`` (required) and ``theta_hat0`` of the adaptive kinds,
    into ``out``; ``zero_gamma``: ``Gamma = 0`` is allowed (no adaptation; issue 21's kinds)."""
    for key in ("alpha", "K", "Gamma"):
        if key not in ctrl:
            r.error("required key is missing", f"controller.{key}", None, "a positive gain")
    out["alpha"] = r.positive(ctrl["alpha"], "controller.alpha")
    out["K"] = r.gain(ctrl["K"], "controller.K")
    gamma = ctrl["Gamma"]
    out["Gamma"] = 0.0 if zero_gamma and gamma == 0 else r.gain(gamma, "controller.Gamma")
    out["theta_hat0"] = r.choice(
        ctrl.get("theta_hat0", "zeros"), "controller.theta_hat0", ("zeros", "nominal")
    )


def _check_issue21_robots(
    r: _Reader, robots: Sequence[RobotSpec], controller: Mapping[str, Any]
) -> None:
    """frame/offset only with the laws that read them; every robot of a task-space law has a
    frame; offsets of 3 numbers in task space."""
    kind = controller["kind"]
    for spec in robots:
        if spec.offset is not None and kind not in ISSUE21_KINDS:
            r.error(
                f"offset is read by the controller kinds {', '.join(ISSUE21_KINDS)}, not {kind!r}",
                f"{spec.key}.offset",
                list(spec.offset),
                "remove it, or choose one of those kinds",
            )
        if spec.frame is not None and kind not in TASK_KINDS and spec.tool is None:
            r.error(
                f"frame is read by the task-space controller kinds, not {kind!r}",
                f"{spec.key}.frame",
                spec.frame,
                ", ".join(TASK_KINDS),
            )
        if kind in TASK_KINDS:
            if spec.frame is None and "frame" not in controller:
                r.error(
                    "a task-space law needs the frame each robot agrees on: give frame (here or "
                    "in [controller]) or a tool",
                    f"{spec.key}.frame",
                    None,
                    "a frame name of the robot, e.g. tool0",
                )
            if spec.offset is not None and len(spec.offset) != 3:
                r.error(
                    f"{plural(len(spec.offset), 'number')} given: a task-space offset is a "
                    "position [m]",
                    f"{spec.key}.offset",
                    list(spec.offset),
                    "3 numbers (x, y, z) [m]",
                )
