"""Building what a run needs from a :class:`~.spec.Scenario`: the robots, the controller
bound to them, the topology (with a leader's vertex) and :func:`lagcons.simulate`'s
arguments.

The functions here are what :meth:`Scenario.build_robots`, :meth:`~Scenario.build_controller`,
:meth:`~Scenario.build_topology` and :meth:`~Scenario.build` run; a library's refusal
(:class:`~lagcons.errors.LagconsError`) is reworded as a
:class:`~lagcons.errors.ScenarioError` naming the file's key at fault.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, TypedDict

import numpy as np

from .._validation import plural
from ..errors import LagconsError, ScenarioError
from .network_keys import NetworkSettings, network_arguments
from .reader import _Reader
from .schema import _MOTION_PARAMS, _TASK_REFERENCE_KEYS, ISSUE21_KINDS, TASK_KINDS

if TYPE_CHECKING:  # pragma: no cover
    from ..control.protocol import Controller
    from ..models.robot import Robot
    from ..network.topology import Topology
    from .spec import Push, Scenario

__all__ = ["BuiltScenario", "build_robots", "build_controller", "build_topology", "build_scenario"]


class _FleetOptions(TypedDict):
    """The ``Robot.from_urdf`` options every entry of ``[[robots]]`` passes."""

    gravity: tuple[float, float, float]
    parameterization: Literal["base", "full"]
    armature: float | tuple[float, ...] | None
    basis: str | None


class BuiltScenario(NamedTuple):
    """What :meth:`Scenario.build` returns: ``simulate(robots, controller, topology, **kwargs)``."""

    robots: list[Robot]
    controller: Controller
    topology: Topology
    simulate_kwargs: dict[str, Any]
    base_placements: np.ndarray | None


def build_topology(scenario: Scenario) -> Topology:
    """:meth:`Scenario.build_topology`: the topology, with a leader's vertex."""
    from ..network.topology import FixedTopology, RandomSwitching, SwitchingTopology

    opts = scenario.topology_options
    try:
        if scenario.kind == "fixed":
            topology: Topology = FixedTopology(scenario.graphs[0])
        elif scenario.kind == "schedule":
            topology = SwitchingTopology(scenario.graphs, opts["switch_times"], opts["sequence"])
        else:
            dwell = opts.get("dwell")
            topology = RandomSwitching(
                scenario.graphs,
                period=opts.get("period", 0.05),
                seed=opts.get("seed", 0),
                dwell=None if dwell is None else tuple(dwell),
            )
    except LagconsError as exc:
        key = f"topology.{exc.argument}" if exc.argument else "topology"
        raise scenario._error(exc.message, key, exc.value, exc.valid) from exc
    return _leader_vertex(scenario, topology)


def _switching_key(scenario: Scenario) -> str:
    """The key that sets how often the topology switches."""
    if scenario.kind == "schedule":
        return "topology.switch_times"
    return "topology.dwell" if "dwell" in scenario.topology_options else "topology.period"


