"""The offline playback page: one self-contained HTML file, no server, no network.

The MeshCat viewer's JavaScript is inlined, the scene's commands are embedded
(length-prefixed msgpack, meshes deduplicated into a table sent first, gzip,
base64) and unpacked in the browser by ``page.js`` (a package file next to
this module).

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
compare them with the topology. :mod:`lagcons.viz.browser` reads it with headless
Chromium.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import os
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy.typing as npt

from ...errors import PlaybackError
from .scene import Colours, _build_scene, _Scene

if TYPE_CHECKING:
    from ...models.robot import Robot
    from ...sim.trajectory import Trajectory

__all__ = ["export_html"]

_MESH_REF = "lagcons-mesh:"


def _count(k: int, word: str) -> str:
    """``"1 robot"``, ``"6 robots"``."""
    return f"{k} {word}" if k == 1 else f"{k} {word}s"


def _viewer_js() -> str:
    """The MeshCat viewer's bundled JavaScript (found without importing meshcat)."""
    import importlib.util

    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise PlaybackError("meshcat is not installed", value=None, valid="pip install meshcat")
    path = Path(list(spec.submodule_search_locations)[0]) / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _page_js() -> str:
    """The page's own JavaScript (package file ``page.js``), placeholders unfilled."""
    return resources.files(__package__).joinpath("page.js").read_text(encoding="utf-8")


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


def _page(scene: _Scene, title: str) -> tuple[str, dict[str, Any]]:
    payload, unique, refs = _encode_payload(scene)
    manifest = {**scene.manifest, "title": title}
    js = _page_js().replace("__REFLEN__", str(len(_MESH_REF))).replace("__REF__", _MESH_REF)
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
<script>
{js}</script>
</body>
</html>
"""
    stats = {"unique_meshes": unique, "mesh_references": refs, "payload_bytes": len(payload)}
    return html, stats


def export_html(
    trajectory: Trajectory,
    robots: Sequence[Robot],
    path: str | os.PathLike[str],
    *,
    fps: float = 50.0,
    base_placements: npt.ArrayLike | None = None,
    edge_anchor: str = "base",
    colors: Colours = None,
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
    from ..._io import atomic_write_text, check_file_target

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
