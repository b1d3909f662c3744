"""What lagcons's tests use and a user's tests may too: the slow per-robot reference
simulator (:mod:`lagcons.testing.reference`), an oracle for the fast paths."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["closed_loop"]


def closed_loop(
    robots: Sequence[Any],
    controller: Any,
    graphs: Sequence[Any],
    *,
    backend: str = "numpy",
    physics: str = "numpy",
    delays: Any = None,
    external_torque: Any = None,
    initial_history: Any = None,
    threads: int | None = 1,
) -> Any:
    """The closed loop ``simulate`` would run (:class:`lagcons.loops.ClosedLoop`), on its
    own: ``robots`` (a list, or a Fleet), a law, graphs, the backend and the fleet's
    physics ("numpy": Pinocchio's Python bindings, the reference) asked for; delays a
    scalar or (n, n) matrix [s]. For tests that check one stage or one step."""
    import numpy as np

    from ..fleet import Fleet
    from ..loops.backends import build_loop
    from ..loops.protocol import LoopSpec
    from ..network.delays import validate_delays

    fleet = robots if isinstance(robots, Fleet) else Fleet(robots, physics=physics)  # type: ignore[arg-type]
    matrix = None if delays is None else np.array(validate_delays(delays, fleet.n), dtype=float)
    spec = LoopSpec(
        fleet=fleet,
        graphs=tuple(graphs),
        delays=matrix,
        external_torque=external_torque,
        initial_history=initial_history,
        threads=threads,
    )
    return build_loop(controller, spec, backend)
