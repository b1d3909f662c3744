"""The live viewer's MeshCat server: loopback only, keyed, dies with its parent.

Run as ``python -m lagcons.viz.playback._server PARENT_PID``, or (as
:class:`~lagcons.viz.playback.live.LiveViewer` does) by passing this file's
source to ``python -c`` so the child imports only meshcat and the standard
library, not lagcons. It reads the session key (one line) on stdin, prints
``zmq_url=...`` and ``web_url=...`` on stdout, then serves until killed; a
thread exits the process within 0.25 s of the parent's death (even a SIGKILL),
so no listener outlives its owner.

The doors:

* **ZeroMQ**, the channel from the parent: a Unix socket in a private folder
  (mode 0700: no other user can reach it), and every message must start with the
  session key (a frame of its own); a message without it is answered
  ``error: ...`` and ignored.
* **HTTP and the websocket** listen on 127.0.0.1 only and answer a request only
  when its ``Host`` is ``127.0.0.1:PORT`` or ``localhost:PORT`` (no DNS
  rebinding) and it carries the key: ``?key=KEY`` (the printed ``web_url``
  has it; the answer then sets it as a cookie, ``HttpOnly; SameSite=Strict``, for
  the page's own requests) or that cookie. A websocket is accepted only from the
  page's own origin (``Origin: http://127.0.0.1:PORT`` or ``localhost``) or
  from no browser at all (no ``Origin``). Anything else gets 403.

What it serves, beside MeshCat's own (ZeroMQ commands, the stock viewer under
``/static/``, the websocket at ``/``):

* ``GET /`` (``web_url``) without a websocket upgrade: lagcons's live page,
  the HTML the parent sent with the ZeroMQ command ``lagcons_page`` (frames
  ``[KEY, b"lagcons_page", b"", html]``; an empty html clears it). Until a page is
  there, a placeholder that reloads itself every half second.
* on the websocket of a lagcons page (it connects to ``/?lagcons=1``), after
  MeshCat's replay of the scene, one text message ``{"type": "lagcons_scene_end"}``
  (the page then knows the scene is complete); when a page arrives,
  ``{"type": "lagcons_reload"}`` to every open lagcons page (it reloads: the new
  scene comes with its own page). MeshCat's stock viewer (``/static/``, on ``/``
  without the argument) gets MeshCat's binary messages only.
"""

import atexit
import hmac
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from typing import Any

import meshcat.servers.zmqserver as z

PLACEHOLDER = b"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>lagcons: waiting for the scene</title></head>
<body style="font: 16px sans-serif; margin: 2em">lagcons: the scene is being sent to the
viewer; this page reloads when it is ready.
<script>setTimeout(() => location.reload(), 500);</script></body></html>
"""


#: the session key (set by main from stdin); every door checks it
KEY = ""
#: the private folder holding the ZeroMQ socket (removed at exit)
PRIVATE = ""


def remove_private() -> None:
    """Remove the private folder of the ZeroMQ socket."""
    if PRIVATE:
        shutil.rmtree(PRIVATE, ignore_errors=True)


def watch_parent(parent: int) -> None:
    """Exit the process as soon as ``parent`` is no longer its parent."""
    while os.getppid() == parent:
        time.sleep(0.25)
    remove_private()
    os._exit(0)


def is_lagcons_page(websocket: Any) -> bool:
    """Whether a websocket is that of a lagcons page (``/?lagcons=1``), not the stock viewer."""
    return "lagcons" in websocket.request.query_arguments


def same_key(given: Any) -> bool:
    """Whether ``given`` (text or bytes) is the session key."""
    if isinstance(given, str):
        given = given.encode("utf-8", "replace")
    return isinstance(given, bytes) and bool(KEY) and hmac.compare_digest(given, KEY.encode())


class Doors:
    """The checks of every HTTP request: the Host, then the key (query or cookie)."""

    def allowed(self: Any) -> bool:
        """True for a request from this viewer's own page; else answers 403 and says why."""
        port = self.application.settings["lagcons_port"]
        hosts = (f"127.0.0.1:{port}", f"localhost:{port}")
        if self.request.headers.get("Host", "").lower() not in hosts:
            self.set_status(403)
            self.finish("lagcons viewer: wrong Host (open http://127.0.0.1:PORT/ as printed)")
            return False
        cookie = f"lagcons_key_{port}"
        query = self.get_query_argument("key", None)
        if same_key(query):
            self.set_cookie(cookie, KEY, httponly=True, samesite="Strict", path="/")
            return True
        if same_key(self.get_cookie(cookie)):
            return True
        self.set_status(403)
        self.finish("lagcons viewer: open the address 'lagcons play' printed (it carries a key)")
        return False