def build_robots(scenario: Scenario) -> list[Robot]:
    """:meth:`Scenario.build_robots`: the fleet loaded, each error naming its key."""
    from ..models.paper_arms import HORIZONTAL_STRUCTURAL_ZEROS, paper_arm_paths
    from ..models.robot import Robot

    robots = []
    for spec in scenario.robots:
        kind, what = spec.source
        common: _FleetOptions = {
            "gravity": scenario.gravity,
            "parameterization": spec.parameterization,
            "armature": spec.armature,
            "basis": None if spec.basis == "structural" else spec.basis,
        }
        try:
            zeros = spec.structural_zeros
            if kind == "paper_arm":
                if spec.plane == "horizontal":
                    zeros = tuple(dict.fromkeys((*HORIZONTAL_STRUCTURAL_ZEROS, *zeros)))
                robot = Robot.from_urdf(
                    paper_arm_paths(spec.plane)[what],
                    name=spec.name,
                    locked_joints=spec.locked_joints or (),
                    structural_zeros=zeros,
                    **common,
                )
            elif kind == "example":
                robot = Robot.from_example_robot_data(
                    what, locked_joints=spec.locked_joints, structural_zeros=zeros, **common
                )
                robot.name = spec.name
            else:
                robot = Robot.from_urdf(
                    what,
                    name=spec.name,
                    locked_joints=spec.locked_joints or (),
                    structural_zeros=zeros,
                    **common,
                )
        except LagconsError as exc:
            if exc.argument == "gravity":
                key, value = "gravity", list(scenario.gravity)
            elif exc.argument in ("locked_joints", "armature", "structural_zeros", "basis"):
                key, value = f"{spec.key}.{exc.argument}", getattr(spec, exc.argument)
            else:  # the model itself (file, example name, mimic joints, inertias...)
                key, value = f"{spec.key}.{kind}", what
            raise scenario._error(exc.message, key, value, exc.valid) from exc
        if spec.perturb is not None:
            spread, seed = spec.perturb
            try:
                robot = robot.with_parameters_scaled(seed=seed, spread=spread)
            except LagconsError as exc:
                key = f"{spec.key}.perturb"
                raise scenario._error(exc.message, key, list(spec.perturb), exc.valid) from exc
        if spec.tool is not None:  # issue 21: a tool point for a task-space law
            name, parent, xyz, rpy = spec.tool
            try:
                robot = robot.with_frame(name, parent, xyz, rpy=rpy)
            except LagconsError as exc:
                raise scenario._error(exc.message, f"{spec.key}.tool", parent, exc.valid) from exc
        robots.append(robot)
    m0 = robots[0].dof
    mixed = scenario.controller["kind"] in TASK_KINDS  # task-space laws take any dofs
    for spec, robot in zip(scenario.robots, robots):
        if robot.dof != m0 and not mixed:
            raise scenario._error(
                f"robot {spec.name!r} has {plural(robot.dof, 'joint')} but "
                f"{scenario.robots[0].name!r} has {m0}: a fleet needs one dof (the task-space "
                f"controller kinds, {', '.join(TASK_KINDS)}, take robots of any dof)",
                spec.key,
                robot.dof,
                m0,
            )
        for name, vec in (("q0", spec.q0), ("v0", spec.v0)):
            if vec is not None and len(vec) != robot.dof:
                raise scenario._error(
                    f"{plural(len(vec), 'value')} for a robot with "
                    f"{plural(robot.dof, 'joint')} ({', '.join(robot.joint_names)})",
                    f"{spec.key}.{name}",
                    list(vec),
                    plural(robot.dof, "number"),
                )
    for k, push in enumerate(scenario.pushes):
        m_push = robots[push.robot].dof
        if len(push.torque) != m_push:
            raise scenario._error(
                f"{plural(len(push.torque), 'torque')} for robot {push.robot} with "
                f"{plural(m_push, 'joint')}",
                f"pushes[{k}].torque",
                list(push.torque),
                f"{plural(m_push, 'number')} [N m]",
            )
    return robots


def build_controller(scenario: Scenario, robots: Sequence[Robot]) -> Controller:
    """:meth:`Scenario.build_controller`: the law, bound to the plant ``robots``."""
    from ..control.dynamic_feedback import DynamicFeedbackConsensus
    from ..control.pd import PDConsensus
    from ..control.static_feedback import StaticFeedbackConsensus
    from ..models.basis import gains_in_base

    c = scenario.controller
    kind = c["kind"]
    if kind in ISSUE21_KINDS:
        return _build_issue21_controller(scenario, robots)
    try:
        if kind == "pd":
            gravity_model = _gravity_model(scenario, robots)
            controller: Any = PDConsensus(c["Kp"], c["Kd"], gravity_model=gravity_model)
        elif kind == "static_feedback":
            theta0 = None if c["theta_hat0"] == "zeros" else "nominal"
            gamma = gains_in_base(robots, c["Gamma"])  # Gamma is in the robots' bases
            controller = StaticFeedbackConsensus(c["alpha"], c["K"], gamma, theta0)
        else:
            gamma = gains_in_base(robots, c["Gamma"])
            controller = DynamicFeedbackConsensus(c["alpha"], c["K"], gamma)
        if isinstance(controller, DynamicFeedbackConsensus):
            controller.bind([r.dof for r in robots], [r.n_parameters for r in robots])
        else:
            controller.bind(robots)
    except LagconsError as exc:
        raise _controller_error(scenario, exc) from exc
    return controller


