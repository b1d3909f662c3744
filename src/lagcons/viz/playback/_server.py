"""The live viewer's MeshCat server: HTTP and ZeroMQ on 127.0.0.1, dies with its parent.

Run as ``python -m lagcons.viz.playback._server PARENT_PID``, or (as
:class:`~lagcons.viz.playback.live.LiveViewer` does) by passing this file's
source to ``python -c`` so the child imports only meshcat and the standard
library, not lagcons. It prints ``zmq_url=...`` and ``web_url=...`` on stdout,
then serves until killed; a thread exits the process within 0.25 s of the
parent's death (even a SIGKILL), so no listener outlives its owner.

What it serves, beside MeshCat's own (ZeroMQ commands, the stock viewer under
``/static/``, the websocket at ``/``):

* ``GET /`` (``web_url``) without a websocket upgrade: lagcons's live page,
  the HTML the parent sent with the ZeroMQ command ``lagcons_page`` (frames
  ``[b"lagcons_page", b"", html]``; an empty html clears it). Until a page is
  there, a placeholder that reloads itself every half second.
* on the websocket of a lagcons page (it connects to ``/?lagcons=1``), after
  MeshCat's replay of the scene, one text message ``{"type": "lagcons_scene_end"}``
  (the page then knows the scene is complete); when a page arrives,
  ``{"type": "lagcons_reload"}`` to every open lagcons page (it reloads: the new
  scene comes with its own page). MeshCat's stock viewer (``/static/``, on ``/``
  without the argument) gets MeshCat's binary messages only.
"""

import json
import os
import sys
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


def watch_parent(parent: int) -> None:
    """Exit the process as soon as ``parent`` is no longer its parent."""
    while os.getppid() == parent:
        time.sleep(0.25)
    os._exit(0)


def is_lagcons_page(websocket: Any) -> bool:
    """Whether a websocket is that of a lagcons page (``/?lagcons=1``), not the stock viewer."""
    return "lagcons" in websocket.request.query_arguments


class PageOrSocket(z.WebSocketHandler):
    """``/``: the websocket for a websocket upgrade, else the live page (or the placeholder)."""

    async def get(self, *args: Any, **kwargs: Any) -> None:
        if self.request.headers.get("Upgrade", "").lower() == "websocket":
            await super().get(*args, **kwargs)
            return
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.finish(self.bridge.page or PLACEHOLDER)


class LoopbackBridge(z.ZMQWebSocketBridge):
    """meshcat's bridge bound to 127.0.0.1 (upstream binds every interface), serving the page."""

    page = b""

    def make_app(self) -> Any:
        app = z.tornado.web.Application(
            [
                (
                    r"/static/(.*)",
                    z.StaticFileHandlerNoCache,
                    {"path": z.VIEWER_ROOT, "default_filename": z.VIEWER_HTML},
                ),
                (r"/", PageOrSocket, {"bridge": self}),
            ]
        )
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address="127.0.0.1", **kw)
        return app

    def handle_zmq(self, frames: list[bytes]) -> None:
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
    """``argv = [PARENT_PID]``: start the watchdog, print the URLs, serve."""
    threading.Thread(target=watch_parent, args=(int(argv[0]),), daemon=True).start()
    bridge = LoopbackBridge(host="127.0.0.1")
    bridge.web_url = bridge.web_url.removesuffix("static/")  # the lagcons page, at /
    print("zmq_url=" + bridge.zmq_url, flush=True)
    print("web_url=" + bridge.web_url, flush=True)
    bridge.run()


if __name__ == "__main__":
    main(sys.argv[1:])
