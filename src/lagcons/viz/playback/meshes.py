"""Mesh files for the 3D playback: loaded once, merged per colour, sent as compact geometry.

Each mesh file is loaded once per export (trimesh, imported inside the
functions), merged per colour and sent once however many robots use it, as an
indexed three.js BufferGeometry with int16 positions (see
:func:`_indexed_geometry`); the viewer computes the normals. A six-UR page
(UR3/5/10 x 2, 20 s at 50 fps) is about 4.6 MB.

**Files from outside the robot.** A URDF may name any file as a mesh (an absolute
path, ``file:///...``), and a page carries its meshes to whoever it is shared with.
A mesh is embedded only when it lies inside one of the robot's folders
(:func:`mesh_roots`: the URDF's folder and the package directories its ``package://``
paths are resolved in, the file-system root excepted), unless the caller allows
outside ones (``allow_outside_meshes=True``, ``--allow-outside-meshes``). The page's
manifest and a run's summary list the mesh files embedded (:func:`mesh_files`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from ...errors import InvalidArgumentError

if TYPE_CHECKING:
    import trimesh


def _rgb_int(rgba: npt.ArrayLike) -> int:
    r, g, b = (np.clip(np.asarray(rgba, dtype=float)[:3], 0, 1) * 255).round().astype(int)
    return int(r) << 16 | int(g) << 8 | int(b)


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


def _indexed_geometry(mesh: trimesh.Trimesh) -> tuple[dict[str, Any], np.ndarray]:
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


def mesh_roots(robot: Any) -> tuple[str, ...]:
    """The folders a robot's mesh files may come from: its URDF's folder and its package
    directories (resolved, the file-system root excepted)."""
    folders = [*getattr(robot, "package_dirs", ())]
    urdf = getattr(robot, "urdf_path", None)
    if urdf is not None:
        folders.insert(0, os.path.dirname(os.fspath(urdf)))
    roots = dict.fromkeys(os.path.realpath(f) for f in folders if f)
    return tuple(r for r in roots if os.path.dirname(r) != r)


def geometry_model(robot: Any) -> Any:
    """The geometry a robot is drawn with: its visual model, else its collision model."""
    gmodel = getattr(robot, "visual_model", None)
    return gmodel if gmodel is not None else getattr(robot, "collision_model", None)


def _inside(path: str, roots: tuple[str, ...]) -> bool:
    real = os.path.realpath(path)
    return any(os.path.commonpath([real, root]) == root for root in roots)


def _outside_error(robot_name: str, path: str, roots: tuple[str, ...]) -> InvalidArgumentError:
    where = ", ".join(repr(r) for r in roots) or "(none)"
    return InvalidArgumentError(
        f"robot {robot_name!r}: the mesh {path!r} is outside the robot's folders ({where}); "
        "a page carries its meshes to whoever it is shared with, so lagcons embeds it only "
        "when allowed (--allow-outside-meshes, allow_outside_meshes=True)",
        value=path,
        valid=f"a mesh under {where}, or allow_outside_meshes=True",
    )


def mesh_files(robots: Any, *, allow_outside: bool = False) -> list[dict[str, Any]]:
    """The mesh files a page of ``robots`` embeds, once each: ``{"path", "robots",
    "outside"}``; a mesh outside its robot's folders (:func:`mesh_roots`) raises
    :class:`~lagcons.errors.InvalidArgumentError` naming it unless ``allow_outside``."""
    found: dict[str, dict[str, Any]] = {}
    for robot in robots:
        gmodel = geometry_model(robot)
        roots = mesh_roots(robot)
        for g in gmodel.geometryObjects if gmodel is not None else ():
            path = str(getattr(g, "meshPath", "") or "")
            if not path or not os.path.isfile(path):
                continue
            outside = not _inside(path, roots)
            if outside and not allow_outside:
                raise _outside_error(str(robot.name), path, roots)
            entry = found.setdefault(
                os.path.realpath(path),
                {"path": os.path.realpath(path), "robots": [], "outside": outside},
            )
            if robot.name not in entry["robots"]:
                entry["robots"].append(str(robot.name))
    return list(found.values())


class _MeshCache:
    """Loads mesh files once per export: same file -> same geometry, sent once. A file
    outside the folders given (``roots``) is refused unless ``allow_outside``;
    :attr:`files` lists what was loaded (real path -> whether it is outside)."""

    def __init__(self, *, allow_outside: bool = False) -> None:
        self._cache: dict[tuple[str, bool], list[_Mesh]] = {}
        self.allow_outside = allow_outside
        self.files: dict[str, bool] = {}

    def load(
        self, path: str, per_colour: bool, roots: tuple[str, ...] | None = None, owner: str = ""
    ) -> list[_Mesh]:
        """The pieces of one mesh file: one piece, or one per material colour."""
        real = os.path.realpath(path)
        outside = roots is not None and not _inside(path, roots)
        if outside and not self.allow_outside:
            raise _outside_error(owner, path, roots or ())
        key = (real, per_colour)
        if key not in self._cache:
            self._cache[key] = self._load(path, per_colour)
        self.files[real] = self.files.get(real, False) or outside
        return self._cache[key]

    def embedded(self) -> list[dict[str, Any]]:
        """The mesh files loaded: ``{"path", "outside"}`` each, for the page's manifest."""
        return [{"path": p, "outside": out} for p, out in self.files.items()]

    @staticmethod
    def _load(path: str, per_colour: bool) -> list[_Mesh]:
        import trimesh

        try:
            loaded = trimesh.load(path, force=None)
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise InvalidArgumentError(
                f"cannot load mesh {path!r}: {exc}", value=path, valid="a readable mesh file"
            ) from exc
        pieces = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
        meshes = [m for m in pieces if isinstance(m, trimesh.Trimesh) and len(m.faces)]
        groups: dict[int | None, list[trimesh.Trimesh]] = {}
        for m in meshes:
            colour = _trimesh_colour(m) if per_colour else None
            groups.setdefault(colour, []).append(m)
        out = []
        for colour, parts in groups.items():
            merged = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
            out.append(_Mesh(*_indexed_geometry(cast("trimesh.Trimesh", merged)), colour))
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
