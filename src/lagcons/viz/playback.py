"""MeshCat 3D playback of a fleet trajectory: an offline HTML page and a live viewer.

This is the only lagcons module that uses meshcat (and trimesh, for meshes);
both are imported inside the functions, so ``import lagcons`` stays light.

Scene layout (MeshCat paths)::

    /lagcons                       the fleet, shifted so its centre is at the origin
    /lagcons/robots/<id>           robot base placement (static), <id> = "<i>_<name>"
    /lagcons/robots/<id>/j<k>      pose of Pinocchio joint k in the base frame (animated)
    /lagcons/robots/<id>/j<k>/g<p> one visual part, static placement in the joint frame
                                   (a child ``scaled`` node carries a mesh scale != 1)
    /lagcons/edges/<i>_<j>         arrow of edge (i, j): information flows j -> i
                                   (``visible`` animated with the topology)

Colours: by default every robot is drawn in one colour of its own (matplotlib's
"tab10" order, so robot i has the colour of its curve in the figures) and each
arrow in its sender's colour. ``colors="materials"`` keeps the robots' own
materials instead (URDF colours, and per-material colours of DAE meshes).

Meshes: each mesh file is loaded once per export (trimesh), merged per colour
and sent once however many robots use it, as an indexed three.js
BufferGeometry with int16 positions (see :func:`_indexed_geometry`); the
viewer computes the normals. A six-UR page (UR3/5/10 x 2, 20 s at 50 fps) is
about 4.6 MB.

Time: frame k of the animation is at page time k / fps [s] and shows the
trajectory at time t[0] + k / fps, using the last sample at or before it.

The page honours a URL fragment ``#t=<seconds>``: it seeks the animation to that
time, pauses it, and writes the page state as JSON into the hidden element
``<pre id="lagcons-state">`` (and sets ``data-lagcons-ready="1"`` on ``<body>``).
Optional ``&w=<px>&h=<px>`` fixes the drawing size, ``&hide=robots,edges`` hides
those groups (for comparing a screenshot with an empty scene). The state::

    {"time": 3.2, "frame": 160, "graph": 1,
     "robots": [{"id": "0_arm", "name": "arm", "meshes": 5, "visible_meshes": 5,
                 "screen_box": [x0, y0, x1, y1]}, ...],   # pixels, origin top left
     "edges": [[i, j], ...]}                               # edges drawn at that time

``robots`` and ``edges`` are read back from the three.js scene itself (object
visibility after the seek), not copied from the trajectory, so a test can
compare them with the topology. :mod:`lagcons.browser` reads it with headless
Chromium.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time as _time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import DofMismatchError, InvalidArgumentError, PlaybackError, ShapeError

__all__ = ["export_html", "play", "LiveViewer", "default_base_placements", "TAB10"]

#: matplotlib's "tab10" colours, 0xRRGGBB; robot i gets TAB10[i % 10].
TAB10: tuple[int, ...] = (
    0x1F77B4,
    0xFF7F0E,
    0x2CA02C,
    0xD62728,
    0x9467BD,
    0x8C564B,
    0xE377C2,
    0x7F7F7F,
    0xBCBD22,
    0x17BECF,
)

_EDGE_ANCHORS = ("base", "end_effector")
_MESH_REF = "lagcons-mesh:"


# ----------------------------------------------------------------------------
# input checking
# ----------------------------------------------------------------------------


def _count(k: int, word: str) -> str:
    """``"1 robot"``, ``"6 robots"``."""
    return f"{k} {word}" if k == 1 else f"{k} {word}s"


def _check_inputs(trajectory: Any, robots: Sequence[Any], fps: float) -> tuple[np.ndarray, ...]:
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
        if int(robot.dof) != q.shape[2]:
            raise DofMismatchError(
                f"robot {i} ({robot.name!r}) has {robot.dof} joints, trajectory.q has {q.shape[2]}",
                value=int(robot.dof),
                valid=q.shape[2],
            )
    if adj.ndim != 3 or adj.shape[1:] != (n, n):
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


def frame_samples(t: np.ndarray, fps: float) -> np.ndarray:
    """Sample index shown at each animation frame.

    Frame k is at time t[0] + k / fps [s] and shows the last sample at or
    before it. Returns an int array of shape (F,), F = floor((t[-1] - t[0]) fps) + 1.
    """
    t = np.asarray(t, dtype=float)
    span = float(t[-1] - t[0])
    n_frames = int(np.floor(span * fps + 1e-9)) + 1
    ft = t[0] + np.arange(n_frames) / fps
    tol = 1e-9 * max(1.0, abs(float(t[-1])))
    return np.clip(np.searchsorted(t, ft + tol, side="right") - 1, 0, t.size - 1)


# ----------------------------------------------------------------------------
# geometry helpers
# ----------------------------------------------------------------------------


def _reach(model: Any) -> float:
    """Longest kinematic path from the base to any frame [m] (at least 0.1)."""
    length = np.zeros(model.njoints)
    for k in range(1, model.njoints):
        parent = model.parents[k]
        length[k] = length[parent] + np.linalg.norm(model.jointPlacements[k].translation)
    best = float(length.max(initial=0.0))
    for frame in model.frames:
        best = max(best, length[frame.parentJoint] + np.linalg.norm(frame.placement.translation))
    return max(best, 0.1)


def default_base_placements(robots: Sequence[Any]) -> np.ndarray:
    """Circle layout, centred at the origin, sized so neighbouring arms cannot touch.

    Robot i stands at angle 2 pi i / n on a circle whose chord between
    neighbours is 1.6 times the largest reach. Returns (n, 4, 4) homogeneous
    transforms [m] (identity rotations).
    """
    n = len(robots)
    reach = max(_reach(r.model) for r in robots)
    spacing = 1.6 * reach
    radius = 0.0 if n == 1 else spacing / (2.0 * np.sin(np.pi / n))
    out = np.tile(np.eye(4), (n, 1, 1))
    angles = 2.0 * np.pi * np.arange(n) / n
    out[:, 0, 3] = radius * np.cos(angles)
    out[:, 1, 3] = radius * np.sin(angles)
    return out


def _base_placements(base_placements: Any, n: int, robots: Sequence[Any]) -> np.ndarray:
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


def _parse_colour(c: Any, i: int) -> int:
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


def _robot_colours(colors: Any, n: int) -> tuple[list[int], bool]:
    """Return one colour per robot and whether the robots' own materials are kept."""
    palette = [TAB10[i % len(TAB10)] for i in range(n)]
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


