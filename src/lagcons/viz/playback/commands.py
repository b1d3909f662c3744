"""MeshCat's scene commands as plain dicts (what the page and the live viewer send):
objects, transforms, properties, materials, animation tracks of poses and visibility, and
the small transforms they are built from (column-major matrices, a rotation taking +y to
a direction)."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import numpy.typing as npt


def _col_major(m: np.ndarray) -> list[float]:
    """three.js wants 4x4 matrices column-major."""
    return [float(x) for x in np.asarray(m, dtype=float).T.ravel()]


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


def _material(colour: int, opacity: float = 1.0, basic: bool = False, side: int = 2) -> dict:
    """A three.js material; ``side`` 2 draws both faces, 1 only the back ones (an outline)."""
    return {
        "type": "MeshBasicMaterial" if basic else "MeshPhongMaterial",
        "color": int(colour),
        "side": int(side),
        "transparent": bool(opacity < 1.0),
        "opacity": float(opacity),
        "reflectivity": 0.5,
    }


def _f32(a: np.ndarray) -> Any:
    """A float32 array as a msgpack extension the viewer decodes to a Float32Array."""
    import umsgpack

    return umsgpack.Ext(0x17, np.ascontiguousarray(a, dtype="<f4").tobytes())


def _pose_tracks(poses: np.ndarray, keys: np.ndarray) -> list[dict]:
    """position + quaternion tracks for poses (F, 4, 4) at ``keys`` (F,) (frame units)."""
    from scipy.spatial.transform import Rotation

    frames = keys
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


def _visible_track(on: np.ndarray, keys: np.ndarray | None = None) -> dict:
    """A boolean ``visible`` track keyed only where visibility changes (and at both ends).

    ``keys`` (F,): each frame's key time in frame units (default 0, 1, ..., F - 1).
    """
    on = np.asarray(on, dtype=bool)
    at = np.arange(on.size, dtype=float) if keys is None else np.asarray(keys, dtype=float)
    picks = [0, *(np.flatnonzero(on[1:] != on[:-1]) + 1).tolist()]
    if picks[-1] != on.size - 1:
        picks.append(on.size - 1)
    return {
        "name": ".visible",
        "type": "boolean",
        "times": [float(at[k]) for k in picks],
        "values": [bool(on[k]) for k in picks],
    }


def _translation(p: npt.ArrayLike) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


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
