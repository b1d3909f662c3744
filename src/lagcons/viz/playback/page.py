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
picks a preset view (``auto``: top for a fleet moving in horizontal planes),
``&ortho=1`` (``0``) an orthographic (perspective) camera, ``&controls=1``
shows MeshCat's own axes and control panel (hidden otherwise).

Until the scene is unpacked (offline) or has arrived (live) the page says
"loading the scene" and its bar is inert; if it cannot be decoded the page says
so in red (and the state is ``{"error": ...}``). The frames are the fps grid and
every switch instant (:func:`~lagcons.viz.playback.scene.frame_times`), so the
arrows and the overlay at a switch show the new graph; the overlay's time is the
animation's. Labels that would overlap move up or down (then sideways) by their
height. Arrows between bases are lifted above the fleet's box over the run and
drawn with a dark outline. The state::

    {"time": 3.2, "frame": 160, "graph": 1, "graph_name": "G2",
     "robots": [{"id": "0_arm", "name": "arm", "meshes": 5, "visible_meshes": 5,
                 "screen_box": [x0, y0, x1, y1],           # pixels, origin top left
                 "label": {"text": "0 arm", "box": [x0, y0, x1, y1]}}, ...],
     "edges": [[i, j], ...],                               # edges drawn at that time
     "marks": [{"text": "L leader", "screen": [x, y],      # the leader (issue 21): where
                "label": [x0, y0, x1, y1]}],               #   drawn, and its label
     "overlay": "... t = 3.20 s graph G2 ...", "view": "iso",
     "camera": "PerspectiveCamera",                        # or "OrthographicCamera"
     "source": "embedded",                                 # "websocket": the live page
     "panel": [x0, y0, x1, y1], "panel_open": false,      # MeshCat's control panel
     "panel_shown": false, "axes_shown": false,           # hidden unless asked
     "edge_lift": 0.45, "status": "",                     # arrows lifted by [m]; message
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

__all__ = ["export_html", "inline", "InlinePage"]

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


_VIEWS = ("auto", "iso", "front", "side", "top")
"""Preset views; "auto" is "top" for a fleet moving in horizontal planes, else "iso"."""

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
#lagcons-status { position: absolute; left: 50%; top: 42%; transform: translate(-50%, -50%);
  padding: 10px 16px; background: rgba(255,255,255,0.92); border: 1px solid #888;
  border-radius: 6px; font: 15px sans-serif; color: #222; max-width: 70%; text-align: center; }
#lagcons-status.lagcons-error { color: #a00; border: 2px solid #c00; font-weight: bold; }
body.lagcons-loading #lagcons-bar { opacity: 0.4; pointer-events: none; }
body.lagcons-loading #lagcons-legend { visibility: hidden; }
.lagcons-label { position: absolute; transform: translate(-50%, -100%); padding: 0 4px;
  background: rgba(255,255,255,0.88); border: 2px solid #444; border-radius: 8px;
  font: 11px sans-serif; white-space: nowrap; pointer-events: none; }
"""


def _controls_html(fps: float, legend: Sequence[str] = ()) -> str:
    """The legend (with ``legend``'s lines: the leader, trails, targets) and the control bar
    (play, a full-width time slider, speeds, loop, views)."""
    extra = "".join(f"<br>{line}" for line in legend)
    speeds = "".join(
        f'<option value="{v}"{" selected" if v == 1 else ""}>{v:g}x</option>'
        for v in (0.25, 0.5, 1, 2, 4)
    )
    views = "".join(f'<button data-view="{v}">{v}</button>' for v in _VIEWS if v != "auto")
    return f"""<div id="lagcons-legend">arrow <b>j &rarr; i</b>: robot i receives from robot j,
in j's colour<br>arrows shown: the edges of the active graph (bottom left){extra}</div>
<div id="lagcons-bar"><button id="lagcons-play" title="play / pause">&#9654;</button>
<input id="lagcons-time" type="range" min="0" value="0" step="{1 / fps:g}" title="time [s]">
<span id="lagcons-clock"></span>
<select id="lagcons-speed" title="playback speed">{speeds}</select>
<label title="replay in a loop"><input id="lagcons-loop" type="checkbox">loop</label>
<span id="lagcons-views">{views}</span>
<label title="orthographic projection: no perspective, sizes comparable across the fleet">\
<input id="lagcons-ortho" type="checkbox">ortho</label></div>"""


def _delays_text(trajectory: Any) -> str | None:
    """The overlay's network text (HTML): the delay model and, beyond the paper's setting,
    the sampled links and the held torque; None for an ideal network."""
    from html import escape

    from ...network.record import network_record

    settings = getattr(trajectory, "settings", None) or {}
    record = network_record(settings)
    words = []
    delay = record.delay_text("html")
    if delay is not None:
        words.append("delays " + (delay if not record.varying_delays else escape(delay)))
    words += [escape(w) for w in record.departures() if w != "time-varying delays"]
    return ", ".join(words) or None


def _page_options(
    loop: object, autoplay: object, view: object, orthographic: object, controls: object = False
) -> dict:
    """The page's opening options, checked: loop, autoplay, view, orthographic, controls."""
    if view not in _VIEWS:
        raise InvalidArgumentError(
            f"view = {view!r} is not a preset view", value=view, valid=_VIEWS
        )
    return {
        "loop": _flag(loop, "loop"),
        "autoplay": _flag(autoplay, "autoplay"),
        "view": view,
        "orthographic": _flag(orthographic, "orthographic"),
        "controls": _flag(controls, "controls"),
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
<body class="lagcons-loading">
<div id="lagcons-stage"><div id="meshcat-pane"></div>
<div id="lagcons-overlay"></div>
<div id="lagcons-status" role="status">loading the scene &hellip;</div>
{_controls_html(float(scene.manifest["fps"]), scene.manifest.get("legend", ()))}</div>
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
    view: str = "auto",
    orthographic: bool = False,
    controls: bool = False,
    allow_outside_meshes: bool = False,
) -> Path:
    """Write a self-contained HTML page replaying ``trajectory`` in 3D.

    The page needs no network and no server: the MeshCat viewer's JavaScript is
    inlined, the scene is embedded (gzip, base64) and unpacked in the browser.
    A bar along the bottom has play/pause, a time slider spanning the page,
    preset speeds, a loop switch and preset views (iso, front, side, top; the
    camera is fitted to the fleet's box over the run and to the window, clear
    of the bars; MeshCat's own axes and panel are hidden unless ``controls``).
    Every switch instant is a frame of its own; the arrows fly above the arms,
    outlined; labels of a large fleet move apart instead of overlapping. Each robot carries a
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
        None (one colour per robot, as in the figures: :mod:`lagcons.viz.palette`),
        ``"materials"`` (the robots' own materials) or n colours ('#rrggbb', 0xRRGGBB or
        RGB in [0, 1]).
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
        The first camera view: ``"auto"`` (``"top"`` when every joint turns about
        the vertical, i.e. the fleet moves in horizontal planes, else ``"iso"``),
        ``"iso"``, ``"front"``, ``"side"`` or ``"top"``.
    orthographic:
        Open with an orthographic camera (no perspective: equal robots look the
        same size wherever they stand; a switch on the page too).
    controls:
        Show MeshCat's own axes and control panel (hidden by default; the URL
        fragment ``#controls=1`` shows them too).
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
    options = _page_options(loop, autoplay, view, orthographic, controls)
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


class InlinePage:
    """A playback page shown in a notebook cell (Jupyter calls :meth:`_repr_html_`).

    The page is embedded whole in an ``<iframe srcdoc=...>`` (no server, no file
    access from the notebook's front end); ``height`` in pixels, the width fills
    the cell. Make one with :func:`inline`.
    """

    def __init__(self, html: str, *, height: int = 480) -> None:
        if not isinstance(height, int) or isinstance(height, bool) or not 120 <= height <= 4000:
            raise InvalidArgumentError(
                f"height = {height!r} is not a height in pixels",
                value=height,
                valid="an int from 120 to 4000 [px]",
            )
        self.html = html
        self.height = height

    def _repr_html_(self) -> str:
        import html

        doc = html.escape(self.html, quote=True)
        return (
            f'<iframe srcdoc="{doc}" style="width: 100%; height: {self.height}px; border: 0" '
            'sandbox="allow-scripts" title="lagcons playback"></iframe>'
        )


def inline(page: str | os.PathLike[str], *, height: int = 480) -> InlinePage:
    """Show a playback page written by :func:`export_html` in a notebook cell.

    ``page``: the page's path. Returns an :class:`InlinePage`; as the last value
    of a cell (or passed to ``IPython.display.display``) it shows the page, its bar
    and its labels, in an iframe ``height`` pixels high. Raises
    :class:`~lagcons.errors.InvalidArgumentError` for a file that is not a
    lagcons page.
    """
    path = Path(page)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidArgumentError(
            f"cannot read the page {str(path)!r}: {exc}",
            value=str(path),
            valid="an HTML file written by lagcons.export_html",
        ) from None
    if 'id="lagcons-manifest"' not in text:
        raise InvalidArgumentError(
            f"{str(path)!r} is not a lagcons playback page",
            value=str(path),
            valid="an HTML file written by lagcons.export_html",
        )
    return InlinePage(text, height=height)
