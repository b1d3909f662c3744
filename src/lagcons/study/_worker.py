"""The Dask worker preload of a local cluster lagcons starts: workers ignore SIGINT.

A Ctrl-C on the terminal reaches the whole process group, the cluster's worker
processes too; lagcons (their parent) stops the study and closes the cluster, so
a worker has nothing to do with it but print a traceback. Only SIGINT: SIGTERM and
SIGHUP end a worker silently, and the nanny uses SIGTERM to stop one.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Ignore SIGINT in the worker process (its main thread sets handlers)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