def _rgb_int(rgba: Any) -> int:
    r, g, b = (np.clip(np.asarray(rgba, dtype=float)[:3], 0, 1) * 255).round().astype(int)
    return int(r) << 16 | int(g) << 8 | int(b)


def _se3(placement: Any) -> np.ndarray:
    return np.array(placement.homogeneous, dtype=float)


def _col_major(m: np.ndarray) -> list[float]:
    """three.js wants 4x4 matrices column-major."""
    return [float(x) for x in np.asarray(m, dtype=float).T.ravel()]


_ROT_X_90 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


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


#: Faces meeting at more than this angle [rad] keep a hard edge; smoother ones are shaded smooth.
CREASE_ANGLE = np.radians(30.0)

#: msgpack extension codes of meshcat's viewer for typed arrays
_EXT_CODES = {
    "<i2": (0x13, "Int16Array"),
    "<u2": (0x14, "Uint16Array"),
    "<u4": (0x16, "Uint32Array"),
}


def _typed(a: np.ndarray, dtype: str, item_size: int) -> dict[str, Any]:
    """A three.js BufferAttribute JSON whose array is a msgpack typed-array extension."""
    import umsgpack

    code, name = _EXT_CODES[dtype]
    return {
        "itemSize": item_size,
        "type": name,
        "array": umsgpack.Ext(code, np.ascontiguousarray(a, dtype=dtype).tobytes()),
        "normalized": False,
    }


