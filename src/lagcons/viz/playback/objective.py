"""What a run agrees on, drawn in the playback scene (issue 21): the leader, the end
effectors' trails and the formation's targets.

Scene paths (under ``/lagcons``, the world frame shifted to the fleet's centre)::

    /lagcons/leader                  a task-space leader: a dark sphere at p_0(t)
    /lagcons/leader_path             its path over the run (a dark line)
    /lagcons/leader/j<k>/g<p>        a joint-space leader: a translucent grey ghost of
                                     robot 0's model moving as q_0(t), standing at the
                                     fleet's centre
    /lagcons/trails/<i>              robot i's end-effector path over the run (task space:
                                     the frame its law agrees on), a line in its colour
    /lagcons/targets/<i>             robot i's target (task space): p_0(t) + d_i with a
                                     leader, the formation's mean + d_i without; a small
                                     translucent sphere in its colour

The arrows from the leader to the robots that hear it start at the leader (its sphere,
or the ghost's base) and are drawn in the leader's colour. Nothing is drawn for a run
without a leader, offsets or a task-space law.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .commands import (
    _f32,
    _material,
    _pose_tracks,
    _set_object,
    _set_transform,
    _translation,
    _uuid,
)
from .parts import _geometry_parts

if TYPE_CHECKING:
    from ...models.robot import Robot

__all__ = ["LEADER_COLOUR", "ObjectiveScene", "objective_scene"]

#: The leader's colour (its marker, ghost, path and arrows): near-black.
LEADER_COLOUR = 0x222222


@dataclass
class ObjectiveScene:
    """The commands and animations of the objective's objects, the leaders' anchors for the
    arrows (L, F, 3) [m, world], legend lines (HTML) and manifest entries."""

    commands: list[dict] = field(default_factory=list)
    animations: list[tuple[str, list[dict]]] = field(default_factory=list)
    anchors: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    legend: list[str] = field(default_factory=list)
    manifest: dict[str, Any] = field(default_factory=dict)


def _line(path: str, points: np.ndarray, colour: int, opacity: float = 1.0) -> dict:
    """A three.js Line through ``points`` (N, 3) [m]."""

    gid, mid = _uuid(path, "g"), _uuid(path, "m")
    position = {
        "itemSize": 3,
        "type": "Float32Array",
        "array": _f32(np.asarray(points, dtype=float)),
        "normalized": False,
    }
    return {
        "type": "set_object",
        "path": path,
        "object": {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [
                {
                    "uuid": gid,
                    "type": "BufferGeometry",
                    "data": {"attributes": {"position": position}},
                }
            ],
            "materials": [
                {
                    "uuid": mid,
                    "type": "LineBasicMaterial",
                    "color": int(colour),
                    "transparent": opacity < 1.0,
                    "opacity": float(opacity),
                    "linewidth": 1,
                }
            ],
            "object": {
                "uuid": _uuid(path, "o"),
                "type": "Line",
                "geometry": gid,
                "material": mid,
                "matrix": [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0],
            },
        },
    }


def _sphere(path: str, radius: float, colour: int, opacity: float) -> dict:

    geom = {
        "type": "SphereGeometry",
        "radius": float(radius),
        "widthSegments": 20,
        "heightSegments": 14,
    }
    return _set_object(path, geom, _material(colour, opacity), np.eye(4))


def _ring(path: str, radius: float, tube: float, colour: int) -> dict:
    """A horizontal ring (a torus about the vertical) of ``radius`` [m]."""

    geom = {
        "type": "TorusGeometry",
        "radius": float(radius),
        "tube": float(tube),
        "radialSegments": 10,
        "tubularSegments": 32,
    }
    return _set_object(path, geom, _material(colour, 0.9), np.eye(4))


def _mark(trajectory: Any) -> dict[str, Any]:
    """The leader's label on the page: its name, at /lagcons/leader."""
    settings = getattr(trajectory, "settings", {}) or {}
    recorded = (settings.get("leaders") or [{}])[0]
    return {
        "path": ["lagcons", "leader"],
        "tag": "L",
        "text": str(recorded.get("name", "leader")),
        "colour": f"#{LEADER_COLOUR:06x}",
    }


def _moving(
    path: str, points: np.ndarray, keys: np.ndarray
) -> tuple[list[dict], list[tuple[str, list[dict]]]]:
    """Place ``path`` at points[0] and animate it through ``points`` (F, 3) at ``keys``."""

    poses = np.tile(np.eye(4), (points.shape[0], 1, 1))
    poses[:, :3, 3] = points
    return [_set_transform(path, _translation(points[0]))], [(path, _pose_tracks(poses, keys))]


