"""``lagcons.simulate``: a fleet under a consensus law on a switching, delayed network.

This module checks the run's arguments, sizes it against the budget
(:mod:`~lagcons.sim.budget`), builds the closed loop from the law's backend table
(:mod:`lagcons.loops.backends`), and hands it to the integrator
(:mod:`~lagcons.sim.integrator`) with a step schedule and a recorder. It names no
controller class: a law reaches it through :class:`~lagcons.loops.protocol.ClosedLoop`
and the backend table only.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from .._validation import is_integer, plural, positive_number, real_array
from ..errors import (
    DelayError,
    DofMismatchError,
    InvalidArgumentError,
    ShapeError,
    TopologyError,
)
from ..fleet import Fleet
from ..loops.backends import build_loop
from ..loops.messages import Events, build_events
from ..loops.protocol import ClosedLoop, ExternalTorque, InitialHistory, LoopSpec
from ..network.communication import MAX_MESSAGES, Communication, MessagePlan
from ..network.delay_models import EdgeDelays, edge_delays
from ..network.leader import Leader, check_leaders, leader_tuple
from . import budget
from .integrator import integrate
from .progress import Progress, progress_callback
from .recorder import Recorder
from .schedule import StepSchedule
from .stability import check_step_size
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..models.robot import Robot
    from ..network.graph import Digraph
    from ..network.topology import Topology

__all__ = ["simulate"]

Backend = Literal["auto", "compiled", "numpy", "per_robot"]


def simulate(
    robots: Sequence[Robot] | Fleet,
    controller: Any,
    topology: Topology | Digraph,
    q0: npt.ArrayLike,
    *,
    v0: npt.ArrayLike | None = None,
    t_final: float,
    dt: float,
    delays: float | npt.ArrayLike | None = None,
    record_every: int = 1,
    external_torque: ExternalTorque | None = None,
    progress: Progress = None,
    z0: npt.ArrayLike | None = None,
    theta_hat0: str | Sequence[npt.ArrayLike] | None = None,
    initial_history: InitialHistory | None = None,
    step_check: Literal["error", "warn", "off"] = "error",
    backend: Backend = "auto",
    threads: int | None = None,
    communication: Communication | None = None,
    control_period: float | None = None,
    batched: bool | None = None,
    leader: Leader | Sequence[Leader] | None = None,
    base_placements: npt.ArrayLike | None = None,
) -> Trajectory:
    """Simulate the fleet under a consensus law on a switching, delayed network.

    Parameters
    ----------
    robots:
        n robots (``lagcons.Robot``) with the same dof m (they may differ otherwise:
        different URDFs and parameter counts), or a :class:`lagcons.Fleet` of them
        (its ``physics`` choice is then used by the numpy paths).
    controller:
        Any consensus law: a :class:`~lagcons.control.protocol.Controller` (per-robot
        form: the paper's :class:`DynamicFeedbackConsensus`, the baselines
        ``StaticFeedbackConsensus`` and ``PDConsensus``, or your own) or a
        :class:`~lagcons.control.batched.FleetController` (fleet form).
    topology:
        A ``Digraph`` (fixed) or a topology (``FixedTopology``,
        ``SwitchingTopology``, ``RandomSwitching``) on n vertices.
    q0, v0:
        Initial joint positions and velocities, shape (n, m) [rad, rad/s];
        v0 defaults to zero.
    t_final, dt:
        Horizon and RK4 step [s]. A step that contains a switch instant is
        split there; the last step is shortened to end at t_final.
    delays:
        ``None``; a scalar T [s] on every edge; an (n, n) matrix T_ij; a delay model
        that varies in time on every edge (``SinusoidalDelay``, ``RandomDelay``,
        ``FunctionDelay``: :mod:`lagcons.network.delay_models`); or a dict
        ``{(i, j): number or model}``. Robot i receives y_j(t - T_ij(t)) (only the
        signal y is delayed); with continuous communication every positive delay must
        stay >= dt.
    record_every:
        Record one step in ``record_every`` (and always the last).
    external_torque:
        ``f(t, i, q_i, v_i) -> (m,)`` torque added to robot i's plant.
    progress:
        ``None`` (a bar on stderr when it is a terminal), ``True``,
        ``False``, or a callable ``(t, t_final)``.
    z0, theta_hat0:
        Initial values of the law's state parts ``"z"`` (n, m) and ``"theta_hat"``
        (``None``: the law's own; ``"nominal"``: each robot's nominal parameters;
        or one array (p_i,) per robot), for laws that have those parts (the
        paper's has both, the static design ``theta_hat``).
    initial_history:
        y for t < 0 with delays: ``phi(t) -> (n, k)``; default the constant y(0).
    step_check:
        What to do when dt exceeds the estimated RK4 stability limit:
        ``"error"`` (raise :class:`StepSizeError`), ``"warn"``, ``"off"``.
    backend:
        Which path runs the law (its backend table, ``controller.backends()``):
        ``"compiled"`` (the C++ kernel), ``"numpy"`` (its fleet form),
        ``"per_robot"`` (its per-robot methods, the definition), or ``"auto"``
        (the first of these the law offers and that can run this simulation; a
        kernel that is not built is said once, as a ``CompiledKernelUnavailable``
        warning). A backend the law does not offer is an error naming what it offers.
    threads:
        The compiled kernel only: robots split across up to this many threads
        inside each stage (``None``: the machine's cores), for fleets large
        enough (12 robots per thread). Results are bit-identical for any count.
    communication:
        ``None`` (continuous: every robot sends y all the time) or a
        :class:`~lagcons.network.communication.Communication`: robots transmit at a
        period (offset, jitter), messages arrive after the edge's delay (evaluated at
        the send time) unless lost (Bernoulli or Gilbert-Elliott), and each receiver
        holds the latest message (zero-order hold). ``settings["communication"]``
        records, per edge, the messages sent and lost.
    control_period:
        ``None`` (the controller runs continuously) or h [s] >= dt: a sampled-data
        controller, run at t = 0, h, 2h, ...: at each sample it reads q, v and the
        received signals, computes tau and the rate of its own state, holds tau over
        the period and advances its state by the held rate (its digital
        implementation: zero-order hold, forward Euler for the controller state).
    batched:
        Deprecated: ``batched=False`` is ``backend="per_robot"``.
    leader:
        A :class:`lagcons.Leader` (a prescribed motion that never listens), vertex n of
        the topology (whose graphs then have n + 1 vertices, ``lagcons.with_leader``) and
        of ``delays``; every robot must hear it through the union of the graphs. Runs on
        the numpy paths; the trajectory records its coordinates as output ``"leader"``.
    base_placements:
        (n, 4, 4) where the robots' bases stand in the world [m] (the frames of a
        task-space law are in the world); default every base at the origin. A
        :class:`lagcons.Fleet` carries its own (giving both is an error).

    Returns
    -------
    Trajectory
        With ``settings["controller"]`` (its kind and gains),
        ``settings["backend"]`` (what ran: "compiled", "numpy" or "per_robot"),
        ``settings["path"]`` ("batched" or "per_robot") and ``settings["threads"]``.

    Raises
    ------
    SimulationDiverged
        When the state becomes non-finite or explodes; names the time and robot.
    """
    backend = _deprecated_batched(batched, backend)
    fleet = _fleet(robots, base_placements)
    _check_controller(controller, fleet)
    n = fleet.n
    leaders = leader_tuple(leader)  # leader vertices n, n + 1, ... (network/leader.py)
    topology = _as_topology(topology, n, counted=not leaders)
    check_leaders(topology, n, leaders)
    t_final = positive_number(t_final, "t_final", unit="s")
    dt = positive_number(dt, "dt", unit="s")
    _check_options(record_every, step_check, threads)
    q0a = fleet.joint_array(q0, "q0", "rad or m")
    v0a = fleet.zeros() if v0 is None else fleet.joint_array(v0, "v0", "rad/s or m/s")
    edge = run_edge_delays(delays, topology, dt, sampled=communication is not None)
    delay_matrix = None if edge is None else np.array(edge.matrix())
    period = run_control_period(control_period, dt)

    # sizes first: refuse (with the numbers) what would take days or all the memory
    n_steps = budget.check_step_count(t_final, dt, n)
    budget.check_switching(topology, t_final, dt)
    switches = np.asarray(topology.switch_times(t_final), dtype=float)  # at most MAX_SWITCHES
    plan = _message_plan(communication, topology, edge, t_final, dt)
    events = build_events(plan, period, t_final)

    spec = LoopSpec(
        fleet=fleet,
        graphs=tuple(topology.graphs),
        delays=delay_matrix,
        external_torque=external_torque,
        initial_history=initial_history,
        threads=threads,
        varying_delays=None if edge is None or edge.constant else edge,
        messages=plan,
        events=events,
        control_period=period,
        t_final=t_final,
        leaders=leaders,
    )
    loop = build_loop(controller, spec, backend)
    limits = check_step_size(list(fleet.robots), loop.stiffness(), dt, step_check)
    x = loop.initial_state(q0a, v0a, _state_overrides(loop, controller, z0, theta_hat0))
    loop.start_network(loop.signal_of(x))  # y(0): the history before t = 0 by default
    # the first stage tells the size of the controller's outputs
    loop.derivative(0.0, x, int(topology.index_at(0.0)))
    shapes = {name: tuple(np.shape(a))[1:] for name, a in loop.outputs(x).items()}
    n_outputs = n * sum(math.prod(shape) for shape in shapes.values())
    lay = loop.layout
    budget.check_memory(
        budget.sample_bytes(n, lay.m, loop.k, lay.n_state, n_outputs),
        n,
        loop.k,
        n_steps,
        int(record_every),
        dt,
        t_final,
        None if delay_matrix is None or plan is not None else float(delay_matrix.max()),
        int(switches.size),
        extra=_network_bytes(plan, events, loop.k),
    )
    recorder = Recorder(budget.record_count(n_steps, record_every), loop, shapes)
    schedule = StepSchedule(
        dt,
        t_final,
        n_steps,
        switches,
        topology,
        int(record_every),
        None if events is None else events.times,
    )

    wall0 = _time.perf_counter()
    x = integrate(loop, x, schedule, recorder, progress_callback(progress, t_final))
    wall = _time.perf_counter() - wall0

    settings = {
        "controller": controller.to_dict(),
        "path": "per_robot" if loop.backend == "per_robot" else "batched",
        "backend": loop.backend,
        "threads": int(loop.threads),
        "dt": dt,
        "t_final": t_final,
        "n_steps": n_steps,
        "rk4_steps": schedule.intervals,
        "record_every": int(record_every),
        "topology": topology.to_dict() if hasattr(topology, "to_dict") else repr(topology),
        "delays": None if edge is None else edge.to_json(),
        "delay_model": "none" if edge is None else edge.describe(),
        "communication": None if plan is None else _communication_record(communication, plan, n),
        "control_period": period,
        "robots": list(fleet.names),
        "leaders": [lead.to_dict() for lead in leaders],
        "step_limit": float(limits.min()),
        "theta_hat0": (
            theta_hat0 if isinstance(theta_hat0, str) or theta_hat0 is None else "given"
        ),
        "wall_time": wall,
        "versions": _versions(),
    }
    return recorder.finish(loop, fleet.robots, topology, loop.lyapunov_terms(), settings)


def _deprecated_batched(batched: bool | None, backend: Any) -> Any:
    if batched is None:
        return backend
    warnings.warn(
        "simulate(batched=...) is deprecated: use backend='per_robot' (batched=False) or "
        "backend='auto' (batched=True)",
        DeprecationWarning,
        stacklevel=3,
    )
    if batched:
        return backend
    if backend not in ("auto", "per_robot"):
        raise InvalidArgumentError(
            f"batched=False asks for the per-robot loop, but backend={backend!r}",
            value=backend,
            valid="backend='per_robot' (or 'auto') with batched=False",
        )
    return "per_robot"


def _fleet(robots: Any, base_placements: Any) -> Fleet:
    """``robots`` as a Fleet (with ``base_placements``; a Fleet keeps its own)."""
    if not isinstance(robots, Fleet):
        return Fleet(_robot_list(robots), base_placements=base_placements)
    if base_placements is not None:
        raise InvalidArgumentError(
            "base_placements given with a lagcons.Fleet, which has its own: give the robots "
            "as a list, or build the Fleet with base_placements",
            value="base_placements",
            valid="base_placements=None with a Fleet",
        )
    return robots


def _robot_list(robots: Any) -> list[Any]:
    try:
        out = list(robots)
    except TypeError:
        raise InvalidArgumentError(
            f"robots must be a list of lagcons.Robot or a lagcons.Fleet, got "
            f"{type(robots).__name__}",
            value=type(robots).__name__,
            valid="a list of lagcons.Robot, or a lagcons.Fleet",
        ) from None
    if not out:
        raise InvalidArgumentError("the fleet is empty", value=[], valid="at least one robot")
    return out


def _check_controller(controller: Any, fleet: Fleet) -> None:
    if not callable(getattr(controller, "backends", None)) or not callable(
        getattr(controller, "to_dict", None)
    ):
        raise InvalidArgumentError(
            "controller must be a lagcons.Controller (DynamicFeedbackConsensus, "
            "StaticFeedbackConsensus, PDConsensus or a subclass of your own) or a "
            f"lagcons.FleetController, got {type(controller).__name__}",
            value=controller,
            valid="an instance of a lagcons.Controller or lagcons.FleetController subclass",
        )
    if not fleet.uniform and not getattr(controller, "mixed_dof", False):
        listing = ", ".join(
            f"{i}: {name} ({d})" for i, (name, d) in enumerate(zip(fleet.names, fleet.dofs))
        )
        raise DofMismatchError(
            f"all robots must have the same number of joints to reach consensus; dofs are "
            f"{listing}",
            value=fleet.dofs.tolist(),
            valid="equal dofs",
        )


def _check_options(record_every: Any, step_check: Any, threads: Any) -> None:
    if not is_integer(record_every, 1):
        raise InvalidArgumentError(
            f"record_every must be a positive integer, got {record_every!r}",
            value=record_every,
            valid="1, 2, 3, ...",
        )
    if step_check not in ("error", "warn", "off"):
        raise InvalidArgumentError(
            f"step_check={step_check!r}", value=step_check, valid="'error', 'warn' or 'off'"
        )
    if threads is not None and not is_integer(threads, 1):
        raise InvalidArgumentError(
            f"threads must be a positive integer or None (the machine's cores), got {threads!r}",
            value=threads,
            valid="None, 1, 2, ...",
        )


def _as_topology(topology: Any, n: int, counted: bool = True) -> Topology:
    """``topology`` as a Topology (a Digraph becomes a FixedTopology) on n vertices (its
    vertex count is checked elsewhere when not ``counted``: with leaders)."""
    from ..network.graph import Digraph
    from ..network.topology import FixedTopology

    if isinstance(topology, Digraph):
        topology = FixedTopology(topology)
    if not hasattr(topology, "index_at") or not hasattr(topology, "graphs"):
        raise TopologyError(
            f"topology must be a Digraph or a topology (FixedTopology, SwitchingTopology, "
            f"RandomSwitching), got {type(topology).__name__}",
            value=topology,
            valid="a lagcons topology",
        )
    if counted and topology.n != n:
        raise TopologyError(
            f"the topology has {plural(topology.n, 'vertex', 'vertices')} but the fleet has "
            f"{plural(n, 'robot')}",
            value=topology.n,
            valid=n,
        )
    return topology


def run_edge_delays(
    delays: Any, topology: Topology, dt: float, *, sampled: bool
) -> EdgeDelays | None:
    """The run's delays edge by edge, checked against the topology and (with continuous
    communication, where y_j(t - T) must be in the history) the step."""
    edge = edge_delays(delays, topology)
    if edge is None or sampled:
        return edge
    low = edge.min_positive
    if low is not None and low < dt * (1 - 1e-9):
        worst = min((m.lower, e) for e, m in edge.models.items() if m.upper > 0 and m.lower == low)[
            1
        ]
        model = edge.models[worst]
        what = "" if model.constant else f" ({model.describe()})"
        if getattr(model, "kind", "") == "function":
            what += ", its declared lower bound (FunctionDelay(..., lower=...))"
        raise DelayError(
            f"the delay of edge {worst} can be {low:.6g} s{what}, shorter than dt ({dt:.6g} s): "
            "the delayed signal would be needed inside the current step",
            value=float(low),
            valid=f"delays of 0 or >= dt; choose dt <= {low:.6g} s",
        )
    return edge


def run_control_period(control_period: Any, dt: float) -> float | None:
    if control_period is None:
        return None
    h = positive_number(control_period, "control_period", unit="s")
    if h < dt * (1 - 1e-9):
        raise InvalidArgumentError(
            f"control_period = {h:g} s is shorter than the step dt = {dt:g} s: the controller "
            "cannot sample faster than the plant is integrated",
            value=h,
            valid=f"control_period >= dt = {dt:g} s (or a smaller dt)",
        )
    return h


def _message_plan(
    communication: Any, topology: Topology, edge: EdgeDelays | None, t_final: float, dt: float
) -> MessagePlan | None:
    """Every message of a sampled network, drawn before the run (None: continuous)."""
    if communication is None:
        return None
    if not isinstance(communication, Communication):
        raise InvalidArgumentError(
            f"communication must be None or a lagcons Communication, got "
            f"{type(communication).__name__}",
            value=type(communication).__name__,
            valid="None or Communication(Transmission(period=...), loss=...)",
        )
    communication.check(topology, dt)
    bound = communication.count_bound(topology, t_final)
    if bound > MAX_MESSAGES:
        raise InvalidArgumentError(
            f"this run would send up to {bound:,} messages, more than MAX_MESSAGES = "
            f"{MAX_MESSAGES:,}: transmit less often (a longer period) or shorten t_final",
            value=bound,
            valid=f"at most {MAX_MESSAGES:,} messages",
        )
    return communication.plan(topology, edge, t_final)


def _network_bytes(plan: MessagePlan | None, events: Events | None, k: int) -> int:
    """Memory of the message plan, the messages' values and the events [bytes]."""
    out = 0 if events is None else 24 * len(events)
    if plan is not None:
        out += len(plan) * (8 * 4 + 1 + 8 * k)
    return out


