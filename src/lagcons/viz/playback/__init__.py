"""MeshCat 3D playback of a fleet trajectory: an offline HTML page and a live viewer.

This is the only lagcons package that uses meshcat (and trimesh, for meshes);
both are imported inside the functions, so ``import lagcons`` stays light.
It only reads a finished :class:`~lagcons.sim.trajectory.Trajectory` and the
robots that made it (record, then replay).

Modules, in the order the data flows:

* :mod:`.meshes`: mesh files loaded once, merged per colour, int16-encoded;
* :mod:`.parts`: a robot's visual parts (its URDF geometry, or links and joints
  drawn when it has none); :mod:`.commands`: MeshCat's commands as dicts;
* :mod:`.scene`: the scene as MeshCat commands (robots' parts and poses, the
  camera) and :func:`frame_samples`, with :mod:`.edges` (the arrows and their
  visibility per frame) and :mod:`.objective` (a leader, trails, targets); its
  docstring gives the scene's layout, colours and timing;
* :mod:`.page`: :func:`export_html`, the offline page (JavaScript in ``page.js``);
  its docstring gives the page's ``#t=`` fragment and the state it reports;
* :mod:`.live`: :class:`LiveViewer` (a loopback MeshCat server, code in
  :mod:`._server`) and :func:`play`.

Base placements default to :func:`lagcons.models.placement.default_base_placements`.
"""

from __future__ import annotations

from ...models.placement import default_base_placements
from .commands import _visible_track as _visible_track

# the underscored names are module-private ones the tests reach as ``playback._name``
# (``X as X`` marks them re-exported)
from .live import LiveViewer, play
from .meshes import _indexed_geometry as _indexed_geometry
from .meshes import _MeshCache as _MeshCache
from .page import InlinePage, export_html, inline
from .page import _encode_payload as _encode_payload
from .parts import _geometry_parts as _geometry_parts
from .scene import _build_scene as _build_scene
from .scene import frame_samples, frame_times

__all__ = [
    "export_html",
    "inline",
    "InlinePage",
    "play",
    "LiveViewer",
    "default_base_placements",
    "frame_samples",
    "frame_times",
]
