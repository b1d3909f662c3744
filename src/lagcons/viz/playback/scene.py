"""The playback scene as lowered MeshCat commands: robots' parts and poses, edge arrows, camera.

Scene layout (MeshCat paths)::

    /lagcons                       the fleet, shifted so its centre is at the origin
    /lagcons/robots/<id>           robot base placement (static), <id> = "<i>_<name>"
    /lagcons/robots/<id>/j<k>      pose of Pinocchio joint k in the base frame (animated)
    /lagcons/robots/<id>/j<k>/g<p> one visual part, static placement in the joint frame
                                   (a child ``scaled`` node carries a mesh scale != 1)
    /lagcons/edges/<i>_<j>         arrow of edge (i, j): information flows j -> i
                                   (``visible`` animated with the topology)

Colours: by default every robot is drawn in one colour of its own
(:func:`lagcons.viz.palette.robot_colours`: Okabe-Ito up to 8 robots, a viridis
ramp beyond; robot i has the colour of its curve in the figures) and each arrow
in its sender's colour. ``colors="materials"`` keeps the robots' own
materials instead (URDF colours, and per-material colours of DAE meshes).

Time: the animation's frames are the instants t[0] + k / fps [s] *and* every
switch instant of the run (:func:`frame_times`: event-aligned, so the frame at a
switch shows the new graph however the switches fall between the fps grid); each
frame shows the last sample at or before its instant (:func:`frame_samples`).
The animation's keys are at page time (frame time - t[0]) [s] (in MeshCat's frame
units, page time x fps), so between frames three.js interpolates the poses.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ...errors import DofMismatchError, InvalidArgumentError, ShapeError
from ...models.placement import default_base_placements, kinematic_reach
from ..palette import robot_colours
from .commands import (
    _material,
    _pose_tracks,
    _set_object,
    _set_property,
    _set_transform,
    _translation,
)
from .edges import _edge_scene
from .meshes import _MeshCache
from .objective import LEADER_COLOUR, objective_scene
from .parts import _geometry_parts

if TYPE_CHECKING:
    from ...models.robot import Robot
    from ...sim.trajectory import Trajectory

#: One robot's colour: '#rrggbb', an int 0xRRGGBB or an RGB(A) sequence in [0, 1].
Colour = str | int | Sequence[float]
#: ``colors`` of the playback: None (lagcons.viz.palette), "materials" or one :data:`Colour`
#: per robot.
Colours = str | Sequence[Colour] | None


__all__ = ["frame_samples", "frame_times"]

_EDGE_ANCHORS = ("base", "end_effector")


def _check_inputs(
    trajectory: Trajectory, robots: Sequence[Robot], fps: float
) -> tuple[np.ndarray, ...]:
    """Validate the duck-typed trajectory and robots; return t, q, graph_index, adjacency."""
    try:
        t = np.asarray(trajectory.t, dtype=float)
        q = np.asarray(trajectory.q, dtype=float)
        gi = np.asarray(trajectory.graph_index)
        adj = np.asarray(trajectory.graph_adjacency, dtype=float)
    except AttributeError as exc:
        raise InvalidArgumentError(
            f"trajectory lacks {exc.name!r}",
            value=type(trajectory).__name__,
            valid="an object with t, q, graph_index, graph_adjacency, robot_names",
        ) from None
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise InvalidArgumentError(f"fps = {fps!r} is not valid", value=fps, valid="fps > 0 [1/s]")
    if t.ndim != 1 or t.size < 1:
        raise ShapeError(f"trajectory.t has shape {t.shape}", value=t.shape, valid="(N,), N >= 1")
    n = len(robots)
    if n < 1:
        raise InvalidArgumentError("no robots given", value=n, valid="at least one robot")
    if q.ndim != 3 or q.shape[:2] != (t.size, n):
        raise ShapeError(
            f"trajectory.q has shape {q.shape} for {t.size} samples and {n} robots",
            value=q.shape,
            valid=(t.size, n, "m"),
        )
    if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
        raise InvalidArgumentError(
            "trajectory.t is not finite and non-decreasing", value=t, valid="sorted times [s]"
        )
    for i, robot in enumerate(robots):
        # robots of different dof share a padded q (lagcons.Fleet): robot i's first m_i
        if int(robot.dof) > q.shape[2] or (int(robot.dof) < q.shape[2] and _uniform(robots)):
            raise DofMismatchError(
                f"robot {i} ({robot.name!r}) has {robot.dof} joints, trajectory.q has {q.shape[2]}",
                value=int(robot.dof),
                valid=q.shape[2],
            )
    # n robots, then the leaders' vertices (lagcons.network.leader): (K, n + L, n + L)
    if adj.ndim != 3 or adj.shape[1] != adj.shape[2] or adj.shape[1] < n:
        raise ShapeError(
            f"trajectory.graph_adjacency has shape {adj.shape}", value=adj.shape, valid=("K", n, n)
        )
    if gi.shape != t.shape or not np.issubdtype(gi.dtype, np.integer):
        raise ShapeError(
            f"trajectory.graph_index has shape {gi.shape}, dtype {gi.dtype}",
            value=gi.shape,
            valid=f"({t.size},) integers",
        )
    if gi.size and (gi.min() < 0 or gi.max() >= adj.shape[0]):
        raise InvalidArgumentError(
            f"trajectory.graph_index holds {int(gi.min())}..{int(gi.max())}",
            value=(int(gi.min()), int(gi.max())),
            valid=f"0..{adj.shape[0] - 1}",
        )
    return t, q, gi.astype(int), adj


def _uniform(robots: Sequence[Robot]) -> bool:
    """Whether every robot has the same dof (then q has exactly that many columns)."""
    return len({int(r.dof) for r in robots}) == 1


def frame_times(t: np.ndarray, fps: float, events: npt.ArrayLike | None = None) -> np.ndarray:
    """The animation's frame instants [s]: t[0] + k / fps, and every instant of ``events``.

    ``t`` (N,) the recorded times [s]; ``events`` instants [s] within [t[0], t[-1]]
    that must be frames of their own (the switch instants); instants closer than 1e-9
    s to a grid frame are that frame. Sorted, shape (F,).
    """
    t = np.asarray(t, dtype=float)
    span = float(t[-1] - t[0])
    n_frames = int(np.floor(span * fps + 1e-9)) + 1
    grid = t[0] + np.arange(n_frames) / fps
    if events is None:
        return grid
    ev = np.asarray(events, dtype=float).reshape(-1)
    ev = ev[(ev >= t[0]) & (ev <= t[-1])]
    tol = 1e-9 * max(1.0, abs(float(t[-1])))
    near = np.clip(np.searchsorted(grid, ev), 1, grid.size - 1) if grid.size > 1 else None
    if near is not None:
        close = np.minimum(np.abs(grid[near] - ev), np.abs(grid[near - 1] - ev)) <= tol
        ev = ev[~close]
    else:
        ev = ev[np.abs(ev - grid[0]) > tol]
    return np.unique(np.concatenate([grid, ev]))


def frame_samples(t: np.ndarray, fps: float, times: npt.ArrayLike | None = None) -> np.ndarray:
    """Sample index shown at each animation frame: the last sample at or before its instant.

    ``times`` are the frame instants [s] (default the grid t[0] + k / fps of
    :func:`frame_times`). Returns an int array of shape (F,).
    """
    t = np.asarray(t, dtype=float)
    ft = frame_times(t, fps) if times is None else np.asarray(times, dtype=float)
    tol = 1e-9 * max(1.0, abs(float(t[-1])))
    return np.clip(np.searchsorted(t, ft + tol, side="right") - 1, 0, t.size - 1)


def _base_placements(
    base_placements: npt.ArrayLike | None, n: int, robots: Sequence[Robot]
) -> np.ndarray:
    if base_placements is None:
        return default_base_placements(robots)
    bp = np.asarray(base_placements, dtype=float)
    if bp.shape == (n, 3):
        out = np.tile(np.eye(4), (n, 1, 1))
        out[:, :3, 3] = bp
        bp = out
    if bp.shape != (n, 4, 4) or not np.all(np.isfinite(bp)):
        raise ShapeError(
            f"base_placements has shape {bp.shape}",
            value=bp.shape,
            valid=f"({n}, 4, 4) homogeneous transforms or ({n}, 3) positions [m], finite",
        )
    rot = bp[:, :3, :3]
    if not np.allclose(rot @ rot.transpose(0, 2, 1), np.eye(3), atol=1e-6) or not np.allclose(
        bp[:, 3], [0, 0, 0, 1]
    ):
        raise InvalidArgumentError(
            "base_placements are not rigid transforms",
            value=bp,
            valid="rotation blocks orthonormal, last row [0, 0, 0, 1]",
        )
    return bp


def _parse_colour(c: object, i: int) -> int:
    if isinstance(c, str) and re.fullmatch(r"#?[0-9a-fA-F]{6}", c):
        return int(c.lstrip("#"), 16)
    if isinstance(c, (int, np.integer)) and 0 <= int(c) <= 0xFFFFFF:
        return int(c)
    arr = np.asarray(c, dtype=float) if not isinstance(c, str) else np.array([])
    if arr.shape in ((3,), (4,)) and np.all((arr >= 0) & (arr <= 1)):
        r, g, b = (np.round(arr[:3] * 255)).astype(int)
        return int(r) << 16 | int(g) << 8 | int(b)
    raise InvalidArgumentError(
        f"colors[{i}] = {c!r} is not a colour",
        value=c,
        valid="'#rrggbb', an int 0xRRGGBB or an RGB(A) tuple in [0, 1]",
    )


def _robot_colours(colors: Colours, n: int) -> tuple[list[int], bool]:
    """Return one colour per robot and whether the robots' own materials are kept."""
    palette = robot_colours(n)
    if colors is None:
        return palette, False
    if isinstance(colors, str):
        if colors == "materials":
            return palette, True
        raise InvalidArgumentError(
            f"colors = {colors!r} is not valid",
            value=colors,
            valid="None, 'materials' or a sequence of one colour per robot",
        )
    colors = list(colors)
    if len(colors) != n:
        raise ShapeError(f"{len(colors)} colours for {n} robots", value=len(colors), valid=n)
    return [_parse_colour(c, i) for i, c in enumerate(colors)], False


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", str(name)) or "robot"


