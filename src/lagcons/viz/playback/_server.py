"""The live viewer's MeshCat server: HTTP and ZeroMQ on 127.0.0.1, dies with its parent.

Run as ``python -m lagcons.viz.playback._server PARENT_PID``, or (as
:class:`~lagcons.viz.playback.live.LiveViewer` does) by passing this file's
source to ``python -c`` so the child imports only meshcat, not lagcons. It
prints ``zmq_url=...`` and ``web_url=...`` on stdout, then serves until killed;
a thread exits the process within 0.25 s of the parent's death (even a SIGKILL),
so no listener outlives its owner.
"""

import os
import sys
import threading
import time
from typing import Any

import meshcat.servers.zmqserver as z


def watch_parent(parent: int) -> None:
    """Exit the process as soon as ``parent`` is no longer its parent."""
    while os.getppid() == parent:
        time.sleep(0.25)
    os._exit(0)


class LoopbackBridge(z.ZMQWebSocketBridge):
    """meshcat's bridge with its HTTP side bound to 127.0.0.1 (upstream binds every interface)."""

    def make_app(self) -> Any:
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address="127.0.0.1", **kw)
        return app


def main(argv: list[str]) -> None:
    """``argv = [PARENT_PID]``: start the watchdog, print the URLs, serve."""
    threading.Thread(target=watch_parent, args=(int(argv[0]),), daemon=True).start()
    bridge = LoopbackBridge(host="127.0.0.1")
    print("zmq_url=" + bridge.zmq_url, flush=True)
    print("web_url=" + bridge.web_url, flush=True)
    bridge.run()


if __name__ == "__main__":
    main(sys.argv[1:])