class Static(Doors, z.StaticFileHandlerNoCache):
    """MeshCat's viewer files, behind the doors."""

    def prepare(self) -> None:
        self.allowed()


class PageOrSocket(Doors, z.WebSocketHandler):
    """``/``: the websocket for a websocket upgrade, else the live page (or the placeholder)."""

    async def get(self, *args: Any, **kwargs: Any) -> None:
        if not self.allowed():
            return
        if self.request.headers.get("Upgrade", "").lower() == "websocket":
            await super().get(*args, **kwargs)
            return
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.finish(self.bridge.page or PLACEHOLDER)

    def check_origin(self, origin: str) -> bool:
        port = self.application.settings["lagcons_port"]
        return origin.lower() in (f"http://127.0.0.1:{port}", f"http://localhost:{port}")


class LoopbackBridge(z.ZMQWebSocketBridge):
    """meshcat's bridge bound to 127.0.0.1 (upstream binds every interface), behind the
    doors, serving the page."""

    page = b""

    def make_app(self) -> Any:
        app = z.tornado.web.Application(
            [
                (
                    r"/static/(.*)",
                    Static,
                    {"path": z.VIEWER_ROOT, "default_filename": z.VIEWER_HTML},
                ),
                (r"/", PageOrSocket, {"bridge": self}),
            ]
        )
        listen = app.listen

        def listen_loopback(port: int, **kw: Any) -> Any:
            app.settings["lagcons_port"] = port
            return listen(port, address="127.0.0.1", **kw)

        app.listen = listen_loopback
        return app

    def handle_zmq(self, frames: list[bytes]) -> None:
        if not frames or not same_key(frames[0]):
            self.zmq_socket.send(b"error: refused: the first frame is not the session key")
            return
        frames = frames[1:]
        if frames and frames[0] == b"lagcons_page":
            self.page = frames[2] if len(frames) == 3 else b""
            for websocket in self.websocket_pool:
                if is_lagcons_page(websocket):
                    websocket.write_message(json.dumps({"type": "lagcons_reload"}))
            self.zmq_socket.send(b"ok")
            return
        super().handle_zmq(frames)

    def send_scene(self, websocket: Any) -> None:
        super().send_scene(websocket)
        if is_lagcons_page(websocket):
            websocket.write_message(json.dumps({"type": "lagcons_scene_end"}))


def main(argv: list[str]) -> None:
    """``argv = [PARENT_PID]``, the key on stdin: start the watchdog, print the URLs, serve."""
    global KEY, PRIVATE
    KEY = sys.stdin.readline().strip()
    if len(KEY) < 16:
        sys.exit("no session key on stdin")
    PRIVATE = tempfile.mkdtemp(prefix="lagcons-viewer-")  # mode 0700
    atexit.register(remove_private)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # atexit runs
    threading.Thread(target=watch_parent, args=(int(argv[0]),), daemon=True).start()
    bridge = LoopbackBridge(zmq_url=f"ipc://{PRIVATE}/zmq", host="127.0.0.1")
    # the lagcons page, at /, with the key
    bridge.web_url = bridge.web_url.removesuffix("static/") + f"?key={KEY}"
    print("zmq_url=" + bridge.zmq_url, flush=True)
    print("web_url=" + bridge.web_url, flush=True)
    bridge.run()


if __name__ == "__main__":
    main(sys.argv[1:])