def _gravity_model(scenario: Scenario, robots: Sequence[Robot]) -> list[Robot] | None:
    """The robots a PD kind's ``gravity`` compensates with: none (``"none"``), the plant
    ``robots`` (``"exact"``) or the file's robots loaded without ``perturb`` (``"nominal"``)."""
    choice = scenario.controller["gravity"]
    if choice == "exact":
        return list(robots)
    if choice == "nominal":
        nominal = tuple(dataclasses.replace(s, perturb=None) for s in scenario.robots)
        return build_robots(dataclasses.replace(scenario, robots=nominal))
    return None


def _controller_error(scenario: Scenario, exc: LagconsError) -> ScenarioError:
    """A controller's refusal, naming the ``[controller]`` key at fault."""
    key = f"controller.{exc.argument}" if exc.argument else "controller"
    if exc.argument == "gravity_model":
        key = "controller.gravity"
    return scenario._error(exc.message, key, exc.value, exc.valid)


def build_scenario(scenario: Scenario) -> BuiltScenario:
    """:meth:`Scenario.build`: the robots, controller, topology and ``simulate`` arguments."""
    from ..sim.budget import check_switching

    robots = build_robots(scenario)
    topology = build_topology(scenario)
    controller = build_controller(scenario, robots)
    try:
        check_switching(topology, scenario.t_final, scenario.dt)
    except LagconsError as exc:
        raise scenario._error(exc.message, _switching_key(scenario), exc.value, exc.valid) from exc
    network = network_arguments(
        _Reader(str(scenario.path)),
        NetworkSettings(scenario.delays, scenario.communication, scenario.control_period),
        topology,
        scenario.dt,
    )
    m = max(r.dof for r in robots)  # robots of different dof: padded (lagcons.Fleet)
    q0, v0 = np.zeros((len(robots), m)), np.zeros((len(robots), m))
    for i, (spec, robot) in enumerate(zip(scenario.robots, robots)):
        for target, given in ((q0, spec.q0), (v0, spec.v0)):
            if given is not None:
                target[i, : robot.dof] = given
    kwargs: dict[str, Any] = {
        "q0": q0,
        "v0": v0,
        "t_final": scenario.t_final,
        "dt": scenario.dt,
        **network,
        "record_every": scenario.record_every,
        "step_check": scenario.step_check,
        "external_torque": (
            _push_torque(scenario.pushes, [r.dof for r in robots]) if scenario.pushes else None
        ),
    }
    if scenario.controller["kind"] == "dynamic_feedback":
        kwargs["theta_hat0"] = None if scenario.controller["theta_hat0"] == "zeros" else "nominal"
    if all(s.base is None for s in scenario.robots):
        bases = None
    else:
        from ..models.placement import default_base_placements

        default = default_base_placements(robots)
        bases = np.array(
            [s.base if s.base is not None else default[i] for i, s in enumerate(scenario.robots)]
        )
    topology = _with_leader(scenario, topology, kwargs, robots, bases)
    return BuiltScenario(robots, controller, topology, kwargs, bases)


