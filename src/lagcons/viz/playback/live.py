"""The live playback: a MeshCat server on 127.0.0.1 (:class:`LiveViewer`) and :func:`play`.

The server runs the code of :mod:`lagcons.viz.playback._server` in a child
Python process of its own process group; that code imports only meshcat (not
lagcons), serves HTTP on loopback only, takes commands over a Unix socket in a
private folder, and exits when its parent dies. Every door is keyed: a random
session key, handed to the child on its stdin, must open each ZeroMQ message
and each HTTP request (``web_url`` carries it; the page then holds it as a
cookie); requests with a foreign ``Host``, and websockets from a foreign
``Origin``, are refused.
Its ``web_url`` serves the same page as :func:`~lagcons.viz.playback.export_html`
(labels, legend, overlay, control bar, fitted camera, the ``#t=`` state), with
the scene sent over MeshCat's websocket instead of embedded.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time as _time
import weakref
from collections.abc import Sequence
from importlib import resources
from typing import TYPE_CHECKING

import numpy.typing as npt

from ...errors import PlaybackError
from .page import _delays_text, _page, _page_options, _title
from .scene import Colours, _build_scene

if TYPE_CHECKING:
    from ...models.robot import Robot
    from ...sim.trajectory import Trajectory

__all__ = ["LiveViewer", "play"]


def _server_code() -> str:
    """The source of :mod:`._server`, run with ``python -c`` (the child imports no lagcons)."""
    return resources.files(__package__).joinpath("_server.py").read_text(encoding="utf-8")


class LiveViewer:
    """A MeshCat server on 127.0.0.1 (HTTP and ZeroMQ), in its own process group.

    Use as a context manager, or call :meth:`close`; the server is also
    terminated when the object is garbage-collected or the interpreter exits,
    and it exits by itself within a second when the process that started it
    dies (it watches its parent), so no listener outlives its owner.

    Attributes: ``web_url`` (open it in a browser; it carries the session key, so
    share it only with whoever may watch), ``zmq_url``, ``pid``.
    """

    def __init__(self, *, startup_timeout: float = 20.0) -> None:
        import secrets

        import zmq

        self._key = secrets.token_urlsafe(32).encode()
        env = dict(os.environ)
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _server_code(), str(os.getpid())],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.PIPE,
            env=env,
            start_new_session=True,
        )
        self.pid: int = self._proc.pid
        self._private: list[str] = []  # the server's private folder, once known
        self._finalizer = weakref.finalize(self, _terminate, self._proc, self._private)
        assert self._proc.stdin is not None
        try:  # the key goes on stdin: not in the command line other users can read
            self._proc.stdin.write(self._key + b"\n")
            self._proc.stdin.close()
        except OSError:  # the child is gone: said below
            pass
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
        if self.zmq_url.startswith("ipc://"):
            self._private.append(os.path.dirname(self.zmq_url.removeprefix("ipc://")))
        self._socket: zmq.Socket[bytes] | None = zmq.Context.instance().socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(self.zmq_url)

    def send(self, command: dict) -> None:
        """Send one lowered MeshCat command (a dict with ``type`` and ``path``)."""
        import umsgpack

        self._request([command["type"].encode(), command["path"].encode(), umsgpack.packb(command)])

    def send_page(self, html: str) -> None:
        """Serve ``html`` at :attr:`web_url` ("": the placeholder); open browsers reload."""
        self._request([b"lagcons_page", b"", html.encode("utf-8")])

    def _request(self, frames: list[bytes]) -> None:
        sock = self._socket
        if sock is None:
            raise PlaybackError(
                "the viewer is closed", value="closed", valid="a LiveViewer before close()"
            )
        sock.send_multipart([self._key, *frames])
        answer = sock.recv()
        if answer != b"ok":
            raise PlaybackError(
                f"the viewer refused {frames[0].decode()!r}: {answer.decode('utf-8', 'replace')}",
                value=frames[0].decode(),
                valid="a MeshCat command",
            )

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


def _terminate(proc: subprocess.Popen, private: list[str]) -> None:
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
    for folder in private:  # the server removes it; not when it had to be killed
        shutil.rmtree(folder, ignore_errors=True)


def play(
    trajectory: Trajectory,
    robots: Sequence[Robot],
    *,
    fps: float = 50.0,
    base_placements: npt.ArrayLike | None = None,
    edge_anchor: str = "base",
    colors: Colours = None,
    edge_height: float | None = None,
    title: str | None = None,
    loop: bool = False,
    autoplay: bool = True,
    view: str = "iso",
    orthographic: bool = False,
    open_browser: bool = False,
    viewer: LiveViewer | None = None,
    allow_outside_meshes: bool = False,
) -> LiveViewer:
    """Show the same scene and page as :func:`export_html` in a live MeshCat viewer.

    Starts a :class:`LiveViewer` listening on 127.0.0.1 only (unless ``viewer``
    is given, then reuses it: its previous scene is replaced) and sends the
    scene, then the page, served at the viewer's ``web_url``: the labels,
    legend, overlay (time, graph G_k, delays), control bar and fitted camera of
    the offline page, and its ``#t=`` state (:mod:`lagcons.viz.browser` reads
    it). A browser opened before the page is ready sees a placeholder that
    reloads itself; open browsers reload when a new scene's page arrives. The
    animation starts when a browser connects (the server replays the scene to
    each new browser). Arguments as for :func:`export_html` (``allow_outside_meshes``
    too). Returns the viewer:
    ``close()`` it (or use it as a context manager) to stop the server.
    """
    options = _page_options(loop, autoplay, view, orthographic)
    page_title = _title(title, robots)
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
    page = _page(scene, page_title, options=options, delays=_delays_text(trajectory), live=True)
    live = viewer if viewer is not None else LiveViewer()
    try:
        live.send_page("")  # a reused viewer: its browsers wait for the new scene
        live.send({"type": "delete", "path": "/lagcons"})
        for cmd in scene.commands:
            live.send(cmd)
        live.send_page(page)
    except BaseException:
        if viewer is None:
            live.close()
        raise
    if open_browser:
        live.open()
    return live
