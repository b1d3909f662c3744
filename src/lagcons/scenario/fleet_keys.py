"""The fleet's tables: ``[[robots]]`` (sources, copies, placements, perturbations, joints,
parameters, and the task-space keys ``frame``, ``tool``, ``offset``) and ``[[pushes]]``.

Each entry becomes a :class:`~.spec.RobotSpec` per copy (or a :class:`~.spec.Push`);
the robots themselves are loaded later, by :meth:`~.spec.Scenario.build_robots`. The
keys each table accepts are in :mod:`.schema`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from .._validation import plural
from .reader import _Reader
from .schema import (
    _BASE_KEYS,
    _PERTURB_KEYS,
    _PUSH_KEYS,
    _ROBOT_KEYS,
    _TOOL_KEYS,
    MAX_PUSHES,
    MAX_ROBOTS,
)
from .spec import Push, RobotSpec


def _parse_robots(r: _Reader, raw: Any, base_dir: Path) -> list[RobotSpec]:
    from ..models.example_robots import EXAMPLE_ROBOTS
    from ..models.paper_arms import N_PAPER_ARMS

    if not isinstance(raw, list) or not raw:
        r.error(
            "robots must be a non-empty array of tables [[robots]]", "robots", raw, "[[robots]]"
        )
    out: list[RobotSpec] = []
    if len(raw) > MAX_ROBOTS:
        r.error(
            f"{len(raw):,} [[robots]] tables, more than MAX_ROBOTS = {MAX_ROBOTS:,}",
            "robots",
            len(raw),
            f"at most {MAX_ROBOTS:,} robots",
        )
    for k, item in enumerate(raw):
        key = f"robots[{k}]"
        t = r.table(item, key, _ROBOT_KEYS)
        sources = [s for s in ("paper_arm", "example", "urdf") if s in t]
        if len(sources) != 1:
            r.error(
                f"give exactly one of paper_arm, example, urdf (got {sources or 'none'})",
                key,
                sources,
                ["paper_arm", "example", "urdf"],
            )
        kind = sources[0]
        what: Any = t[kind]
        if kind == "paper_arm":
            what = r.integer(what, f"{key}.paper_arm", 0)
            if what >= N_PAPER_ARMS:
                r.error(
                    f"there are {N_PAPER_ARMS} paper arms",
                    f"{key}.paper_arm",
                    what,
                    f"0..{N_PAPER_ARMS - 1}",
                )
            default_name = f"arm{what}"
        elif kind == "example":
            if what not in EXAMPLE_ROBOTS:
                r.choice(what, f"{key}.example", tuple(EXAMPLE_ROBOTS))
            default_name = what
        else:
            if not isinstance(what, str):
                r.error(f"{what!r} is not a path", f"{key}.urdf", what, "a path to a .urdf")
            full = (base_dir / what).resolve()
            if full.is_dir():
                r.error(
                    f"{str(full)!r} is a directory, not a URDF file",
                    f"{key}.urdf",
                    what,
                    "a path to an existing .urdf, relative to the scenario file",
                )
            if not full.is_file():
                r.error(
                    f"no URDF file at {str(full)!r}",
                    f"{key}.urdf",
                    what,
                    "a path to an existing .urdf, relative to the scenario file",
                )
            what = full
            default_name = full.stem
        name = t.get("name", default_name)
        if not isinstance(name, str):
            r.error(f"{name!r} is not a string", f"{key}.name", name, "a string")
        count = r.integer(t.get("count", 1), f"{key}.count", 1)
        if len(out) + count > MAX_ROBOTS:
            r.error(
                f"count = {count:,} makes a fleet of {len(out) + count:,} robots, more than "
                f"MAX_ROBOTS = {MAX_ROBOTS:,}",
                f"{key}.count",
                count,
                f"at most {MAX_ROBOTS - len(out):,} more robots",
            )

        q0s = _per_copy(r, t, key, "q0", count)
        v0s = _per_copy(r, t, key, "v0", count)
        base = None
        if "base" in t:
            b = r.table(t["base"], f"{key}.base", _BASE_KEYS)
            base = np.eye(4)
            base[:3, 3] = r.vector(b.get("xyz", [0.0, 0.0, 0.0]), f"{key}.base.xyz", 3)
            base[:3, :3] = _rpy_matrix(
                r.vector(b.get("rpy", [0.0, 0.0, 0.0]), f"{key}.base.rpy", 3)
            )
        spacing = np.array(r.vector(t.get("spacing", [0.0, 0.0, 0.0]), f"{key}.spacing", 3))
        if "spacing" in t and base is None:
            base = np.eye(4)
        perturb = None
        if "perturb" in t:
            pt = r.table(t["perturb"], f"{key}.perturb", _PERTURB_KEYS)
            spread = r.number(pt.get("spread", 0.1), f"{key}.perturb.spread")
            if not 0 <= spread < 1:
                r.error("spread must be in [0, 1)", f"{key}.perturb.spread", spread, "[0, 1)")
            perturb = (spread, r.integer(pt.get("seed", 0), f"{key}.perturb.seed", 0))
        locked = t.get("locked_joints")
        if locked is not None:
            if isinstance(locked, dict):
                locked = {
                    str(j): r.number(x, f"{key}.locked_joints.{j}") for j, x in locked.items()
                }
            elif not (isinstance(locked, list) and all(isinstance(j, str) for j in locked)):
                r.error(
                    f"{locked!r} is not a list of joint names nor a table",
                    f"{key}.locked_joints",
                    locked,
                    "a list of joint names, or a table name -> position",
                )
        # choice() returns only one of the valid values
        param = cast(
            Literal["base", "full"],
            r.choice(
                t.get("parameterization", "base"), f"{key}.parameterization", ("base", "full")
            ),
        )
        armature: float | tuple[float, ...] | None = None
        if "armature" in t:
            a = t["armature"]
            akey = f"{key}.armature"
            armature = r.vector(a, akey) if isinstance(a, list) else r.number(a, akey)
            if min(np.atleast_1d(armature)) < 0:
                r.error(f"{a!r} has a negative entry", akey, a, "rotor inertias >= 0 [kg m^2]")
        plane = cast(
            Literal["horizontal", "vertical"],
            r.choice(t.get("plane", "vertical"), f"{key}.plane", ("horizontal", "vertical")),
        )
        if "plane" in t and kind != "paper_arm":
            r.error(
                "plane chooses the form of a paper arm; this entry is not a paper_arm",
                f"{key}.plane",
                t["plane"],
                "plane only with paper_arm",
            )
        zeros = t.get("structural_zeros", [])
        if not (isinstance(zeros, list) and all(isinstance(z, str) for z in zeros)):
            r.error(
                f"{zeros!r} is not a list of parameter names",
                f"{key}.structural_zeros",
                zeros,
                'a list of full parameter names, e.g. ["link2.mcy"]',
            )
        frame, tool, offset = _parse_robot_task_keys(r, t, key)
        for c in range(count):
            placement = None
            if base is not None:
                placement = base.copy()
                placement[:3, 3] += c * spacing
                placement.setflags(write=False)
            out.append(
                RobotSpec(
                    source=(kind, what),
                    name=name if count == 1 else f"{name}-{c}",
                    key=key,
                    q0=q0s[c],
                    v0=v0s[c],
                    base=placement,
                    perturb=None if perturb is None else (perturb[0], perturb[1] + c),
                    locked_joints=locked,
                    parameterization=param,
                    armature=armature,
                    plane=plane,
                    structural_zeros=tuple(zeros),
                    basis=_basis_name(r, t, key),
                    frame=frame,
                    tool=tool,
                    offset=offset,
                )
            )
    return out


def _basis_name(r: _Reader, t: dict[str, Any], key: str) -> str:
    """``basis``: a name of lagcons.models.basis.BASES (checked against the robot on build)."""
    from ..models.basis import BASES

    return r.choice(t.get("basis", "structural"), f"{key}.basis", list(BASES))


def _per_copy(
    r: _Reader, t: dict[str, Any], key: str, vkey: str, count: int
) -> list[tuple[float, ...] | None]:
    """``t[vkey]`` for each of ``count`` copies: one list for all, or one list per copy."""
    if vkey not in t:
        return [None] * count
    v = t[vkey]
    if count > 1 and isinstance(v, list) and v and isinstance(v[0], list):
        if len(v) != count:
            r.error(
                f"{plural(len(v), 'list')} for count = {count} copies",
                f"{key}.{vkey}",
                v,
                f"one list, or {count} lists",
            )
        return [r.vector(x, f"{key}.{vkey}[{c}]") for c, x in enumerate(v)]
    return [r.vector(v, f"{key}.{vkey}")] * count


def _parse_robot_task_keys(
    r: _Reader, t: dict[str, Any], key: str
) -> tuple[
    str | None,
    tuple[str, str, tuple[float, ...], tuple[float, ...]] | None,
    tuple[float, ...] | None,
]:
    """A ``[[robots]]`` entry's ``frame``, ``tool`` and ``offset`` (issue 21)."""
    frame = t.get("frame")
    if frame is not None and (not isinstance(frame, str) or not frame):
        r.error(
            f"{frame!r} is not a frame name", f"{key}.frame", frame, "a frame name of the robot"
        )
    tool = None
    if "tool" in t:
        tt = r.table(t["tool"], f"{key}.tool", _TOOL_KEYS)
        if "parent" not in tt or not isinstance(tt["parent"], str):
            r.error(
                "a tool needs parent, the frame it is fixed to",
                f"{key}.tool.parent",
                tt.get("parent"),
                "a frame name",
            )
        name = tt.get("name", "tool")
        if not isinstance(name, str) or not name:
            r.error(f"{name!r} is not a frame name", f"{key}.tool.name", name, "a new frame name")
        xyz = r.vector(tt.get("xyz", [0.0, 0.0, 0.0]), f"{key}.tool.xyz", 3)
        rpy = r.vector(tt.get("rpy", [0.0, 0.0, 0.0]), f"{key}.tool.rpy", 3)
        tool = (name, tt["parent"], xyz, rpy)
        frame = frame or name
    offset = r.vector(t["offset"], f"{key}.offset") if "offset" in t else None
    return frame, tool, offset


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), URDF's convention."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _parse_pushes(r: _Reader, doc: dict[str, Any], n: int) -> list[Push]:
    """The ``[[pushes]]`` of ``doc``, on a fleet of ``n`` robots (torques are checked
    against each robot's dof when it is loaded)."""
    pushes = []
    raw_pushes = doc.get("pushes", [])
    if not isinstance(raw_pushes, list):
        r.error("pushes must be an array of tables [[pushes]]", "pushes", raw_pushes, "[[pushes]]")
    if len(raw_pushes) > MAX_PUSHES:
        r.error(
            f"{len(raw_pushes):,} pushes, more than MAX_PUSHES = {MAX_PUSHES:,}",
            "pushes",
            len(raw_pushes),
            f"at most {MAX_PUSHES:,} [[pushes]]",
        )
    for k, raw in enumerate(raw_pushes):
        key = f"pushes[{k}]"
        t = r.table(raw, key, _PUSH_KEYS)
        for req in _PUSH_KEYS:
            if req not in t:
                r.error("required key is missing", f"{key}.{req}", None, list(_PUSH_KEYS))
        robot = r.integer(t["robot"], f"{key}.robot", 0)
        if robot >= n:
            r.error(f"robot {robot} does not exist", f"{key}.robot", robot, f"0..{n - 1}")
        start = r.number(t["start"], f"{key}.start")
        stop = r.number(t["stop"], f"{key}.stop")
        if not 0 <= start < stop:
            r.error(f"start = {start} s, stop = {stop} s", f"{key}.stop", stop, "0 <= start < stop")
        pushes.append(Push(robot, start, stop, r.vector(t["torque"], f"{key}.torque")))
    return pushes