# -- leaders, formations, task space (issue 21) ----------------------------------------
def _build_issue21_controller(scenario: Scenario, robots: Sequence[Robot]) -> Controller:
    """The tracking and task-space kinds: their law, with the robots' frames and offsets."""
    from ..control.task_pd import TaskSpacePD
    from ..control.task_space import TaskSpaceDynamicFeedback
    from ..control.task_tracking import TaskSpaceTracking
    from ..control.tracking import DistributedTracking

    c = dict(scenario.controller)
    kind = c["kind"]
    offsets = None
    if any(spec.offset is not None for spec in scenario.robots):
        width = 3 if kind in TASK_KINDS else max(r.dof for r in robots)
        offsets = np.array(
            [spec.offset if spec.offset is not None else (0.0,) * width for spec in scenario.robots]
        )
    theta0 = None if c.get("theta_hat0", "zeros") == "zeros" else "nominal"
    frames = [spec.frame or c.get("frame") or "" for spec in scenario.robots]
    for spec, robot, frame in zip(scenario.robots, robots, frames):
        if kind in TASK_KINDS and not robot.model.existFrame(frame):
            available = [f.name for f in robot.model.frames][1:]
            raise scenario._error(
                f"{robot.name} has no frame {frame!r}; its frames: {', '.join(available)} "
                "(or add one: tool = { parent = ..., xyz = [...] })",
                f"{spec.key}.frame",
                frame,
                available,
            )
    adaptive: dict[str, Any] = {
        "alpha": c.get("alpha"),
        "K": c.get("K"),
        "Gamma": c.get("Gamma"),
    }
    task = {k: c[k] for k in _TASK_REFERENCE_KEYS if k in c}
    law: Any
    try:
        if kind == "distributed_tracking":
            law = DistributedTracking(
                **adaptive,
                beta=c["beta"],
                boundary_layer=c.get("boundary_layer", 0.0),
                theta_hat0=theta0,
                offsets=offsets,
            )
            law.bind(robots)
            return law  # type: ignore[no-any-return]
        if kind == "task_pd":
            gravity_model = _gravity_model(scenario, robots)
            law = TaskSpacePD(
                c["Kp"],
                c["Kd"],
                frames,
                gravity_model=gravity_model,
                orientation=c.get("orientation", False),
                Kr=c.get("Kr"),
                offsets=offsets,
            )
        elif kind == "task_tracking":
            law = TaskSpaceTracking(
                **adaptive,
                frames=frames,
                beta=c["beta"],
                boundary_layer=c.get("boundary_layer", 0.0),
                theta_hat0=theta0,
                offsets=offsets,
                **task,
            )
        else:
            law = TaskSpaceDynamicFeedback(
                **adaptive, frames=frames, theta_hat0=theta0, offsets=offsets, **task
            )
        law.bind(robots)
    except LagconsError as exc:
        raise _controller_error(scenario, exc) from exc
    return law  # type: ignore[no-any-return]


def _with_leader(
    scenario: Scenario,
    topology: Topology,
    kwargs: dict[str, Any],
    robots: Sequence[Robot],
    bases: np.ndarray | None,
) -> Topology:
    """The topology with the ``[leader]``'s vertex and ``simulate``'s ``leader``; and the
    base placements a task-space law computes with (``base_placements``)."""
    if scenario.controller["kind"] in TASK_KINDS:
        from ..models.placement import default_base_placements

        kwargs["base_placements"] = bases if bases is not None else default_base_placements(robots)
    if scenario.leader is None:
        return topology
    from ..motions import MOTION_KINDS
    from ..network.leader import Leader

    lead = scenario.leader
    params = {k: lead[k] for k in _MOTION_PARAMS[lead["motion"]] if k in lead}
    try:
        motion = MOTION_KINDS[lead["motion"]](**params)
        kwargs["leader"] = Leader(motion, name=lead.get("name", "leader"))
    except LagconsError as exc:
        raise scenario._error(exc.message, "leader", exc.value, exc.valid) from exc
    return topology


def _leader_vertex(scenario: Scenario, topology: Topology) -> Topology:
    """``topology`` with the ``[leader]``'s vertex n and its receivers' edges (as is
    without a leader)."""
    if scenario.leader is None:
        return topology
    from ..network.leader import with_leader

    lead = scenario.leader
    try:
        return with_leader(  # type: ignore[no-any-return]
            topology,
            lead["receivers"],
            weight=lead.get("weight", 1.0),
            graphs=lead.get("graphs"),
        )
    except LagconsError as exc:
        raise scenario._error(exc.message, "leader.receivers", exc.value, exc.valid) from exc


def _push_torque(pushes: Sequence[Push], dofs: Sequence[int]) -> Callable[..., np.ndarray]:
    """The ``external_torque(t, i, q, v)`` of the pushes: their sum on robot i at time t."""
    table = [(p.robot, p.start, p.stop, np.array(p.torque, dtype=float)) for p in pushes]
    zeros = [np.zeros(d) for d in dofs]

    def external_torque(t: float, i: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        out = zeros[i]
        for robot, start, stop, tau in table:
            if robot == i and start <= t < stop:
                out = out + tau
        return out

    return external_torque
