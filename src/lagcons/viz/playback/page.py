"""The playback page: the offline file (no server, no network) and the live viewer's page.

One page, two sources of the scene. Offline (:func:`export_html`) the MeshCat
viewer's JavaScript is inlined and the scene's commands are embedded
(length-prefixed msgpack, meshes deduplicated into a table sent first, gzip,
base64). Live (:func:`lagcons.viz.playback.play`) the page is served by the
viewer's server at its ``web_url`` and the scene comes over MeshCat's
websocket. Either way ``page.js`` (a package file next to this module) draws
the same labels, legend, overlay, control bar and fitted camera, from the
page's manifest (robots, colours, each graph's edges, the graph per frame,
the delays, the options).

The page honours a URL fragment ``#t=<seconds>``: it seeks the animation to that
time, pauses it, and writes the page state as JSON into the hidden element
``<pre id="lagcons-state">`` (and sets ``data-lagcons-ready="1"`` on ``<body>``).
Optional ``&w=<px>&h=<px>`` fixes the drawing size, ``&hide=robots,edges`` hides
those groups (for comparing a screenshot with an empty scene), ``&view=top``
picks a preset view, ``&ortho=1`` (``0``) an orthographic (perspective)
camera. The state::

    {"time": 3.2, "frame": 160, "graph": 1, "graph_name": "G2",
     "robots": [{"id": "0_arm", "name": "arm", "meshes": 5, "visible_meshes": 5,
                 "screen_box": [x0, y0, x1, y1],           # pixels, origin top left
                 "label": {"text": "0 arm", "box": [x0, y0, x1, y1]}}, ...],
     "edges": [[i, j], ...],                               # edges drawn at that time
     "overlay": "... t = 3.20 s graph G2 ...", "view": "iso",
     "camera": "PerspectiveCamera",                        # or "OrthographicCamera"
     "source": "embedded",                                 # "websocket": the live page
     "panel": [x0, y0, x1, y1], "panel_open": false,      # MeshCat's control panel
     "fit": {"view": "iso", "camera": "PerspectiveCamera", "size": [w, h],
             "reserved": {"top": px, "bottom": px},
             "distance": m, "calls": 1}}                 # the last camera fit

The arrows' visibility is set by the page from the frame shown, the same
frame as the overlay's (not by the animation's visibility tracks, whose
float32 key times fall just after an exact switch time).

``robots`` and ``edges`` are read back from the three.js scene itself (object
visibility after the seek), not copied from the trajectory, so a test can
compare them with the topology. :mod:`lagcons.viz.browser` reads it with headless
Chromium (a file or the live viewer's URL).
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

from ...errors import InvalidArgumentError, PlaybackError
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


_VIEWS = ("iso", "front", "side", "top")

_CSS = """
body { margin: 0; overflow: hidden; font: 12px sans-serif; }
#lagcons-stage { position: relative; width: 100vw; height: 100vh; overflow: hidden; }
#meshcat-pane { width: 100%; height: 100%; overflow: hidden; }
#lagcons-overlay { position: absolute; left: 8px; bottom: 38px; font: 14px sans-serif;
  height: 19px;
  color: #fff; text-shadow: 0 0 3px #000; pointer-events: none; white-space: nowrap; }
#lagcons-legend { position: absolute; left: 6px; top: 4px; padding: 2px 6px;
  background: rgba(255,255,255,0.85); border-radius: 4px; font-size: 11px; line-height: 1.3;
  pointer-events: none; max-width: calc(100% - 270px); }
#lagcons-bar { position: absolute; left: 0; right: 0; bottom: 0; display: flex; gap: 4px;
  flex-wrap: nowrap; align-items: center; padding: 4px 6px; background: rgba(20,20,30,0.8);
  color: #fff; white-space: nowrap; }
#lagcons-bar button, #lagcons-bar select { font: 12px sans-serif; padding: 1px 4px; }
#lagcons-bar button.on { font-weight: bold; outline: 2px solid #8cf; }
#lagcons-bar label { display: inline-flex; align-items: center; }
#lagcons-bar input[type=checkbox] { margin: 0 2px 0 4px; }
#lagcons-time { flex: 1 1 auto; min-width: 40px; margin: 0 2px; }
#lagcons-clock { font-variant-numeric: tabular-nums; }
.lagcons-label { position: absolute; transform: translate(-50%, -100%); padding: 0 4px;
  background: rgba(255,255,255,0.88); border: 2px solid #444; border-radius: 8px;
  font: 11px sans-serif; white-space: nowrap; pointer-events: none; }
"""


def _controls_html(fps: float) -> str:
    """The legend and the control bar (play, a full-width time slider, speeds, loop, views)."""
    speeds = "".join(
        f'<option value="{v}"{" selected" if v == 1 else ""}>{v:g}x</option>'
        for v in (0.25, 0.5, 1, 2, 4)
    )
    views = "".join(f'<button data-view="{v}">{v}</button>' for v in _VIEWS)
    return f"""<div id="lagcons-legend">arrow <b>j &rarr; i</b>: robot i receives from robot j,
