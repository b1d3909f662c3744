"""A robot's visual parts for the playback: its URDF geometry (meshes and primitives, with
their placements in the joint frames), or cylinders along its links and spheres at its
joints when it has none."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import InvalidArgumentError
from ...models.placement import kinematic_reach
from .commands import _rotation_y_to
from .meshes import _indexed_geometry, _MeshCache, _rgb_int, geometry_model, mesh_roots

if TYPE_CHECKING:
    import pinocchio as pin

    from ...models.robot import Robot

#: three.js cylinders stand along +y, URDF's along +z
_ROT_X_90 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


def _se3(placement: pin.SE3) -> np.ndarray:
    return np.array(placement.homogeneous, dtype=float)


@dataclass
class _Part:
    """One drawable piece of a robot, in the frame of Pinocchio joint ``joint``."""

    joint: int
    placement: np.ndarray  # (4, 4) in the joint frame
    geometry: dict[str, Any]  # three.js geometry JSON (without uuid)
    matrix: np.ndarray  # (4, 4) intrinsic transform of the geometry
    colour: int | None  # own colour 0xRRGGBB, or None
    opacity: float = 1.0
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))


def _geometry_parts(robot: Robot, cache: _MeshCache, own_materials: bool) -> list[_Part]:
    """The parts of one robot, from its visual model, else collision, else primitives."""
    gmodel = geometry_model(robot)
    if gmodel is None or len(gmodel.geometryObjects) == 0:
        return _primitive_parts(robot.model)
    parts: list[_Part] = []
    for g in gmodel.geometryObjects:
        shape = g.geometry
        kind = type(shape).__name__
        placement = _se3(g.placement)
        own = _rgb_int(g.meshColor)
        opacity = float(np.clip(g.meshColor[3], 0.05, 1.0))
        mesh_path = str(getattr(g, "meshPath", "") or "")
        if kind == "Box":
            w, h, d = (2.0 * np.asarray(shape.halfSide)).tolist()
            geom = {"type": "BoxGeometry", "width": w, "height": h, "depth": d}
            parts.append(_Part(g.parentJoint, placement, geom, np.eye(4), own, opacity))
        elif kind == "Sphere":
            geom = {
                "type": "SphereGeometry",
                "radius": float(shape.radius),
                "widthSegments": 24,
                "heightSegments": 16,
            }
            parts.append(_Part(g.parentJoint, placement, geom, np.eye(4), own, opacity))
        elif kind in ("Cylinder", "Cone"):
            top = 0.0 if kind == "Cone" else float(shape.radius)
            geom = {
                "type": "CylinderGeometry",
                "radiusTop": top,
                "radiusBottom": float(shape.radius),
                "height": 2.0 * float(shape.halfLength),
                "radialSegments": 32,
            }
            parts.append(_Part(g.parentJoint, placement, geom, _ROT_X_90, own, opacity))
        elif kind == "Capsule":
            import trimesh

            caps = trimesh.creation.capsule(
                height=2.0 * float(shape.halfLength), radius=float(shape.radius), count=[16, 16]
            )
            caps.apply_translation([0, 0, -float(shape.halfLength)])
            geom, matrix = _indexed_geometry(caps)
            parts.append(_Part(g.parentJoint, placement, geom, matrix, own, opacity))
        elif mesh_path and os.path.isfile(mesh_path):
            per_colour = own_materials and not g.overrideMaterial
            pieces = cache.load(mesh_path, per_colour, mesh_roots(robot), str(robot.name))
            scale = np.asarray(g.meshScale, dtype=float).copy()
            for piece in pieces:
                c = own if piece.colour is None else piece.colour
                parts.append(
                    _Part(g.parentJoint, placement, piece.geometry, piece.matrix, c, opacity, scale)
                )
        else:
            raise InvalidArgumentError(
                f"robot {robot.name!r}: geometry {g.name!r} of type {kind} cannot be drawn"
                + (f" (mesh {mesh_path!r} not found)" if mesh_path else ""),
                value=kind,
                valid="Box, Sphere, Cylinder, Cone, Capsule or an existing mesh file",
            )
    return parts


def _primitive_parts(model: pin.Model) -> list[_Part]:
    """A sphere per joint origin and a cylinder from each joint to its children."""
    reach = kinematic_reach(model)
    radius = 0.04 * reach
    parts: list[_Part] = []
    sphere = {
        "type": "SphereGeometry",
        "radius": 1.6 * radius,
        "widthSegments": 20,
        "heightSegments": 12,
    }
    links: dict[tuple, tuple[int, np.ndarray]] = {}
    for k in range(1, model.njoints):
        parts.append(_Part(k, np.eye(4), dict(sphere), np.eye(4), None))
        vec = np.asarray(model.jointPlacements[k].translation, dtype=float)
        # the key built apart: mypy reads d[(a, *b)] as 3.11-only d[a, *b]
        key = (model.parents[k], *np.round(vec, 9))
        links[key] = (model.parents[k], vec)
    # links to frames (tips, tools) too; a frame at a joint origin adds nothing new
    for frame in model.frames:
        vec = np.asarray(frame.placement.translation, dtype=float)
        if frame.parentJoint > 0:
            key = (frame.parentJoint, *np.round(vec, 9))
            links[key] = (frame.parentJoint, vec)
    for joint, vec in links.values():
        if np.linalg.norm(vec) > 1e-9:
            parts.append(_link_cylinder(joint, np.zeros(3), vec, radius))
    return parts


def _link_cylinder(joint: int, a: np.ndarray, b: np.ndarray, radius: float) -> _Part:
    """A cylinder from a to b (in the frame of ``joint``)."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    placement = np.eye(4)
    placement[:3, :3] = _rotation_y_to(axis[None, :] / length)[0]
    placement[:3, 3] = (a + b) / 2.0
    geom = {
        "type": "CylinderGeometry",
        "radiusTop": radius,
        "radiusBottom": radius,
        "height": length,
        "radialSegments": 20,
    }
    return _Part(joint, placement, geom, np.eye(4), None)
