"""The playback's edge arrows: one per edge (i, j) of the union graph, from robot j to
robot i in j's colour with a dark outline, shown while its graph is active."""

from __future__ import annotations

from typing import Any

import numpy as np

from .commands import (
    _f32,
    _material,
    _pose_tracks,
    _rotation_y_to,
    _set_object,
    _set_property,
    _set_transform,
    _translation,
    _visible_track,
)

_OUTLINE = 1.45
_OUTLINE_COLOUR = 0x111111


def _edge_scene(
    adj: np.ndarray,
    frame_graph: np.ndarray,
    anchors: np.ndarray,
    palette: list[int],
    reach: float,
    lift: float,
    keys: np.ndarray,
    *,
    size: float | None = None,
) -> tuple[list[tuple[int, int]], list[dict], list[tuple[str, list[dict]]]]:
    """Arrows j -> i for every edge (i, j) present in some graph; visibility per frame.

    ``reach`` [m] sets the end margins, ``size`` [m] (default ``reach``) the
    shaft and head radii.
    """
    size = reach if size is None else size
    n = adj.shape[1]
    present = adj > 0
    present[:, np.arange(n), np.arange(n)] = False
    union = np.any(present, axis=0)
    edges = [(int(i), int(j)) for i, j in zip(*np.nonzero(union), strict=False)]
    shaft_r, head_r = 0.018 * size, 0.05 * size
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
        shaft_geom: dict[str, Any] = {
            "type": "CylinderGeometry",
            "radiusTop": shaft_r,
            "radiusBottom": shaft_r,
            "height": 1.0,
            "radialSegments": 12,
        }
        head_geom: dict[str, Any] = {
            "type": "CylinderGeometry",
            "radiusTop": 0.0,
            "radiusBottom": head_r,
            "height": 1.0,
            "radialSegments": 16,
        }
        on = present[frame_graph, i, j]
        tracks = [_visible_track(on, keys)]
        static = np.ptp(pose.reshape(pose.shape[0], -1), axis=0).max() < 1e-12
        commands.append(_set_transform(path, pose[0]))
        # shaft spans y in [-1, 0] before scaling; head tip at y = 0
        commands.append(_set_transform(f"{path}/shaft", _scaled_y(shaft[0], -head[0])))
        commands.append(_set_transform(f"{path}/head", _scaled_y(head[0], 0.0)))
        outline = _material(_OUTLINE_COLOUR, basic=True, side=1)
        for part, geom in (("shaft", shaft_geom), ("head", head_geom)):
            centre = _translation([0, -0.5, 0])
            commands.append(_set_object(f"{path}/{part}", geom, material, centre))
            # a wider back-face shell around it, in dark grey: an outline on any background
            wide = {
                **geom,
                **{k: _OUTLINE * float(geom[k]) for k in ("radiusTop", "radiusBottom")},
            }
            shell = _translation([0, -0.5, 0]) @ np.diag([1.0, 1.02, 1.0, 1.0])
            commands.append(_set_object(f"{path}/{part}/outline", wide, outline, shell))
        if not static:
            tracks.extend(_pose_tracks(pose, keys))
            frames = _f32(keys)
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