in j's colour<br>arrows shown: the edges of the active graph (bottom left)</div>
<div id="lagcons-bar"><button id="lagcons-play" title="play / pause">&#9654;</button>
<input id="lagcons-time" type="range" min="0" value="0" step="{1 / fps:g}" title="time [s]">
<span id="lagcons-clock"></span>
<select id="lagcons-speed" title="playback speed">{speeds}</select>
<label title="replay in a loop"><input id="lagcons-loop" type="checkbox">loop</label>
<span id="lagcons-views">{views}</span>
<label title="orthographic projection: no perspective, sizes comparable across the fleet">\
<input id="lagcons-ortho" type="checkbox">ortho</label></div>"""


def _delays_text(trajectory: Any) -> str | None:
    """The overlay's delay text (HTML), or None without delays."""
    import numpy as np

    settings = getattr(trajectory, "settings", None) or {}
    delays = settings.get("delays")
    if delays is None:
        return None
    d = np.asarray(delays, dtype=float)
    positive = d[d > 0]
    if positive.size == 0:
        return None
    if np.allclose(positive, positive[0]):
        return f"<i>T<sub>ij</sub></i> = {positive[0]:g} s"
    return f"<i>T<sub>ij</sub></i> from {positive.min():g} to {positive.max():g} s"


def _page_options(loop: object, autoplay: object, view: object, orthographic: object) -> dict:
    """The page's opening options, checked: loop, autoplay, view, orthographic."""
    if view not in _VIEWS:
        raise InvalidArgumentError(
            f"view = {view!r} is not a preset view", value=view, valid=_VIEWS
        )
    return {
        "loop": _flag(loop, "loop"),
        "autoplay": _flag(autoplay, "autoplay"),
        "view": view,
        "orthographic": _flag(orthographic, "orthographic"),
    }


def _page(
    scene: _Scene,
    title: str,
    *,
    options: dict,
    delays: str | None = None,
    live: bool = False,
    fov: float = 35.0,
) -> str:
    """The page's HTML.

    ``options`` from :func:`_page_options`. ``live=False``: the offline page,
    self-contained (viewer inlined, the scene embedded); ``live=True``: the live
    viewer's page (served by its server, see :mod:`._server`): the viewer's
    script from the server's ``/static/``, the scene from MeshCat's websocket.
    """
    manifest = {
        **scene.manifest,
        "title": title,
        "delays": delays,
        **options,
        "fov": fov,
        "source": "websocket" if live else "embedded",
    }
    js = _page_js().replace("__REFLEN__", str(len(_MESH_REF))).replace("__REF__", _MESH_REF)
    esc_title = title.replace("&", "&amp;").replace("<", "&lt;")
    manifest_json = json.dumps(manifest).replace("</", "<\\/")
    if live:
        data = ""
        viewer = '<script src="/static/main.min.js"></script>'
    else:
        payload, _, _ = _encode_payload(scene)
        data = (
            '<script type="application/octet-stream" id="lagcons-data">'
            f"{base64.b64encode(payload).decode()}</script>"
        )
        viewer = f"<script>{_viewer_js()}</script>"
    html = f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{esc_title}</title>
<style>{_CSS}</style></head>
<body>
<div id="lagcons-stage"><div id="meshcat-pane"></div>
<div id="lagcons-overlay"></div>
{_controls_html(float(scene.manifest["fps"]))}</div>
<pre id="lagcons-state" hidden></pre>
<script type="application/json" id="lagcons-manifest">{manifest_json}</script>
{data}
{viewer}
<script>
{js}</script>
</body>
</html>
"""
    return html


def _title(title: str | None, robots: Sequence[object]) -> str:
    """The page's title: ``title``, or "lagcons: <n> robots"."""
    if title is None:
        return f"lagcons: {_count(len(robots), 'robot')}"
    if not isinstance(title, str):
        raise InvalidArgumentError(f"title = {title!r} is not a str", value=title, valid=str)
    return title


def _flag(value: object, name: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidArgumentError(f"{name} = {value!r} is not a bool", value=value, valid=bool)
    return value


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
    loop: bool = False,
    autoplay: bool = True,
    view: str = "iso",
    orthographic: bool = False,
    allow_outside_meshes: bool = False,
) -> Path:
    """Write a self-contained HTML page replaying ``trajectory`` in 3D.

    The page needs no network and no server: the MeshCat viewer's JavaScript is
    inlined, the scene is embedded (gzip, base64) and unpacked in the browser.
    A bar along the bottom has play/pause, a time slider spanning the page,
    preset speeds, a loop switch and preset views (iso, front, side, top; the
    camera is fitted to the fleet's box over the run and to the window, clear
    of the bars; MeshCat's own panel starts collapsed). Each robot carries a
    label "i name"; a legend explains the arrows; the overlay shows the time,
    the active graph G_k (graph index k - 1) and the delays. The page honours
    ``page.html#t=<seconds>`` (see the module docstring).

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
    loop:
        Replay from the start at the end (a switch on the page too).
    autoplay:
        Start playing when the page opens (else paused at the start).
    view:
        The first camera view: ``"iso"``, ``"front"``, ``"side"`` or ``"top"``.
    orthographic:
        Open with an orthographic camera (no perspective: equal robots look the
        same size wherever they stand; a switch on the page too).
    allow_outside_meshes:
        Embed mesh files from outside each robot's URDF folder and package
        directories (refused otherwise, naming the file: the page is shared). The
        page's manifest lists the mesh files embedded (``"meshes"``).

    Returns
    -------
    The absolute path of the page.
    """
    from ..._io import atomic_write_text, check_file_target

    check_file_target(path)  # before the scene is built: a bad path fails fast
    options = _page_options(loop, autoplay, view, orthographic)
    scene = _build_scene(
        trajectory,
        robots,
        fps=fps,
        base_placements=base_placements,
        edge_anchor=edge_anchor,
        colors=colors,
        edge_height=edge_height,
        allow_outside_meshes=allow_outside_meshes,
    )
    html = _page(scene, _title(title, robots), options=options, delays=_delays_text(trajectory))
    return atomic_write_text(path, html)
