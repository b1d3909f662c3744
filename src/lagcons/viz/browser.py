"""Headless Chromium for playback pages: screenshots and the page state at a fixed time.

Pages written by :func:`lagcons.viz.playback.export_html`, and the live
viewer's page (:func:`lagcons.viz.playback.play`, at its ``web_url``), honour
the URL fragment ``#t=<seconds>&w=<px>&h=<px>`` (and ``&view=``, ``&ortho=``):
they seek to that time, pause, draw at w x h pixels and write their state
(robots drawn, edges visible, robots' screen boxes) as JSON into
``<pre id="lagcons-state">``. :func:`page_state` reads it back from Chromium's
``--dump-dom``; :func:`render_screenshot` saves a PNG of the same view. A page
is a file path or an ``http://`` URL.

The browser is the first of ``$LAGCONS_CHROMIUM``, ``chromium``,
``chromium-browser``, ``google-chrome`` found on PATH. WebGL runs on
SwiftShader (ANGLE); ``--virtual-time-budget`` lets the page finish loading.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from ..errors import InvalidArgumentError, PlaybackError
from .playback.page import _VIEWS

__all__ = ["find_chromium", "render_screenshot", "page_state"]

_CANDIDATES = ("chromium", "chromium-browser", "google-chrome")
_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--hide-scrollbars",
)


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None when there is none."""
    env = os.environ.get("LAGCONS_CHROMIUM")
    if env:
        return env if os.access(env, os.X_OK) else None
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _url(
    html_path: str | os.PathLike[str],
    time: float | None,
    size: tuple[int, int],
    hide: str = "",
    view: str | None = None,
    orthographic: bool | None = None,
) -> str:
    if isinstance(html_path, str) and re.match(r"https?://", html_path):
        base = html_path.split("#", 1)[0]
    else:
        page = Path(html_path).absolute()
        if not page.is_file():
            raise InvalidArgumentError(
                f"page {str(page)!r} does not exist",
                value=str(page),
                valid="an existing HTML file or an http:// URL",
            )
        base = page.as_uri()
    w, h = _check_size(size)
    frag = f"w={w}&h={h}" + (f"&hide={hide}" if hide else "")
    if view is not None:
        if view not in _VIEWS:
            raise InvalidArgumentError(f"view = {view!r}", value=view, valid=_VIEWS)
        frag += f"&view={view}"
    if orthographic is not None:
        if not isinstance(orthographic, bool):
            raise InvalidArgumentError(
                f"orthographic = {orthographic!r}", value=orthographic, valid="True, False or None"
            )
        frag += f"&ortho={int(orthographic)}"
    if time is not None:
        if not (isinstance(time, (int, float)) and time >= 0):
            raise InvalidArgumentError(
                f"time = {time!r}", value=time, valid="time >= 0 [s] or None"
            )
        frag = f"t={float(time)!r}&" + frag
    return base + "#" + frag


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise InvalidArgumentError(
            f"size = {size!r}", value=size, valid="(width, height) in pixels"
        ) from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InvalidArgumentError(f"size = {size!r}", value=size, valid="16..8192 pixels each")
    return w, h


def _run(args: list[str], size: tuple[int, int], budget_ms: int, timeout: float) -> str:
    exe = find_chromium()
    if exe is None:
        raise PlaybackError(
            "no Chromium found",
            value=None,
            valid=f"$LAGCONS_CHROMIUM or one of {_CANDIDATES} on PATH",
        )
    w, h = _check_size(size)
    with tempfile.TemporaryDirectory(prefix="lagcons-chromium-") as profile:
        cmd = [
            exe,
            *_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={w},{h}",
            f"--virtual-time-budget={int(budget_ms)}",
            *args,
        ]
        try:
            out = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
            )
        except subprocess.TimeoutExpired:
            raise PlaybackError(
                f"Chromium did not finish in {timeout} s", value=timeout, valid="a faster page"
            ) from None
    if out.returncode != 0:
        raise PlaybackError(
            f"Chromium exited with {out.returncode}: {out.stderr[-500:]}",
            value=out.returncode,
            valid=0,
        )
    return out.stdout


def render_screenshot(
    html_path: str | os.PathLike[str],
    png_path: str | os.PathLike[str],
    *,
    time: float | None = None,
    size: tuple[int, int] = (1200, 800),
    hide: str = "",
    view: str | None = None,
    orthographic: bool | None = None,
    budget_ms: int = 15000,
    timeout: float = 120.0,
) -> Path:
    """Save a PNG of a playback page at page time ``time`` [s] (None: wherever playing got).

    ``html_path`` is the page's file or URL; ``size`` is (width, height) in
    pixels; ``hide`` is "", "robots", "edges" or "robots,edges" (groups not
    drawn); ``view`` and ``orthographic`` (None: the page's own) pick the
    camera. Returns the PNG's absolute path.
    """
    if hide and not set(hide.split(",")) <= {"robots", "edges"}:
        raise InvalidArgumentError(
            f"hide = {hide!r}", value=hide, valid="'', 'robots', 'edges' or 'robots,edges'"
        )
    url = _url(html_path, time, size, hide, view, orthographic)
    png = Path(png_path).absolute()
    _run([f"--screenshot={png}", url], size, budget_ms, timeout)
    if not png.is_file():
        raise PlaybackError("Chromium wrote no screenshot", value=str(png), valid="a PNG file")
    return png


def page_state(
    html_path: str | os.PathLike[str],
    *,
    time: float,
    size: tuple[int, int] = (1200, 800),
    view: str | None = None,
    orthographic: bool | None = None,
    budget_ms: int = 15000,
    timeout: float = 120.0,
) -> dict[str, Any]:
    """The state a playback page (file or URL) reports at page time ``time`` [s].

    The state's keys are in :mod:`lagcons.viz.playback.page`; ``view`` and
    ``orthographic`` as for :func:`render_screenshot`.
    """
    url = _url(html_path, time, size, view=view, orthographic=orthographic)
    # a live page's scene comes over a websocket, which Chromium's virtual time does not
    # wait for: on a busy machine the budget can run out first; such a page gets two more loads
    for _ in range(3 if url.startswith("http") else 1):
        dom = _run(["--dump-dom", url], size, budget_ms, timeout)
        match = re.search(r'<pre id="lagcons-state"[^>]*>(.*?)</pre>', dom, re.S)
        if match is not None and match.group(1).strip():
            break
    if match is None or not match.group(1).strip():
        raise PlaybackError(
            "the page reported no state (not a lagcons page, or it did not finish loading)",
            value=str(html_path),
            valid="a page written by lagcons.viz.playback.export_html or served by play()",
        )
    state = json.loads(html.unescape(match.group(1)))
    if "error" in state:
        raise PlaybackError(f"the page failed: {state['error']}", value=state, valid="no error")
    return state