def _communication_record(communication: Any, plan: MessagePlan, n: int) -> dict[str, Any]:
    """What settings['communication'] holds: the model, and per edge of the union graph the
    messages sent and lost (and the senders each robot's 'received' output lists)."""
    in_neighbours: list[list[int]] = [[] for _ in range(n)]
    for i, j in plan.edges.tolist():
        in_neighbours[i].append(int(j))
    return {
        **communication.to_dict(n),
        "description": communication.describe(n),
        "edges": plan.edges.tolist(),
        "sent": plan.sent_count.tolist(),
        "lost": plan.lost_count.tolist(),
        "in_neighbours": in_neighbours,
    }


def _state_overrides(
    loop: ClosedLoop, controller: Any, z0: Any, theta_hat0: Any
) -> Mapping[str, np.ndarray]:
    """z0 and theta_hat0 as initial values of the state parts "z" and "theta_hat"."""
    names = loop.layout.names
    fleet = loop.fleet
    out: dict[str, np.ndarray] = {}
    for option, part, value in (("z0", "z", z0), ("theta_hat0", "theta_hat", theta_hat0)):
        if value is None:
            continue
        if part not in names:
            raise InvalidArgumentError(
                f"{option} sets the state part {part!r}, which {type(controller).__name__} "
                f"does not have (its state parts: {list(names) or 'none'}); it sets its "
                "initial state itself (its initial_state method, or its own arguments)",
                value=option,
                valid=f"{option}=None",
            )
    if z0 is not None:
        out["z"] = fleet.joint_array(z0, "z0", "rad/s or m/s")
    if theta_hat0 is not None:
        out["theta_hat"] = _theta_hat0(theta_hat0, fleet)
    return out


