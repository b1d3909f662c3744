"""The Dask side of a study: :class:`_Cluster` (the client, and the local cluster lagcons
starts when no scheduler is given), :func:`check_scheduler_address`, silencing
distributed's loggers, and :data:`WORKER_WAIT` (how long a study waits for a worker).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ClusterError

__all__ = ["WORKER_WAIT", "check_scheduler_address", "silence_distributed"]

#: How long a study waits for a worker to connect to its scheduler [s] before it stops
#: (a scheduler whose workers died or were never started).
WORKER_WAIT = 60.0

_ADDRESS = re.compile(
    r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
    r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(?P<port>[0-9]+)$"
)


def check_scheduler_address(address: str) -> str:
    """``address`` as Dask wants it (``tcp://HOST:PORT``; a bare ``HOST:PORT`` is tcp), or
    a :class:`~lagcons.errors.ClusterError` naming it: checked before connecting."""
    valid = "tcp://HOST:PORT (or tls://HOST:PORT), e.g. tcp://127.0.0.1:8786"
    m = _ADDRESS.match(address) if isinstance(address, str) and address.isascii() else None
    scheme = (m.group("scheme") or "tcp").lower() if m else None
    problem = (
        "is not HOST:PORT with an ASCII host name or address"
        if m is None
        else f"uses {scheme}://, not a Dask scheduler's tcp:// or tls://"
        if scheme not in ("tcp", "tls")
        else f"has port {m.group('port')}, not 1..65535"
        if not 1 <= int(m.group("port")) <= 65535
        else None
    )
    if problem is not None:
        raise ClusterError(
            f"--scheduler {address!r} {problem}; give {valid}", value=address, valid=valid
        )
    assert m is not None
    return f"{scheme}://{m.group('host')}:{int(m.group('port'))}"


def silence_distributed() -> dict[str, int]:
    """Silence the loggers of distributed (each has its own level: distributed.client,
    ...), tornado and asyncio; return their levels before, for :func:`_quiet_distributed`.
    ``lagcons sweep`` silences them for good: a client that lost its scheduler logs its
    reconnect errors for seconds after; the command says what went wrong, in one line."""
    import distributed  # noqa: F401 - its loggers exist once it is imported

    names = ["distributed", "tornado", "asyncio"]
    names += [n for n in logging.root.manager.loggerDict if n.split(".")[0] in names]
    levels = {n: logging.getLogger(n).level for n in names}
    for name in names:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    return levels


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """distributed's loggers silent for the block (:func:`silence_distributed`)."""
    levels = silence_distributed()
    try:
        yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


class _Cluster:
    """The Dask client of a study, and the local cluster lagcons started (if any).

    A local cluster binds every listener (scheduler, workers) to 127.0.0.1, has no
    dashboard unless asked (then on 127.0.0.1 too), and keeps its scratch space in a
    private folder of lagcons's own (:func:`lagcons._io.private_folder`), removed when
    the study ends however it ends (a killed study's, by the next one). Starting and
    stopping run with stop signals deferred: a Ctrl-C then cannot leave half a cluster.
    """

    def __init__(self, scheduler: str | None, workers: int | None, dashboard: bool) -> None:
        from .._io import signals_deferred

        self.address = scheduler
        self._dashboard = dashboard
        self._no_workers_since: float | None = None
        self.cluster: Any = None
        self.client: Any = None
        self.scratch: Path | None = None
        try:
            with signals_deferred():  # a signal now is raised once the cluster is whole
                self._start(scheduler, workers, dashboard)
        except BaseException:  # that signal too: close what was started
            self.close()
            raise

    def _start(self, scheduler: str | None, workers: int | None, dashboard: bool) -> None:
        from .. import _phase
        from .._io import private_folder

        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - a dependency
            raise ClusterError(
                f"dask.distributed is not installed ({exc})",
                value=None,
                valid="pip install 'dask[distributed]'",
            ) from exc
        if scheduler is not None:
            try:
                self.client = Client(scheduler, timeout=10, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ClusterError(
                    f"no Dask scheduler answers at {scheduler!r} "
                    f"({' '.join(str(exc).split())}); start one with 'dask scheduler' and "
                    "'dask worker ADDRESS', or leave --scheduler out for a local cluster",
                    value=scheduler,
                    valid="the address of a running scheduler, tcp://HOST:PORT",
                ) from exc
            return
        self.scratch = private_folder("lagcons-dask")
        _phase.enter("sweep.start")
        # without the dashboard the scheduler still serves /health over HTTP: on a free
        # loopback port, not 8787 (no clash with another cluster)
        no_dashboard = None if dashboard else {"dashboard_address": "127.0.0.1:0"}
        with dask.config.set({"temporary-directory": str(self.scratch)}):
            self.cluster = LocalCluster(
                n_workers=workers if workers is not None else (os.cpu_count() or 1),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address="127.0.0.1:0" if dashboard else None,
                scheduler_kwargs=no_dashboard,
                local_directory=str(self.scratch),
                preload=["lagcons.study._worker"],  # workers ignore SIGINT
                silence_logs=logging.CRITICAL,  # the progress line stays readable
            )
            self.client = Client(self.cluster, set_as_default=False)

    def dashboard(self) -> str | None:
        """The dashboard's address, when there is one (asked for, and served)."""
        if not self._dashboard:
            return None
        try:
            served = "dashboard" in self.client.scheduler_info().get("services", {})
        except Exception:
            return None
        return str(self.client.dashboard_link) if served else None

    def lost(self) -> str | None:
        """Why the study cannot go on (the scheduler gone, no worker for WORKER_WAIT), or None."""
        if self.client.status not in ("running", "connecting"):
            return f"the Dask scheduler at {self.client.scheduler.address} stopped answering"
        if self.client.status == "connecting":
            return None  # the client tries to reconnect; its status says when it gives up
        try:
            n = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        except Exception:  # the scheduler is going away
            return None
        now = time.monotonic()
        since = self._no_workers_since
        if n:
            self._no_workers_since = None
        elif since is None:
            self._no_workers_since = now
        elif now - since > WORKER_WAIT:
            return (
                f"no Dask worker has been connected to {self.client.scheduler.address} for "
                f"{WORKER_WAIT:g} s"
            )
        return None

    def close(self) -> None:
        """Close the client and the local cluster, remove the scratch folder (deferred)."""
        from .._io import remove_private_folder, signals_deferred

        with signals_deferred():
            if self.client is not None:
                with contextlib.suppress(Exception):
                    self.client.close(timeout=5)
            if self.cluster is not None:
                with contextlib.suppress(Exception):
                    self.cluster.close(timeout=10)
            if self.scratch is not None:
                remove_private_folder(self.scratch)