def _indexed_geometry(mesh: Any) -> tuple[dict[str, Any], np.ndarray]:
    """A compact three.js BufferGeometry of a trimesh mesh, and its dequantising matrix.

    Vertices are merged, then split again along creases sharper than
    :data:`CREASE_ANGLE` (so that hard edges stay hard under the viewer's
    ``computeVertexNormals``, which runs because no normals are sent).
    Positions are int16 on a uniform grid over the mesh's bounding box (step =
    largest extent / 65534, i.e. ~10 um for a 0.7 m UR10 link); the returned
    (4, 4) matrix maps them back to metres. Indices are uint16 when possible.
    """
    import trimesh

    merged = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    smooth = trimesh.graph.smooth_shade(merged, angle=CREASE_ANGLE)
    v = np.asarray(smooth.vertices, dtype=float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2.0
    step = max(float((hi - lo).max()) / 65534.0, 1e-12)
    quantised = np.round((v - centre) / step)
    matrix = np.diag([step, step, step, 1.0])
    matrix[:3, 3] = centre
    faces = np.asarray(smooth.faces)
    index_type = "<u2" if len(v) <= 0xFFFF else "<u4"
    data = {
        "attributes": {"position": _typed(quantised, "<i2", 3)},
        "index": _typed(faces.ravel(), index_type, 1),
    }
    return {"type": "BufferGeometry", "data": data}, matrix


@dataclass(frozen=True)
class _Mesh:
    """One piece of a mesh file, ready to send: geometry JSON, its matrix, its own colour."""

    geometry: dict[str, Any]
    matrix: np.ndarray
    colour: int | None


class _MeshCache:
    """Loads mesh files once per export: same file -> same geometry, sent once."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, bool], list[_Mesh]] = {}

    def load(self, path: str, per_colour: bool) -> list[_Mesh]:
        """The pieces of one mesh file: one piece, or one per material colour."""
        key = (os.path.realpath(path), per_colour)
        if key not in self._cache:
            self._cache[key] = self._load(path, per_colour)
        return self._cache[key]

    @staticmethod
    def _load(path: str, per_colour: bool) -> list[_Mesh]:
        import trimesh

        try:
            loaded = trimesh.load(path, force=None)
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise InvalidArgumentError(
                f"cannot load mesh {path!r}: {exc}", value=path, valid="a readable mesh file"
            ) from exc
        meshes = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
        meshes = [m for m in meshes if isinstance(m, trimesh.Trimesh) and len(m.faces)]
        groups: dict[int | None, list[Any]] = {}
        for m in meshes:
            colour = _trimesh_colour(m) if per_colour else None
            groups.setdefault(colour, []).append(m)
        out = []
        for colour, parts in groups.items():
            merged = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
            out.append(_Mesh(*_indexed_geometry(merged), colour))
        return out


def _trimesh_colour(mesh: Any) -> int | None:
    visual = mesh.visual
    material = getattr(visual, "material", None)
    if material is not None:
        colour = getattr(material, "main_color", None)
        if colour is not None:
            return _rgb_int(np.asarray(colour, dtype=float) / 255.0)
    if getattr(visual, "kind", None) in ("face", "vertex"):
        return _rgb_int(np.asarray(visual.main_color, dtype=float) / 255.0)
    return None


def _geometry_parts(robot: Any, cache: _MeshCache, own_materials: bool) -> list[_Part]:
    """The parts of one robot, from its visual model, else collision, else primitives."""
    gmodel = getattr(robot, "visual_model", None)
    if gmodel is None:
        gmodel = getattr(robot, "collision_model", None)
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
            pieces = cache.load(mesh_path, per_colour=own_materials and not g.overrideMaterial)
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


def _primitive_parts(model: Any) -> list[_Part]:
    """A sphere per joint origin and a cylinder from each joint to its children."""
    reach = _reach(model)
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


def _rotation_y_to(u: np.ndarray) -> np.ndarray:
    """Rotations (F, 3, 3) taking the y axis onto the unit vectors u (F, 3)."""
    from scipy.spatial.transform import Rotation

    y = np.array([0.0, 1.0, 0.0])
    cross = np.cross(y, u)
    dot = u @ y
    quat = np.concatenate([cross, (1.0 + dot)[:, None]], axis=1)
    opposite = dot < -1.0 + 1e-9
    quat[opposite] = [1.0, 0.0, 0.0, 0.0]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return Rotation.from_quat(quat).as_matrix()


# ----------------------------------------------------------------------------
# scene construction (lowered MeshCat commands)
# ----------------------------------------------------------------------------


def _uuid(*parts: Any) -> str:
    return hashlib.sha1("/".join(map(str, parts)).encode()).hexdigest()[:32]


def _set_object(path: str, geom: dict, material: dict, matrix: np.ndarray) -> dict:
    gid, mid = _uuid(path, "g"), _uuid(path, "m")
    return {
        "type": "set_object",
        "path": path,
        "object": {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [{**geom, "uuid": gid}],
            "materials": [{**material, "uuid": mid}],
            "object": {
                "uuid": _uuid(path, "o"),
                "type": "Mesh",
                "geometry": gid,
                "material": mid,
                "matrix": _col_major(matrix),
            },
        },
    }


def _set_transform(path: str, matrix: np.ndarray) -> dict:
    return {"type": "set_transform", "path": path, "matrix": _col_major(matrix)}


def _set_property(path: str, prop: str, value: Any) -> dict:
    return {"type": "set_property", "path": path, "property": prop, "value": value}


def _material(colour: int, opacity: float = 1.0, basic: bool = False) -> dict:
    return {
        "type": "MeshBasicMaterial" if basic else "MeshPhongMaterial",
        "color": int(colour),
        "side": 2,
        "transparent": bool(opacity < 1.0),
        "opacity": float(opacity),
        "reflectivity": 0.5,
    }


def _f32(a: np.ndarray) -> Any:
    """A float32 array as a msgpack extension the viewer decodes to a Float32Array."""
    import umsgpack

    return umsgpack.Ext(0x17, np.ascontiguousarray(a, dtype="<f4").tobytes())


def _pose_tracks(poses: np.ndarray) -> list[dict]:
    """position + quaternion tracks for poses (F, 4, 4); times in frame units."""
    from scipy.spatial.transform import Rotation

    frames = np.arange(poses.shape[0], dtype=float)
    quat = Rotation.from_matrix(poses[:, :3, :3]).as_quat()  # x, y, z, w (three.js order)
    return [
        {
            "name": ".position",
            "type": "vector3",
            "times": _f32(frames),
            "values": _f32(poses[:, :3, 3]),
        },
        {"name": ".quaternion", "type": "quaternion", "times": _f32(frames), "values": _f32(quat)},
    ]


def _visible_track(on: np.ndarray) -> dict:
    """A boolean ``visible`` track keyed only where visibility changes (and at both ends)."""
    on = np.asarray(on, dtype=bool)
    keys = [0, *(np.flatnonzero(on[1:] != on[:-1]) + 1).tolist()]
    if keys[-1] != on.size - 1:
        keys.append(on.size - 1)
    return {
        "name": ".visible",
        "type": "boolean",
        "times": [float(k) for k in keys],
        "values": [bool(on[k]) for k in keys],
    }


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", str(name)) or "robot"


@dataclass
class _Scene:
    commands: list[dict]
    manifest: dict[str, Any]


def _build_scene(
    trajectory: Any,
    robots: Sequence[Any],
    *,
    fps: float,
    base_placements: Any,
    edge_anchor: str,
    colors: Any,
    edge_height: float | None,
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
    reach = max(_reach(r.model) for r in robots)
    if edge_height is None:
        edge_height = 0.1 * reach if edge_anchor == "base" else 0.0
    samples = frame_samples(t, fps)
    n_frames = samples.size
    centre = np.zeros(3)
    centre[:2] = bases[:, :2, 3].mean(axis=0)

    commands: list[dict] = [_set_transform("/lagcons", _translation(-centre))]
    cache = _MeshCache()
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
            qp = np.asarray(robot.to_pinocchio_q(q[s, i]), dtype=float)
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
                animations.append((jpath, _pose_tracks(poses[:, k])))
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

    edges, edge_commands, edge_animations = _edge_scene(
        adj, gi[samples], anchors, palette, reach, edge_height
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
        "robots": [{"id": r, "name": nm} for r, nm in zip(robot_ids, robot_names, strict=False)],
        "edges": [list(e) for e in edges],
        "frame_graph": gi[samples].tolist(),
    }
    return _Scene(commands, manifest)


def _translation(p: npt.ArrayLike) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def _edge_scene(
    adj: np.ndarray,
    frame_graph: np.ndarray,
    anchors: np.ndarray,
    palette: list[int],
    reach: float,
    lift: float,
) -> tuple[list[tuple[int, int]], list[dict], list[tuple[str, list[dict]]]]:
    """Arrows j -> i for every edge (i, j) present in some graph; visibility per frame."""
    n = adj.shape[1]
    present = adj > 0
    present[:, np.arange(n), np.arange(n)] = False
    union = np.any(present, axis=0)
    edges = [(int(i), int(j)) for i, j in zip(*np.nonzero(union), strict=False)]
    shaft_r, head_r = 0.018 * reach, 0.05 * reach
    commands: list[dict] = []
    animations: list[tuple[str, list[dict]]] = []
    up = np.array([0.0, 0.0, 1.0])
    for i, j in edges:
        start = anchors[j] + lift * up  # (F, 3)
        end = anchors[i] + lift * up
        vec = end - start
        length = np.linalg.norm(vec, axis=1)
        u = np.where(length[:, None] > 1e-9, vec / np.maximum(length, 1e-12)[:, None], [1.0, 0, 0])
        if union[j, i]:  # a reverse arrow exists: shift both sideways (to their right)
            side = np.cross(u, up)
            norm = np.linalg.norm(side, axis=1, keepdims=True)
            side = np.where(norm > 1e-9, side / np.maximum(norm, 1e-12), [0.0, 1.0, 0.0])
            start = start + 2.5 * head_r * side
            end = end + 2.5 * head_r * side
        margin = np.minimum(0.2 * length, 0.15 * reach)
        start = start + margin[:, None] * u
        end = end - margin[:, None] * u
        eff = np.maximum(length - 2 * margin, 1e-6)
        head = np.minimum(0.35 * eff, 4.0 * head_r)
        shaft = np.maximum(eff - head, 1e-6)
        pose = np.tile(np.eye(4), (length.size, 1, 1))
        pose[:, :3, :3] = _rotation_y_to(u)
        pose[:, :3, 3] = end
        path = f"/lagcons/edges/{i}_{j}"
        material = _material(palette[j], basic=True)
        shaft_geom = {
            "type": "CylinderGeometry",
            "radiusTop": shaft_r,
            "radiusBottom": shaft_r,
            "height": 1.0,
            "radialSegments": 12,
        }
        head_geom = {
            "type": "CylinderGeometry",
            "radiusTop": 0.0,
            "radiusBottom": head_r,
            "height": 1.0,
            "radialSegments": 16,
        }
        on = present[frame_graph, i, j]
        tracks = [_visible_track(on)]
        static = np.ptp(pose.reshape(pose.shape[0], -1), axis=0).max() < 1e-12
        commands.append(_set_transform(path, pose[0]))
        # shaft spans y in [-1, 0] before scaling; head tip at y = 0
        commands.append(_set_transform(f"{path}/shaft", _scaled_y(shaft[0], -head[0])))
        commands.append(
            _set_object(f"{path}/shaft", shaft_geom, material, _translation([0, -0.5, 0]))
        )
        commands.append(_set_transform(f"{path}/head", _scaled_y(head[0], 0.0)))
        commands.append(
            _set_object(f"{path}/head", head_geom, material, _translation([0, -0.5, 0]))
        )
        if not static:
            tracks.extend(_pose_tracks(pose))
            frames = _f32(np.arange(length.size, dtype=float))
            for part, ln, off in (("shaft", shaft, -head), ("head", head, np.zeros_like(head))):
                scale = np.stack([np.ones_like(ln), ln, np.ones_like(ln)], axis=1)
                pos = np.stack([np.zeros_like(off), off, np.zeros_like(off)], axis=1)
                animations.append(
                    (
                        f"{path}/{part}",
                        [
                            {
                                "name": ".scale",
                                "type": "vector3",
                                "times": frames,
                                "values": _f32(scale),
                            },
                            {
                                "name": ".position",
                                "type": "vector3",
                                "times": frames,
                                "values": _f32(pos),
                            },
                        ],
                    )
                )
        animations.append((path, tracks))
        commands.append(_set_property(path, "visible", bool(on[0])))
    return edges, commands, animations


def _scaled_y(length: float, offset: float) -> np.ndarray:
    m = np.diag([1.0, float(length), 1.0, 1.0])
    m[1, 3] = float(offset)
    return m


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


# ----------------------------------------------------------------------------
# the offline page
# ----------------------------------------------------------------------------


def _viewer_js() -> str:
    """The MeshCat viewer's bundled JavaScript (found without importing meshcat)."""
    import importlib.util

    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise PlaybackError("meshcat is not installed", value=None, valid="pip install meshcat")
    path = Path(list(spec.submodule_search_locations)[0]) / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _encode_payload(scene: _Scene) -> tuple[bytes, int, int]:
    """Length-prefixed msgpack commands, meshes replaced by references to a table sent first.

    Returns (gzip bytes, number of unique meshes, number of mesh references).
    """
    import umsgpack

    table: dict[str, Any] = {}
    refs = 0
    out = []
    for cmd in scene.commands:
        if cmd["type"] == "set_object":
            cmd = {**cmd, "object": {**cmd["object"]}}  # the scene's own commands stay intact
            geoms = []
            for geom in cmd["object"]["geometries"]:
                if geom.get("type") == "BufferGeometry":
                    key = hashlib.sha1(umsgpack.packb(geom["data"])).hexdigest()
                    table.setdefault(key, geom["data"])
                    geom = {**geom, "data": _MESH_REF + key}
                    refs += 1
                geoms.append(geom)
            cmd["object"]["geometries"] = geoms
        out.append(umsgpack.packb(cmd))
    first = umsgpack.packb({"type": "lagcons_meshes", "path": "", "meshes": table})
    chunks = [first, *out]
    raw = b"".join(len(c).to_bytes(4, "little") + c for c in chunks)
    return gzip.compress(raw, compresslevel=6, mtime=0), len(table), refs


_PAGE_JS = r"""
(async function () {
  const manifest = JSON.parse(document.getElementById("lagcons-manifest").textContent);
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  let meshes = {};
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "lagcons_meshes") { meshes = cmd.meshes; return; }
    if (cmd.type === "set_object" && cmd.object.geometries) {
      for (const g of cmd.object.geometries) {
        if (typeof g.data === "string" && g.data.startsWith("__REF__")) {
          g.data = meshes[g.data.slice(__REFLEN__)];  // the loader copies the arrays
        }
      }
    }
    handle(cmd);
  };
  const b64 = document.getElementById("lagcons-data").textContent.trim();
  const bin = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
  const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("gzip"));
  const raw = new Uint8Array(await new Response(stream).arrayBuffer());
  const view = new DataView(raw.buffer);
  for (let at = 0; at < raw.length;) {
    const len = view.getUint32(at, true);
    viewer.handle_command_bytearray(raw.subarray(at + 4, at + 4 + len));
    at += 4 + len;
  }
  meshes = {};
  const overlay = document.getElementById("lagcons-overlay");
  const frameAt = (t) =>
    Math.max(0, Math.min(manifest.frames - 1, Math.floor(t * manifest.fps + 1e-6)));
  function state(t) {
    const THREE = MeshCat.THREE;
    viewer.render();
    const size = new THREE.Vector2();
    viewer.renderer.getSize(size);
    const robots = manifest.robots.map(r => {
      const node = viewer.scene_tree.find(["lagcons", "robots", r.id]).object;
      let all = 0, shown = 0;
      node.traverse(o => { if (o.isMesh) all++; });
      node.traverseVisible(o => { if (o.isMesh) shown++; });
      const box = new THREE.Box3().setFromObject(node);
      let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
      for (const cx of [box.min.x, box.max.x]) for (const cy of [box.min.y, box.max.y])
        for (const cz of [box.min.z, box.max.z]) {
          const v = new THREE.Vector3(cx, cy, cz).project(viewer.camera);
          const px = (v.x + 1) / 2 * size.x, py = (1 - v.y) / 2 * size.y;
          x0 = Math.min(x0, px); x1 = Math.max(x1, px);
          y0 = Math.min(y0, py); y1 = Math.max(y1, py);
        }
      return {id: r.id, name: r.name, meshes: all, visible_meshes: shown,
              screen_box: [x0, y0, x1, y1].map(Math.round)};
    });
    const edges = manifest.edges.filter(([i, j]) => {
      let o = viewer.scene_tree.find(["lagcons", "edges", i + "_" + j]).object, on = true;
      for (; o; o = o.parent) on = on && o.visible;
      return on;
    });
    const f = frameAt(t);
    return {time: t, frame: f, graph: manifest.frame_graph[f], robots: robots, edges: edges,
            size: [size.x, size.y]};
  }
  function seekFromHash() {
    const args = new URLSearchParams(location.hash.slice(1));
    const w = parseInt(args.get("w")), h = parseInt(args.get("h"));
    if (w > 0 && h > 0) {
      const pane = document.getElementById("meshcat-pane");
      pane.style.width = w + "px"; pane.style.height = h + "px";
      // the viewer resizes to the window on load and on resize: keep w x h instead
      const resize = Object.getPrototypeOf(viewer).set_3d_pane_size;
      viewer.set_3d_pane_size = (ww, hh) => resize.call(viewer, ww || w, hh || h);
      viewer.set_3d_pane_size(w, h);
    }
    for (const part of (args.get("hide") || "").split(",")) {
      if (part === "robots" || part === "edges") {
        viewer.scene_tree.find(["lagcons", part]).object.visible = false;
      }
    }
    const t = parseFloat(args.get("t"));
    if (!isFinite(t)) return false;
    viewer.animator.pause();
    viewer.animator.seek(t);
    viewer.animator.display_progress(t);
    const s = state(t);
    document.getElementById("lagcons-state").textContent = JSON.stringify(s);
    document.body.dataset.lagconsReady = "1";
    return true;
  }
  window.lagconsState = state;
  if (!seekFromHash()) {
    viewer.gui.open();
    document.getElementById("lagcons-state").textContent = JSON.stringify(state(0));
    document.body.dataset.lagconsReady = "1";
  }
  window.addEventListener("hashchange", seekFromHash);
  (function tick() {
    const f = frameAt(viewer.animator.time);
    const g = manifest.frame_graph[f];
    overlay.textContent = `${manifest.title}   t = ${(f / manifest.fps).toFixed(2)} s   graph ${g}`;
    requestAnimationFrame(tick);
  })();
})().catch(e => {
  document.getElementById("lagcons-state").textContent = JSON.stringify({error: String(e)});
  document.body.dataset.lagconsReady = "error";
});
"""


def _page(scene: _Scene, title: str) -> tuple[str, dict[str, Any]]:
    payload, unique, refs = _encode_payload(scene)
    manifest = {**scene.manifest, "title": title}
    js = _PAGE_JS.replace("__REFLEN__", str(len(_MESH_REF))).replace("__REF__", _MESH_REF)
    esc_title = title.replace("&", "&amp;").replace("<", "&lt;")
    data = base64.b64encode(payload).decode()
    manifest_json = json.dumps(manifest).replace("</", "<\\/")
    html = f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{esc_title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#lagcons-overlay {{ position: absolute; left: 8px; bottom: 8px; font: 14px sans-serif;
  color: #fff; text-shadow: 0 0 3px #000; pointer-events: none; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="lagcons-overlay"></div>
<pre id="lagcons-state" hidden></pre>
<script type="application/json" id="lagcons-manifest">{manifest_json}</script>
<script type="application/octet-stream" id="lagcons-data">{data}</script>
<script>{_viewer_js()}</script>
<script>{js}</script>
</body>
</html>
"""
    stats = {"unique_meshes": unique, "mesh_references": refs, "payload_bytes": len(payload)}
    return html, stats


def export_html(
    trajectory: Any,
    robots: Sequence[Any],
    path: str | os.PathLike[str],
    *,
    fps: float = 50.0,
    base_placements: Any = None,
    edge_anchor: str = "base",
    colors: Any = None,
    title: str | None = None,
    edge_height: float | None = None,
) -> Path:
    """Write a self-contained HTML page replaying ``trajectory`` in 3D.

    The page needs no network and no server: the MeshCat viewer's JavaScript is
    inlined, the scene is embedded (gzip, base64) and unpacked in the browser.
    It has play, pause and a time scrubber ("Open Controls" > Animations), and
    honours ``page.html#t=<seconds>`` (see the module docstring).

    Parameters
    ----------
    trajectory:
        ``t`` (N,) [s], ``q`` (N, n, m) [rad or m], ``graph_index`` (N,) int,
        ``graph_adjacency`` (K, n, n) (w_ij > 0: robot i receives from j).
    robots:
        n robots with ``name``, ``dof``, ``model``, ``visual_model``,
        ``collision_model`` and ``to_pinocchio_q``.
    path:
        Output file; written atomically (temporary file, then rename): an
        existing file is replaced, a folder, a link or a path under a file is
        refused (:class:`~lagcons.errors.OutputError`); missing folders are made.
    fps:
        Animation frame rate [1/s]; frame k shows the sample at or before t[0] + k / fps.
    base_placements:
        (n, 4, 4) homogeneous transforms or (n, 3) positions [m] of the bases;
        default :func:`default_base_placements` (a circle).
    edge_anchor:
        ``"base"`` (arrows between bases) or ``"end_effector"`` (between the
        origins of each model's last frame).
    colors:
        None (one tab10 colour per robot), ``"materials"`` (the robots' own
        materials) or n colours ('#rrggbb', 0xRRGGBB or RGB in [0, 1]).
    title:
        Page title and overlay text; default "lagcons: <n> robots".
    edge_height:
        Height [m] added to the arrow ends; default 0.1 x the largest reach
        for bases, 0 for end effectors.

    Returns
    -------
    The absolute path of the page.
    """
    from .._io import atomic_write_text, check_file_target

    check_file_target(path)  # before the scene is built: a bad path fails fast
    scene = _build_scene(
        trajectory,
        robots,
        fps=fps,
        base_placements=base_placements,
        edge_anchor=edge_anchor,
        colors=colors,
        edge_height=edge_height,
    )
    title = title if title is not None else f"lagcons: {_count(len(robots), 'robot')}"
    html, _ = _page(scene, title)
    return atomic_write_text(path, html)


# ----------------------------------------------------------------------------
# the live viewer
# ----------------------------------------------------------------------------

_SERVER_CODE = r"""
import os, sys, threading, time
import meshcat.servers.zmqserver as z

# the server dies with the process that started it (even when that one is killed)
parent = int(sys.argv[1])

def watch_parent():
    while os.getppid() == parent:
        time.sleep(0.25)
    os._exit(0)

threading.Thread(target=watch_parent, daemon=True).start()

class LoopbackBridge(z.ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address="127.0.0.1", **kw)
        return app

bridge = LoopbackBridge(host="127.0.0.1")
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
bridge.run()
"""


class LiveViewer:
    """A MeshCat server on 127.0.0.1 (HTTP and ZeroMQ), in its own process group.

    Use as a context manager, or call :meth:`close`; the server is also
    terminated when the object is garbage-collected or the interpreter exits,
    and it exits by itself within a second when the process that started it
    dies (it watches its parent), so no listener outlives its owner.

    Attributes: ``web_url`` (open it in a browser), ``zmq_url``, ``pid``.
    """

    def __init__(self, *, startup_timeout: float = 20.0) -> None:
        import zmq

        env = dict(os.environ)
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, str(os.getpid())],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
        )
        self.pid: int = self._proc.pid
        self._finalizer = weakref.finalize(self, _terminate, self._proc)
        urls: dict[str, str] = {}
        deadline = _time.monotonic() + startup_timeout
        assert self._proc.stdout is not None
        while len(urls) < 2:
            line = self._proc.stdout.readline().decode("utf-8", "replace").strip()
            if "=" in line and line.split("=", 1)[0] in ("zmq_url", "web_url"):
                key, value = line.split("=", 1)
                urls[key] = value
            if (not line and self._proc.poll() is not None) or _time.monotonic() > deadline:
                self.close()
                raise PlaybackError(
                    "the MeshCat server did not start",
                    value=self._proc.returncode,
                    valid="a running server",
                )
        self.zmq_url: str = urls["zmq_url"]
        self.web_url: str = urls["web_url"]
        self._socket: zmq.Socket[bytes] | None = zmq.Context.instance().socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(self.zmq_url)

    def send(self, command: dict) -> None:
        """Send one lowered MeshCat command (a dict with ``type`` and ``path``)."""
        import umsgpack

        sock = self._socket
        if sock is None:
            raise PlaybackError(
                "the viewer is closed", value="closed", valid="a LiveViewer before close()"
            )
        sock.send_multipart(
            [command["type"].encode(), command["path"].encode(), umsgpack.packb(command)]
        )
        sock.recv()

    def open(self) -> None:
        """Open :attr:`web_url` in the default web browser."""
        import webbrowser

        webbrowser.open(self.web_url, new=2)

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc.poll() is None

    def close(self) -> None:
        """Close the socket and terminate the server's whole process group (idempotent)."""
        sock = getattr(self, "_socket", None)
        if sock is not None:
            sock.close(linger=0)
            self._socket = None
        self._finalizer()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _terminate(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def play(
    trajectory: Any,
    robots: Sequence[Any],
    *,
    fps: float = 50.0,
    base_placements: Any = None,
    edge_anchor: str = "base",
    colors: Any = None,
    edge_height: float | None = None,
    open_browser: bool = False,
    viewer: LiveViewer | None = None,
) -> LiveViewer:
    """Show the same scene as :func:`export_html` in a live MeshCat viewer.

    Starts a :class:`LiveViewer` listening on 127.0.0.1 only (unless ``viewer``
    is given, then reuses it) and sends the scene; the animation plays when a
    browser connects (the server replays the scene to new browsers). Arguments
    as for :func:`export_html`. Returns the viewer: ``close()`` it (or use it as
    a context manager) to stop the server.
    """
    scene = _build_scene(
        trajectory,
        robots,
        fps=fps,
        base_placements=base_placements,
        edge_anchor=edge_anchor,
        colors=colors,
        edge_height=edge_height,
    )
    live = viewer if viewer is not None else LiveViewer()
    try:
        for cmd in scene.commands:
            live.send(cmd)
    except BaseException:
        if viewer is None:
            live.close()
        raise
    if open_browser:
        live.open()
    return live