def _theta_hat0(theta_hat0: Any, fleet: Fleet) -> np.ndarray:
    """theta_hat0 ("nominal" or one array (p_i,) per robot) as a flat (n_theta,) array."""
    n = fleet.n
    if isinstance(theta_hat0, str):
        if theta_hat0 != "nominal":
            raise InvalidArgumentError(
                f"theta_hat0={theta_hat0!r} is not understood",
                value=theta_hat0,
                valid="None (the law's own), 'nominal', or one array (p_i,) per robot",
            )
        return fleet.parameters("nominal")
    if not isinstance(theta_hat0, Sequence) and not (
        isinstance(theta_hat0, np.ndarray) and theta_hat0.ndim >= 1
    ):
        raise InvalidArgumentError(
            f"theta_hat0 = {theta_hat0!r} ({type(theta_hat0).__name__}) is not understood",
            value=theta_hat0,
            valid="None (the law's own), 'nominal', or one array (p_i,) per robot",
        )
    if len(theta_hat0) != n:
        raise ShapeError(
            f"theta_hat0 gives {plural(len(theta_hat0), 'estimate')} for "
            f"{plural(n, 'robot')}: one array (p_i,) per robot",
            value=len(theta_hat0),
            valid=n,
        )
    out = []
    for i, (th, r) in enumerate(zip(theta_hat0, fleet.robots)):
        p = int(r.n_parameters)
        hint = f": robot {i} ({r.name}) has {plural(p, 'parameter')}"
        out.append(real_array(th, f"theta_hat0[{i}]", shape=(p,), hint=hint))
    return np.concatenate(out) if out else np.zeros(0)


def _versions() -> dict[str, str]:
    import pinocchio

    from .. import __version__

    return {"lagcons": __version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__}