def objective_scene(
    trajectory: Any,
    robots: Sequence[Robot],
    bases: np.ndarray,
    centre: np.ndarray,
    palette: Sequence[int],
    samples: np.ndarray,
    keys: np.ndarray,
    size: float,
) -> ObjectiveScene:
    """The leader, the trails and the targets of ``trajectory`` (module docstring) at the
    frames' samples; ``size`` [m] the typical robot's reach (sets the markers' radii)."""
    outputs = getattr(trajectory, "outputs", {}) or {}
    n = len(robots)
    adj = np.asarray(trajectory.graph_adjacency)
    n_leaders = int(adj.shape[1]) - n
    out = ObjectiveScene(anchors=np.zeros((n_leaders, samples.size, 3)))
    task = "p" in outputs
    radius = 0.035 * size
    leader = np.asarray(outputs["leader"], dtype=float)[samples, 0] if "leader" in outputs else None
    if task:
        p = np.asarray(outputs["p"], dtype=float)[samples]  # (F, n, 3), world
        d = np.asarray(outputs["offset"], dtype=float)[samples] if "offset" in outputs else None
        for i in range(n):
            out.commands.append(_line(f"/lagcons/trails/{i}", p[:, i], palette[i]))
        out.legend.append("lines: each end effector's path (the frame its law agrees on)")
        if leader is not None or d is not None:
            base = (
                leader[:, None, :]
                if leader is not None
                else (p - (0 if d is None else d)).mean(axis=1, keepdims=True)
            )
            targets = base + (0.0 if d is None else d)
            for i in range(n):
                path = f"/lagcons/targets/{i}"
                out.commands.append(_ring(path, 1.3 * radius, 0.22 * radius, palette[i]))
                cmds, anims = _moving(path, targets[:, i], keys)
                out.commands.extend(cmds)
                out.animations.extend(anims)
            where = "leader + offset" if leader is not None else "mean + offset"
            out.legend.append(f"rings: each robot's target ({where})")
        if leader is not None:
            out.commands.append(_sphere("/lagcons/leader", radius, LEADER_COLOUR, 1.0))
            cmds, anims = _moving("/lagcons/leader", leader, keys)
            out.commands.extend(cmds)
            out.animations.extend(anims)
            out.commands.append(_line("/lagcons/leader_path", leader, LEADER_COLOUR, 0.6))
            out.anchors[:] = leader[None]
            out.legend.append("dark sphere: the leader (arrows from it: who hears it)")
            out.manifest["leader"] = {"kind": "marker", "colour": f"#{LEADER_COLOUR:06x}"}
            out.manifest["marks"] = [_mark(trajectory)]
    elif leader is not None:
        out.commands.extend(_ghost(robots[0], leader, bases, centre, keys, out))
        out.anchors[:] = np.array([centre[0], centre[1], 0.0])
        out.legend.append("grey ghost: the leader's joint motion q_0(t) (robot 0's model)")
        out.manifest["leader"] = {"kind": "ghost", "colour": f"#{LEADER_COLOUR:06x}"}
        out.manifest["marks"] = [_mark(trajectory)]
    return out


def _ghost(
    robot: Robot,
    q0: np.ndarray,
    bases: np.ndarray,
    centre: np.ndarray,
    keys: np.ndarray,
    out: ObjectiveScene,
) -> list[dict]:
    """Robot 0's parts, translucent grey, posed by q_0(t), standing at the fleet's centre."""
    import pinocchio as pin

    from .meshes import _MeshCache

    root = "/lagcons/leader"
    base = bases[0].copy()
    base[:3, 3] = [centre[0], centre[1], bases[0][2, 3]]
    commands = [_set_transform(root, base)]
    model = robot.model
    data = model.createData()
    poses = np.empty((q0.shape[0], model.njoints, 4, 4))
    for f, q in enumerate(q0):
        pin.forwardKinematics(model, data, np.asarray(robot.to_pinocchio_q(q), dtype=float))
        for k in range(model.njoints):
            poses[f, k] = data.oMi[k].homogeneous
    parts = _geometry_parts(robot, _MeshCache(), False)
    for k in sorted({p.joint for p in parts}):
        path = f"{root}/j{k}"
        commands.append(_set_transform(path, poses[0, k]))
        if np.ptp(poses[:, k], axis=0).max() > 0:
            out.animations.append((path, _pose_tracks(poses[:, k], keys)))
    for index, part in enumerate(parts):
        path = f"{root}/j{part.joint}/g{index}"
        commands.append(_set_transform(path, part.placement))
        material = _material(0x555555, 0.45)
        if np.allclose(part.scale, 1.0):
            commands.append(_set_object(path, part.geometry, material, part.matrix))
        else:
            commands.append(_set_transform(f"{path}/scaled", np.diag([*part.scale, 1.0])))
            commands.append(_set_object(f"{path}/scaled", part.geometry, material, part.matrix))
    return commands