@dataclass
class _Scene:
    commands: list[dict]
    manifest: dict[str, Any]


def _build_scene(
    trajectory: Trajectory,
    robots: Sequence[Robot],
    *,
    fps: float,
    base_placements: npt.ArrayLike | None,
    edge_anchor: str,
    colors: Colours,
    edge_height: float | None,
    allow_outside_meshes: bool = False,
) -> _Scene:
    import pinocchio as pin

    t, q, gi, adj = _check_inputs(trajectory, robots, fps)
    n = len(robots)
    if edge_anchor not in _EDGE_ANCHORS:
        raise InvalidArgumentError(
            f"edge_anchor = {edge_anchor!r} is not valid", value=edge_anchor, valid=_EDGE_ANCHORS
        )
    bases = _base_placements(base_placements, n, robots)
    palette, own_materials = _robot_colours(colors, n)
    reach = max(kinematic_reach(r.model) for r in robots)
    if edge_height is None:
        edge_height = 0.1 * reach if edge_anchor == "base" else 0.0
    g_steps = np.flatnonzero(gi[1:] != gi[:-1]) + 1
    times = frame_times(t, fps, t[g_steps])  # every recorded switch is a frame of its own
    samples = frame_samples(t, fps, times)
    keys = (times - t[0]) * fps  # key times in MeshCat's frame units
    n_frames = samples.size
    centre = np.zeros(3)
    centre[:2] = bases[:, :2, 3].mean(axis=0)

    commands: list[dict] = [_set_transform("/lagcons", _translation(-centre))]
    cache = _MeshCache(allow_outside=allow_outside_meshes)
    robot_ids, robot_names, anchors = [], [], np.zeros((n, n_frames, 3))
    for i, robot in enumerate(robots):
        rid = f"{i}_{_safe(robot.name)}"
        robot_ids.append(rid)
        robot_names.append(str(robot.name))
        root = f"/lagcons/robots/{rid}"
        commands.append(_set_transform(root, bases[i]))
        model = robot.model
        data = model.createData()
        poses = np.empty((n_frames, model.njoints, 4, 4))
        ee_frame = len(model.frames) - 1
        ee = np.empty((n_frames, 3))
        for f, s in enumerate(samples):
            qp = np.asarray(robot.to_pinocchio_q(q[s, i, : robot.dof]), dtype=float)
            pin.forwardKinematics(model, data, qp)
            for k in range(model.njoints):
                poses[f, k] = data.oMi[k].homogeneous
            if edge_anchor == "end_effector":
                pin.updateFramePlacement(model, data, ee_frame)
                ee[f] = data.oMf[ee_frame].translation
        if edge_anchor == "end_effector":
            anchors[i] = ee @ bases[i][:3, :3].T + bases[i][:3, 3]
        else:
            anchors[i] = bases[i][:3, 3]
        parts = _geometry_parts(robot, cache, own_materials)
        used = sorted({p.joint for p in parts})
        animations = []
        for k in used:
            jpath = f"{root}/j{k}"
            if np.ptp(poses[:, k], axis=0).max() > 0:
                commands.append(_set_transform(jpath, poses[0, k]))
                animations.append((jpath, _pose_tracks(poses[:, k], keys)))
            else:
                commands.append(_set_transform(jpath, poses[0, k]))
        for p_index, part in enumerate(parts):
            ppath = f"{root}/j{part.joint}/g{p_index}"
            commands.append(_set_transform(ppath, part.placement))
            colour = part.colour if own_materials and part.colour is not None else palette[i]
            material = _material(colour, part.opacity if own_materials else 1.0)
            if np.allclose(part.scale, 1.0):
                commands.append(_set_object(ppath, part.geometry, material, part.matrix))
            else:
                commands.append(_set_transform(f"{ppath}/scaled", np.diag([*part.scale, 1.0])))
                commands.append(
                    _set_object(f"{ppath}/scaled", part.geometry, material, part.matrix)
                )
        commands.append({"__animations__": animations})

    # arrow sizes follow the typical robot (the median reach), so one large arm in a
    # fleet of small ones does not make the arrows dwarf the others
    typical = float(np.median([kinematic_reach(r.model) for r in robots]))
    # the leader, end-effector trails and formation targets (issue 21: objective.py)
    goal = objective_scene(trajectory, robots, bases, centre, palette, samples, keys, typical)
    commands.extend(goal.commands)
    commands.append({"__animations__": goal.animations})
    leaders = goal.anchors.shape[0]
    edges, edge_commands, edge_animations = _edge_scene(
        adj,
        gi[samples],
        np.concatenate([anchors, goal.anchors]) if leaders else anchors,
        [*palette, *[LEADER_COLOUR] * leaders],
        reach,
        edge_height,
        keys,
        size=typical,
    )
    commands.extend(edge_commands)
    animations = [a for c in commands if "__animations__" in c for a in c["__animations__"]]
    animations.extend(edge_animations)
    commands = [c for c in commands if "__animations__" not in c]
    commands.extend(_camera_commands(bases, centre, reach))
    commands.append(
        {
            "type": "set_animation",
            "path": "",
            "animations": [
                {"path": path, "clip": {"fps": float(fps), "name": "default", "tracks": tracks}}
                for path, tracks in animations
            ],
            "options": {"play": True, "repetitions": 1},
        }
    )
    manifest = {
        "fps": float(fps),
        "frames": int(n_frames),
        "t0": float(t[0]),
        "robots": [
            {"id": r, "name": nm, "colour": f"#{palette[i]:06x}"}
            for i, (r, nm) in enumerate(zip(robot_ids, robot_names, strict=True))
        ],
        "edges": [list(e) for e in edges],
        # the edges (i, j) of each graph k (G_{k+1} in every display)
        "graph_edges": [
            [[int(i), int(j)] for i, j in zip(*np.nonzero(a > 0), strict=True) if i != j]
            for a in adj
        ],
        "frame_graph": gi[samples].tolist(),
        # each frame's page time [s] (t - t[0]): the fps grid and every switch instant
        "frame_times": [float(x) for x in times - t[0]],
        # the view "auto" opens: top for a fleet that moves in horizontal planes
        "auto_view": "top" if _moves_horizontally(robots, bases, q[0]) else "iso",
        # arrows between bases are lifted by the page above the fleet's box: their height
        # as built and the clearance [m]
        "edge_lift": edge_anchor == "base",
        "edge_z": float(np.max(anchors[:, :, 2])) + float(edge_height),
        "edge_margin": 0.08 * reach,
        # issue 21: the leader (None without one), its label, the legend's lines
        "leader": None,
        "marks": [],
        **goal.manifest,
        "legend": goal.legend,
        "meshes": cache.embedded(),  # the files embedded, and whether from outside a robot
    }
    return _Scene(commands, manifest)


def _moves_horizontally(robots: Sequence[Robot], bases: np.ndarray, q0: np.ndarray) -> bool:
    """Whether every joint of every robot turns about the vertical (or slides horizontally):
    the fleet then moves in horizontal planes, and a top view shows all of its motion."""
    import pinocchio as pin

    up = np.array([0.0, 0.0, 1.0])
    for i, robot in enumerate(robots):
        model = robot.model
        data = model.createData()
        jac = pin.computeJointJacobians(model, data, robot.to_pinocchio_q(q0[i, : robot.dof]))
        rot = bases[i][:3, :3]
        for k in range(jac.shape[1]):
            linear, angular = rot @ jac[:3, k], rot @ jac[3:, k]
            if np.linalg.norm(angular) > 1e-9:  # revolute: the axis must be vertical
                if np.linalg.norm(np.cross(angular, up)) > 1e-6 * np.linalg.norm(angular):
                    return False
            elif abs(float(linear @ up)) > 1e-6 * max(float(np.linalg.norm(linear)), 1e-12):
                return False  # prismatic out of the plane
    return True


def _camera_commands(bases: np.ndarray, centre: np.ndarray, reach: float) -> list[dict]:
    """Place the default camera to see the whole fleet (target: the origin)."""
    extent = float(np.max(np.linalg.norm(bases[:, :2, 3] - centre[:2], axis=1), initial=0.0))
    radius = extent + reach
    direction = np.array([0.4, -1.0, 0.9])
    direction /= np.linalg.norm(direction)
    distance = 0.85 * radius / np.tan(np.radians(75.0 / 2.0)) + 0.5 * reach
    x, y, z = distance * direction
    # the camera lives in a node rotated to y-up: world (x, y, z) -> local (x, z, -y)
    return [
        _set_property("/Cameras/default/rotated/<object>", "position", [x, z, -y]),
        _set_property("/Cameras/default/rotated/<object>", "far", float(max(100.0, 4 * distance))),
    ]
