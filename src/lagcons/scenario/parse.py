"""Reading and validating scenario files, and building what a run needs (see
:mod:`lagcons.scenario` for the format)."""

from __future__ import annotations

import ast
import dataclasses
import difflib
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, NoReturn, TypedDict, cast

import numpy as np

from .._validation import plural
from ..errors import LagconsError, ScenarioError
from . import _toml
from .network_keys import NETWORK_KEYS, NetworkSettings, network_arguments, parse_network

if TYPE_CHECKING:  # pragma: no cover
    from ..control.protocol import Controller
    from ..models.robot import Robot
    from ..network.communication import Communication
    from ..network.topology import Topology

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = [
    "Scenario",
    "RobotSpec",
    "Push",
    "BuiltScenario",
    "load_scenario",
    "parse_scenario_document",
    "read_scenario_document",
    "scenarios_dir",
    "shipped_scenario",
    "name_problem",
    "name_message",
    "read_toml",
    "NAME_RULE",
]

_TOP_KEYS = (
    "name",
    "description",
    "t_final",
    "dt",
    "record_every",
    "step_check",
    "check_step",
    "gravity",
    *NETWORK_KEYS,
    "controller",
    "robots",
    "topology",
    "pushes",
    "leader",
)
#: ``[controller] kind`` -> the keys that kind accepts
_CONTROLLER_KEYS = {
    "dynamic_feedback": ("kind", "alpha", "K", "Gamma", "theta_hat0"),
    "static_feedback": ("kind", "alpha", "K", "Gamma", "theta_hat0"),
    "pd": ("kind", "Kp", "Kd", "gravity"),
}
_ROBOT_KEYS = (
    "paper_arm",
    "example",
    "urdf",
    "name",
    "q0",
    "v0",
    "base",
    "count",
    "spacing",
    "perturb",
    "locked_joints",
    "parameterization",
    "armature",
    "plane",
    "structural_zeros",
    "basis",
    "frame",
    "tool",
    "offset",
)
_BASE_KEYS = ("xyz", "rpy")
_PERTURB_KEYS = ("spread", "seed")
_TOPOLOGY_KEYS = ("kind", "paper", "graphs", "period", "dwell", "seed", "switch_times", "sequence")
_GRAPH_KEYS = ("edges", "weights", "adjacency")
_PUSH_KEYS = ("robot", "start", "stop", "torque")
_KINDS = ("fixed", "schedule", "random")


#: The most robots a scenario may have (copies counted): a dense n x n graph per graph
#: of the topology, and ~10 us per robot and RK4 step.
MAX_ROBOTS = 2_000
#: The most graphs a topology may list, and the most adjacency entries (graphs x n^2,
#: 8 bytes each) they may hold.
MAX_GRAPHS = 1_000
MAX_GRAPH_ENTRIES = 10**8
#: The most [[pushes]] (each is looked at for every robot at every RK4 stage).
MAX_PUSHES = 1_000
#: The largest scenario or study file [bytes] lagcons reads, and the deepest nesting of
#: its tables and arrays (a scenario needs 4).
MAX_FILE_BYTES = 16 * 2**20
MAX_DEPTH = 32
#: The longest name [bytes of UTF-8]: a folder's name, its staging folder's
#: (".NAME.XXXXXXXX.lagcons-tmp") within the usual 255-byte limit.
MAX_NAME_BYTES = 200
_RESERVED_NAMES = frozenset(
    [
        "CON",
        "PRN",
        "AUX",
        "NUL",
        *(f"COM{k}" for k in range(1, 10)),
        *(f"LPT{k}" for k in range(1, 10)),
    ]
)
#: what a scenario's or study's name may be (it becomes a folder's name)
NAME_RULE = (
    "a single folder name: not empty, no '/' or '\\', no control characters, not starting "
    f"with '.' or a space, not a reserved device name (CON, NUL, COM1, ...), at most "
    f"{MAX_NAME_BYTES} bytes"
)


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a scenario's or study's name (a folder's name), or None.

    A name is one path component: not empty, no separator, no control or
    bidirectional-format character, no leading '.' (hidden, and lagcons's own
    staging folders) or leading/trailing space, not a reserved device name, at most
    :data:`MAX_NAME_BYTES` bytes.
    """
    import unicodedata

    if not name.strip():
        return "is empty"
    if name in (".", ".."):
        return "is a path step, not a name"
    if "/" in name or "\\" in name:
        return "contains a path separator"
    bad = next((c for c in name if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Zl", "Zp")), None)
    if bad is not None:
        return f"contains the control or format character U+{ord(bad):04X}"
    if name.startswith("."):
        return "starts with '.'"
    if name != name.strip():
        return "starts or ends with a space"
    if name.split(".")[0].upper().rstrip() in _RESERVED_NAMES:
        return "is a reserved device name"
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        return f"is {len(name.encode('utf-8'))} bytes long"
    return None


def name_message(name: str, *, given: bool) -> str | None:
    """The error text for a bad name (:func:`name_problem`), or None for a good one;
    ``given``: the file sets ``name`` (else it is the file's stem)."""
    problem = name_problem(name)
    if problem is None:
        return None
    stem = "" if given else " (the file's name without .toml; give a name = key)"
    return f"{name!r} {problem}{stem}; a name is {NAME_RULE}"


def _counts_problem(
    t_final: float, dt: float, record_every: int, n: int, kind: str, options: Mapping[str, Any]
) -> tuple[str, str, Any, str] | None:
    """The first count of a run that no machine can do (steps, recorded samples, switches),
    as ``(message, key, value, valid)``, or None. Checked before anything is loaded."""
    from ..network.topology import MAX_SWITCHES
    from ..sim.budget import MAX_RECORD_BYTES, MAX_STEPS

    steps = t_final / dt
    if not steps <= MAX_STEPS:
        return (
            f"t_final / dt = {t_final:g} s / {dt:g} s = {steps:.3g} RK4 steps, more than "
            f"MAX_STEPS = {MAX_STEPS:.0e}; use t_final <= {MAX_STEPS * dt:.4g} s or a larger dt",
            "t_final",
            t_final,
            f"t_final / dt <= {MAX_STEPS:.0e}",
        )
    samples = math.floor(steps / record_every) + 1
    least = samples * n * 3 * 8  # q, v and tau of one joint per robot, float64
    if least > MAX_RECORD_BYTES:
        every = math.ceil(steps * n * 24 / MAX_RECORD_BYTES)
        return (
            f"{samples:,} recorded samples of {plural(n, 'robot')} need more than "
            f"{least / 2**30:.3g} GiB (MAX_RECORD_BYTES = {MAX_RECORD_BYTES / 2**30:g} GiB); "
            f"use record_every >= {every}",
            "record_every",
            record_every,
            f">= {every}",
        )
    if kind == "random":
        shortest = options.get("period") or (options.get("dwell") or (0.0,))[0]
        if shortest and t_final / shortest > MAX_SWITCHES:
            key = "topology.period" if "period" in options else "topology.dwell"
            return (
                f"switch instants {shortest:g} s apart over t_final = {t_final:g} s are "
                f"{t_final / shortest:.3g} switches, more than MAX_SWITCHES = {MAX_SWITCHES:,}; "
                f"switch at most every {t_final / MAX_SWITCHES:.3g} s or shorten t_final",
                key,
                shortest,
                f">= {t_final / MAX_SWITCHES:.3g} s",
            )
    return None


def _depth_problem(document: Any) -> str | None:
    """'nested N levels deep' when ``document``'s tables and arrays nest deeper than
    MAX_DEPTH (walked without recursion), else None."""
    stack = [(document, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            return (
                f"its tables and arrays are nested more than {MAX_DEPTH} levels deep "
                "(a scenario needs 4)"
            )
        children = node.values() if isinstance(node, dict) else node
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return None


def read_toml(path: Path, reader: Any, what: str = "scenario file") -> tuple[str, dict[str, Any]]:
    """The text and document of a scenario or study file (``what``), refusing
    (``reader.error``) a missing file or a folder, a file larger than MAX_FILE_BYTES, not
    UTF-8, not TOML, or nested deeper than MAX_DEPTH."""
    file = str(path)
    if path.is_dir():
        inside = sorted(f.name for f in path.glob("*.toml"))
        hint = f"; it holds {', '.join(inside[:5])}" if inside else " (with no .toml file in it)"
        reader.error(f"is a directory, not a {what}{hint}", None, file, "a .toml file")
    if not path.is_file():
        reader.error(f"no such {what}", None, file, "an existing .toml file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            reader.error(
                f"is {size / 2**20:.1f} MiB, more than lagcons reads "
                f"({MAX_FILE_BYTES // 2**20} MiB)",
                None,
                file,
                f"a file of at most {MAX_FILE_BYTES // 2**20} MiB",
            )
        data = path.read_bytes()
    except OSError as exc:
        reader.error(f"cannot be read: {exc.strerror or exc}", None, file, "a readable file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        reader.error(
            f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            "TOML files are UTF-8",
            None,
            file,
            "a UTF-8 encoded TOML file",
        )
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        reader.error(f"not valid TOML: {exc}", None, None, "a TOML document")
    except RecursionError:
        doc = None
    deep = _depth_problem(doc) if doc is not None else "it is nested too deeply to read"
    if deep is not None:
        valid = f"tables and arrays at most {MAX_DEPTH} levels deep"
        reader.error(f"{deep}; lagcons reads {valid}", None, None, valid)
    assert doc is not None
    return text, doc


def scenarios_dir() -> Path:
    """The folder of the scenario files shipped with the package (``lagcons/scenario/shipped``)."""
    return Path(__file__).resolve().parent / "shipped"


def shipped_scenario(name: str) -> Path:
    """Path of a shipped scenario by stem (``"paper_switching"``, ``"paper_switching_delays"``)."""
    path = scenarios_dir() / f"{name}.toml"
    if not path.is_file():
        valid = sorted(p.stem for p in scenarios_dir().glob("*.toml"))
        raise ScenarioError(
            f"no shipped scenario named {name!r}; shipped: {', '.join(valid)}",
            value=name,
            valid=valid,
        )
    return path


# ----------------------------------------------------------------------------
# the parsed scenario
# ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """One robot of the fleet as written in the file (copies already expanded).

    ``source`` is ``("paper_arm", k)``, ``("example", name)`` or ``("urdf", path)``;
    ``plane`` picks the paper arm's form (``"horizontal"``: the paper's);
    ``structural_zeros`` full parameter names zero by construction;
    ``q0``/``v0`` are (m,) tuples or None (zeros); ``base`` a (4, 4) transform
    [m] or None (default layout); ``perturb`` (spread, seed) or None.
    """

    source: tuple[str, Any]
    name: str
    key: str
    q0: tuple[float, ...] | None
    v0: tuple[float, ...] | None
    base: np.ndarray | None
    perturb: tuple[float, int] | None
    locked_joints: Any
    parameterization: Literal["base", "full"]
    armature: float | tuple[float, ...] | None = None
    plane: Literal["horizontal", "vertical"] = "vertical"
    structural_zeros: tuple[str, ...] = ()
    #: the basis Gamma is written in (lagcons.models.basis.BASES): "structural" or "slotine_li"
    basis: str = "structural"
    #: issue 21: the frame a task-space law agrees on, a tool point to add first
    #: (name, parent frame, xyz [m], rpy [rad]), the formation offset (rad or m)
    frame: str | None = None
    tool: tuple[str, str, tuple[float, ...], tuple[float, ...]] | None = None
    offset: tuple[float, ...] | None = None


class _FleetOptions(TypedDict):
    """The ``Robot.from_urdf`` options every entry of ``[[robots]]`` passes."""

    gravity: tuple[float, float, float]
    parameterization: Literal["base", "full"]
    armature: float | tuple[float, ...] | None
    basis: str | None


@dataclass(frozen=True)
class Push:
    """An external torque [N m] on robot ``robot`` (0-based) for ``start <= t < stop`` [s]."""

    robot: int
    start: float
    stop: float
    torque: tuple[float, ...]


class BuiltScenario(NamedTuple):
    """What :meth:`Scenario.build` returns: ``simulate(robots, controller, topology, **kwargs)``."""

    robots: list[Robot]
    controller: Controller
    topology: Topology
    simulate_kwargs: dict[str, Any]
    base_placements: np.ndarray | None


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario file (see the module docstring for the format).

    Times in s; ``gravity`` [m/s^2] shape (3,); ``delays`` None, a scalar, an
    (n, n) nested list [s], a delay model or ``{(i, j): T or model}``
    (:mod:`.network_keys`); ``graphs`` the possible graphs (``Digraph``);
    ``controller`` the ``[controller]`` table, validated, with ``kind`` and
    every default filled in (``{"kind": "pd", "Kp": 50.0, "Kd": 20.0, "gravity": "exact"}``).
    """

    path: Path
    name: str
    description: str
    t_final: float
    dt: float
    record_every: int
    step_check: str
    gravity: tuple[float, float, float]
    delays: Any
    controller: Mapping[str, Any]
    robots: tuple[RobotSpec, ...]
    kind: str
    graphs: tuple[Any, ...]
    topology_options: Mapping[str, Any] = field(default_factory=dict)
    pushes: tuple[Push, ...] = ()
    text: str = ""
    #: the step-doubling check (:mod:`lagcons.sim.step_check`): False (off), True (the
    #: whole run again at dt/2) or a window [s] (only [0, window] at dt/2)
    check_step: bool | float = False
    #: sampled, lossy communication (``[communication]``; None: continuous)
    communication: Communication | None = None
    #: sampled-data control: tau held over each period [s] (None: continuous)
    control_period: float | None = None
    #: values set after the file was read (``{"t_final": 0.5}`` from ``--t-final``)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    #: the ``[leader]`` table, validated (issue 21), or None
    leader: Mapping[str, Any] | None = None

    @property
    def n_robots(self) -> int:
        """Number of robots n (copies counted)."""
        return len(self.robots)

    def with_t_final(self, t_final: float) -> Scenario:
        """The same scenario with another horizon [s] (> 0), recorded in :attr:`overrides`."""
        t = _positive_number(t_final, str(self.path), "t_final")
        if self.dt > t:
            raise self._error(
                f"t_final = {t:g} s is shorter than dt = {self.dt:g} s",
                "t_final",
                t,
                f">= {self.dt:g}",
            )
        problem = _counts_problem(
            t, self.dt, self.record_every, self.n_robots, self.kind, self.topology_options
        )
        if problem is not None:
            message, key, value, valid = problem
            raise self._error(message, key, value, valid)
        return dataclasses.replace(self, t_final=t, overrides={**self.overrides, "t_final": t})

    def record_text(self) -> str:
        """The TOML text of the scenario as it runs, for the record beside a run.

        The file's text, with the :attr:`overrides` applied and relative ``urdf``
        paths made absolute (so that the record, read from anywhere, loads the same
        robots); a comment on top says what changed. Comments and layout are kept
        where the values can be edited in place. Reading it gives this scenario.
        """
        document = tomllib.loads(self.text)
        changes: dict[tuple[str | int, ...], Any] = {
            (key,): value for key, value in self.overrides.items()
        }
        resolved = {spec.key: spec.source[1] for spec in self.robots if spec.source[0] == "urdf"}
        for k, raw in enumerate(document["robots"]):
            urdf = raw.get("urdf")
            if isinstance(urdf, str) and not Path(urdf).is_absolute():
                changes[("robots", k, "urdf")] = str(resolved[f"robots[{k}]"])
        if not changes:
            return self.text
        text, kept = _toml.edited(self.text, changes)
        notes = [
            f"# lagcons: the scenario {self.name!r} as it ran, from {str(self.path)!r}",
            *(
                f"#   {key} = {_toml.literal(value)} (from the command line)"
                for key, value in self.overrides.items()
            ),
        ]
        if any(path[0] == "robots" for path in changes):
            notes.append("#   relative urdf paths made absolute")
        if not kept:
            notes.append("#   (rewritten: the file's comments and layout are not kept)")
        return "\n".join(notes) + "\n" + text

    def _error(self, message: str, key: str | None, value: Any, valid: Any) -> ScenarioError:
        return ScenarioError(message, file=str(self.path), key=key, value=value, valid=valid)

    def build_topology(self) -> Topology:
        """The topology (``FixedTopology``, ``SwitchingTopology`` or ``RandomSwitching``),
        with the ``[leader]``'s vertex n appended when the file has one."""
        from ..network.topology import FixedTopology, RandomSwitching, SwitchingTopology

        opts = self.topology_options
        try:
            if self.kind == "fixed":
                topology: Topology = FixedTopology(self.graphs[0])
            elif self.kind == "schedule":
                topology = SwitchingTopology(self.graphs, opts["switch_times"], opts["sequence"])
            else:
                dwell = opts.get("dwell")
                topology = RandomSwitching(
                    self.graphs,
                    period=opts.get("period", 0.05),
                    seed=opts.get("seed", 0),
                    dwell=None if dwell is None else tuple(dwell),
                )
        except LagconsError as exc:
            key = f"topology.{exc.argument}" if exc.argument else "topology"
            raise self._error(exc.message, key, exc.value, exc.valid) from exc
        return self._leader_vertex(topology)

    def _switching_key(self) -> str:
        """The key that sets how often the topology switches."""
        if self.kind == "schedule":
            return "topology.switch_times"
        return "topology.dwell" if "dwell" in self.topology_options else "topology.period"

    def build_robots(self) -> list[Robot]:
        """Load the fleet (``lagcons.Robot``), in file order, copies expanded.

        An error names the key at fault: ``robots[k].locked_joints``,
        ``robots[k].armature``, ``robots[k].perturb``, ``gravity``, or the
        source key (``paper_arm``, ``example``, ``urdf``) for the model itself.
        """
        from ..models.paper_arms import HORIZONTAL_STRUCTURAL_ZEROS, paper_arm_paths
        from ..models.robot import Robot

        robots = []
        for spec in self.robots:
            kind, what = spec.source
            common: _FleetOptions = {
                "gravity": self.gravity,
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
                    key, value = "gravity", list(self.gravity)
                elif exc.argument in ("locked_joints", "armature", "structural_zeros", "basis"):
                    key, value = f"{spec.key}.{exc.argument}", getattr(spec, exc.argument)
                else:  # the model itself (file, example name, mimic joints, inertias...)
                    key, value = f"{spec.key}.{kind}", what
                raise self._error(exc.message, key, value, exc.valid) from exc
            if spec.perturb is not None:
                spread, seed = spec.perturb
                try:
                    robot = robot.with_parameters_scaled(seed=seed, spread=spread)
                except LagconsError as exc:
                    key = f"{spec.key}.perturb"
                    raise self._error(exc.message, key, list(spec.perturb), exc.valid) from exc
            if spec.tool is not None:  # issue 21: a tool point for a task-space law
                name, parent, xyz, rpy = spec.tool
                try:
                    robot = robot.with_frame(name, parent, xyz, rpy=rpy)
                except LagconsError as exc:
                    raise self._error(exc.message, f"{spec.key}.tool", parent, exc.valid) from exc
            robots.append(robot)
        m0 = robots[0].dof
        mixed = self.controller["kind"] in TASK_KINDS  # task-space laws take any dofs
        for spec, robot in zip(self.robots, robots):
            if robot.dof != m0 and not mixed:
                raise self._error(
                    f"robot {spec.name!r} has {plural(robot.dof, 'joint')} but "
                    f"{self.robots[0].name!r} has {m0}: a fleet needs one dof (the task-space "
                    f"controller kinds, {', '.join(TASK_KINDS)}, take robots of any dof)",
                    spec.key,
                    robot.dof,
                    m0,
                )
            for name, vec in (("q0", spec.q0), ("v0", spec.v0)):
                if vec is not None and len(vec) != robot.dof:
                    raise self._error(
                        f"{plural(len(vec), 'value')} for a robot with "
                        f"{plural(robot.dof, 'joint')} ({', '.join(robot.joint_names)})",
                        f"{spec.key}.{name}",
                        list(vec),
                        plural(robot.dof, "number"),
                    )
        for k, push in enumerate(self.pushes):
            m_push = robots[push.robot].dof
            if len(push.torque) != m_push:
                raise self._error(
                    f"{plural(len(push.torque), 'torque')} for robot {push.robot} with "
                    f"{plural(m_push, 'joint')}",
                    f"pushes[{k}].torque",
                    list(push.torque),
                    f"{plural(m_push, 'number')} [N m]",
                )
        return robots

    def build_controller(self, robots: Sequence[Robot]) -> Controller:
        """The ``[controller]`` of the file for the plant ``robots``, bound to them.

        ``kind = "pd"`` with ``gravity = "nominal"`` compensates with the file's robots
        loaded without ``perturb``; ``"exact"`` with the plant robots themselves.
        """
        from ..control.dynamic_feedback import DynamicFeedbackConsensus
        from ..control.pd import PDConsensus
        from ..control.static_feedback import StaticFeedbackConsensus
        from ..models.basis import gains_in_base

        c = self.controller
        kind = c["kind"]
        if kind in ISSUE21_KINDS:
            return self._build_issue21_controller(robots)
        try:
            if kind == "pd":
                gravity_model = None
                if c["gravity"] == "exact":
                    gravity_model = list(robots)
                elif c["gravity"] == "nominal":
                    nominal = tuple(dataclasses.replace(s, perturb=None) for s in self.robots)
                    gravity_model = dataclasses.replace(self, robots=nominal).build_robots()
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
            key = f"controller.{exc.argument}" if exc.argument else "controller"
            if exc.argument == "gravity_model":
                key = "controller.gravity"
            raise self._error(exc.message, key, exc.value, exc.valid) from exc
        return controller

    def build(self) -> BuiltScenario:
        """Load the robots and make the controller, topology and ``simulate`` arguments.

        Returns ``(robots, controller, topology, simulate_kwargs, base_placements)``;
        ``lagcons.simulate(robots, controller, topology, **simulate_kwargs)`` runs it.
        ``base_placements`` is (n, 4, 4) [m], or None when no robot gives ``base``.
        """
        from ..sim.budget import check_switching

        robots = self.build_robots()
        topology = self.build_topology()
        controller = self.build_controller(robots)
        try:
            check_switching(topology, self.t_final, self.dt)
        except LagconsError as exc:
            raise self._error(exc.message, self._switching_key(), exc.value, exc.valid) from exc
        network = network_arguments(
            _Reader(str(self.path)),
            NetworkSettings(self.delays, self.communication, self.control_period),
            topology,
            self.dt,
        )
        m = max(r.dof for r in robots)  # robots of different dof: padded (lagcons.Fleet)
        q0, v0 = np.zeros((len(robots), m)), np.zeros((len(robots), m))
        for i, (spec, robot) in enumerate(zip(self.robots, robots)):
            for target, given in ((q0, spec.q0), (v0, spec.v0)):
                if given is not None:
                    target[i, : robot.dof] = given
        kwargs: dict[str, Any] = {
            "q0": q0,
            "v0": v0,
            "t_final": self.t_final,
            "dt": self.dt,
            **network,
            "record_every": self.record_every,
            "step_check": self.step_check,
            "external_torque": (
                _push_torque(self.pushes, [r.dof for r in robots]) if self.pushes else None
            ),
        }
        if self.controller["kind"] == "dynamic_feedback":
            kwargs["theta_hat0"] = None if self.controller["theta_hat0"] == "zeros" else "nominal"
        if all(s.base is None for s in self.robots):
            bases = None
        else:
            from ..models.placement import default_base_placements

            default = default_base_placements(robots)
            bases = np.array(
                [s.base if s.base is not None else default[i] for i, s in enumerate(self.robots)]
            )
        topology = self._with_leader(topology, kwargs, robots, bases)
        return BuiltScenario(robots, controller, topology, kwargs, bases)

    # -- leaders, formations, task space (issue 21) ----------------------------------------
    def _build_issue21_controller(self, robots: Sequence[Robot]) -> Controller:
        """The tracking and task-space kinds: their law, with the robots' frames and offsets."""
        from ..control.task_pd import TaskSpacePD
        from ..control.task_space import TaskSpaceDynamicFeedback
        from ..control.task_tracking import TaskSpaceTracking
        from ..control.tracking import DistributedTracking

        c = dict(self.controller)
        kind = c["kind"]
        offsets = None
        if any(spec.offset is not None for spec in self.robots):
            width = 3 if kind in TASK_KINDS else max(r.dof for r in robots)
            offsets = np.array(
                [spec.offset if spec.offset is not None else (0.0,) * width for spec in self.robots]
            )
        theta0 = None if c.get("theta_hat0", "zeros") == "zeros" else "nominal"
        frames = [spec.frame or c.get("frame") or "" for spec in self.robots]
        for spec, robot, frame in zip(self.robots, robots, frames):
            if kind in TASK_KINDS and not robot.model.existFrame(frame):
                available = [f.name for f in robot.model.frames][1:]
                raise self._error(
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
                gravity_model: Any = None
                if c["gravity"] == "exact":
                    gravity_model = list(robots)
                elif c["gravity"] == "nominal":
                    nominal = tuple(dataclasses.replace(s, perturb=None) for s in self.robots)
                    gravity_model = dataclasses.replace(self, robots=nominal).build_robots()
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
            key = f"controller.{exc.argument}" if exc.argument else "controller"
            if exc.argument == "gravity_model":
                key = "controller.gravity"
            raise self._error(exc.message, key, exc.value, exc.valid) from exc
        return law  # type: ignore[no-any-return]

    def _with_leader(
        self,
        topology: Topology,
        kwargs: dict[str, Any],
        robots: Sequence[Robot],
        bases: np.ndarray | None,
    ) -> Topology:
        """The topology with the ``[leader]``'s vertex and ``simulate``'s ``leader``; and the
        base placements a task-space law computes with (``base_placements``)."""
        if self.controller["kind"] in TASK_KINDS:
            from ..models.placement import default_base_placements

            kwargs["base_placements"] = (
                bases if bases is not None else default_base_placements(robots)
            )
        if self.leader is None:
            return topology
        from ..motions import MOTION_KINDS
        from ..network.leader import Leader

        lead = self.leader
        params = {k: lead[k] for k in _MOTION_PARAMS[lead["motion"]] if k in lead}
        try:
            motion = MOTION_KINDS[lead["motion"]](**params)
            kwargs["leader"] = Leader(motion, name=lead.get("name", "leader"))
        except LagconsError as exc:
            raise self._error(exc.message, "leader", exc.value, exc.valid) from exc
        return topology

    def _leader_vertex(self, topology: Topology) -> Topology:
        """``topology`` with the ``[leader]``'s vertex n and its receivers' edges (as is
        without a leader)."""
        if self.leader is None:
            return topology
        from ..network.leader import with_leader

        lead = self.leader
        try:
            return with_leader(  # type: ignore[no-any-return]
                topology,
                lead["receivers"],
                weight=lead.get("weight", 1.0),
                graphs=lead.get("graphs"),
            )
        except LagconsError as exc:
            raise self._error(exc.message, "leader.receivers", exc.value, exc.valid) from exc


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


# ----------------------------------------------------------------------------
# reading and validating
# ----------------------------------------------------------------------------


class _Reader:
    """Validation helpers that raise ScenarioError naming the file and the key."""

    def __init__(self, file: str) -> None:
        self.file = file

    def error(
        self, message: str, key: str | None, value: Any = None, valid: Any = None
    ) -> NoReturn:
        raise ScenarioError(message, file=self.file, key=key, value=value, valid=valid)

    def table(self, value: Any, key: str, allowed: Sequence[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.error(f"{value!r} is not a table", key, value, "a TOML table")
        for k in value:
            if k not in allowed:
                near = difflib.get_close_matches(k, allowed, n=1, cutoff=0.5)
                hint = f"; did you mean '{near[0]}'?" if near else ""
                where = f"{key}.{k}" if key else k
                self.error(
                    f"unknown key '{k}'{hint} (valid keys: {', '.join(allowed)})",
                    where,
                    k,
                    list(allowed),
                )
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, str):
            try:
                return _angle_expression(value)
            except ValueError:
                self.error(
                    f"{value!r} is not a number nor an expression such as '-2*pi/3'",
                    key,
                    value,
                    "a number, or a string of numbers, pi, + - * / and parentheses",
                )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.error(f"{value!r} is not a number", key, value, "a number")
        x = float(value)
        if not math.isfinite(x):
            self.error(f"{value!r} is not finite", key, value, "a finite number")
        return x

    def positive(self, value: Any, key: str) -> float:
        x = self.number(value, key)
        if x <= 0:
            self.error(f"{value!r} is not > 0", key, value, "a number > 0")
        return x

    def integer(self, value: Any, key: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.error(f"{value!r} is not an integer >= {minimum}", key, value, f">= {minimum}")
        return int(value)

    def vector(self, value: Any, key: str, size: int | None = None) -> tuple[float, ...]:
        if not isinstance(value, list):
            self.error(f"{value!r} is not a list of numbers", key, value, "a list of numbers")
        out = tuple(self.number(x, f"{key}[{k}]") for k, x in enumerate(value))
        if size is not None and len(out) != size:
            self.error(f"{plural(len(out), 'number')} given", key, value, f"{size} numbers")
        return out

    def matrix(self, value: Any, key: str) -> list[list[float]]:
        if not isinstance(value, list) or not value:
            self.error(f"{value!r} is not a list of rows", key, value, "a list of rows")
        rows = [list(self.vector(r, f"{key}[{k}]")) for k, r in enumerate(value)]
        if len({len(r) for r in rows}) != 1:
            self.error("rows of different lengths", key, value, "rows of one length")
        return rows

    def choice(self, value: Any, key: str, valid: Sequence[str]) -> str:
        if value not in valid:
            near = difflib.get_close_matches(str(value), valid, n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            self.error(
                f"{value!r} is not one of {', '.join(map(repr, valid))}{hint}",
                key,
                value,
                list(valid),
            )
        return str(value)

    def gain(self, value: Any, key: str) -> Any:
        """A scalar, a matrix, or a list of scalars/matrices (one per robot)."""
        if isinstance(value, list) and value and isinstance(value[0], list):
            if value[0] and isinstance(value[0][0], list):
                return [np.array(self.matrix(g, f"{key}[{k}]")) for k, g in enumerate(value)]
            return np.array(self.matrix(value, key))
        if isinstance(value, list):
            return [self.positive(g, f"{key}[{k}]") for k, g in enumerate(value)]
        return self.positive(value, key)


_ALLOWED_NODES = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.USub,
    ast.UAdd,
    ast.Constant,
    ast.Name,
    ast.Load,
)


def _angle_expression(text: str) -> float:
    """Evaluate numbers, ``pi``, + - * / and parentheses (``"-2*pi/3"``); ValueError otherwise."""
    if len(text) > 200:  # an angle, not a program: also keeps ast and eval shallow
        raise ValueError(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError):
        raise ValueError(text) from None
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise ValueError(text)
        if isinstance(node, ast.Name) and node.id != "pi":
            raise ValueError(text)
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, (int, float))
        ):
            raise ValueError(text)
    try:
        value = float(eval(compile(tree, "<angle>", "eval"), {"__builtins__": {}}, {"pi": math.pi}))
    except ZeroDivisionError:
        raise ValueError(text) from None
    if not math.isfinite(value):
        raise ValueError(text)
    return value


def _positive_number(value: Any, file: str, key: str) -> float:
    return _Reader(file).positive(value, key)


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), URDF's convention."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def load_scenario(path: str | os.PathLike[str], *, base_dir: str | Path | None = None) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path:
        The ``.toml`` file.
    base_dir:
        Folder against which relative ``urdf`` paths are resolved (default:
        the file's folder; ``lagcons play`` uses it for a copied scenario).

    Raises
    ------
    ScenarioError
        For a missing, unreadable, non-UTF-8 or malformed file (or a directory),
        an unknown key (the nearest valid key is suggested), a bad value or a
        missing URDF; the message names the file, the key and the value.
    """
    p = Path(path)
    text, doc = read_toml(p, _Reader(str(p)))
    return _parse(doc, p, Path(base_dir) if base_dir is not None else p.parent, text)


def read_scenario_document(path: str | os.PathLike[str]) -> tuple[dict[str, Any], str]:
    """The TOML document of a scenario file, unvalidated, and its text (studies edit it).

    Raises :class:`~lagcons.errors.ScenarioError` as :func:`load_scenario` does for
    a missing, unreadable or malformed file.
    """
    scenario = load_scenario(path)  # the same checks, and the file itself must be valid
    return tomllib.loads(scenario.text), scenario.text


def parse_scenario_document(
    doc: dict[str, Any], path: str | os.PathLike[str], *, base_dir: str | Path | None = None
) -> Scenario:
    """Validate a scenario given as a TOML document (a dict), as if read from ``path``.

    Errors name ``path`` and the key, as :func:`load_scenario`'s do; relative
    ``urdf`` paths are resolved against ``base_dir`` (default: ``path``'s folder).
    """
    p = Path(path)
    return _parse(doc, p, Path(base_dir) if base_dir is not None else p.parent, None)


def _parse(doc: dict[str, Any], path: Path, base_dir: Path, text: str | None) -> Scenario:
    """Validate ``doc`` (read from ``path``; its TOML ``text``, or None: written from it)."""
    r = _Reader(str(path))
    r.table(doc, "", _TOP_KEYS)
    for key in ("t_final", "dt", "controller", "robots", "topology"):
        if key not in doc:
            r.error("required key is missing", key, None, "see lagcons.scenario's docstring")
    t_final = r.positive(doc["t_final"], "t_final")
    dt = r.positive(doc["dt"], "dt")
    if dt > t_final:
        r.error(f"dt = {dt} s is longer than t_final = {t_final} s", "dt", dt, f"<= {t_final}")
    record_every = r.integer(doc.get("record_every", 1), "record_every", 1)
    step_check = r.choice(doc.get("step_check", "error"), "step_check", ("error", "warn", "off"))
    gravity = r.vector(doc.get("gravity", [0.0, 0.0, -9.81]), "gravity", 3)
    name = doc.get("name", path.stem)
    description = doc.get("description", "")
    for key, v in (("name", name), ("description", description)):
        if not isinstance(v, str):
            r.error(f"{v!r} is not a string", key, v, "a string")
    bad_name = name_message(name, given="name" in doc)
    if bad_name is not None:
        r.error(bad_name, "name", name, NAME_RULE)

    controller = _parse_controller(r, doc["controller"])

    robots = _parse_robots(r, doc["robots"], base_dir)
    n = len(robots)
    kind, graphs, options = _parse_topology(r, doc["topology"], n)
    leader = _parse_leader(r, doc.get("leader"), n, len(graphs), controller["kind"])
    _check_issue21_robots(r, robots, controller)
    n_vertices = n + (leader is not None)  # the leader is vertex n of the delays too
    problem = _counts_problem(t_final, dt, record_every, n, kind, options)
    if problem is not None:
        r.error(*problem)

    network = parse_network(r, doc, n_vertices, leader=leader is not None)

    pushes = []
    raw_pushes = doc.get("pushes", [])
    if not isinstance(raw_pushes, list):
        r.error("pushes must be an array of tables [[pushes]]", "pushes", raw_pushes, "[[pushes]]")
    if len(raw_pushes) > MAX_PUSHES:
        r.error(
            f"{len(raw_pushes):,} pushes, more than MAX_PUSHES = {MAX_PUSHES:,}",
            "pushes",
            len(raw_pushes),
            f"at most {MAX_PUSHES:,} [[pushes]]",
        )
    for k, raw in enumerate(raw_pushes):
        key = f"pushes[{k}]"
        t = r.table(raw, key, _PUSH_KEYS)
        for req in _PUSH_KEYS:
            if req not in t:
                r.error("required key is missing", f"{key}.{req}", None, list(_PUSH_KEYS))
        robot = r.integer(t["robot"], f"{key}.robot", 0)
        if robot >= n:
            r.error(f"robot {robot} does not exist", f"{key}.robot", robot, f"0..{n - 1}")
        start = r.number(t["start"], f"{key}.start")
        stop = r.number(t["stop"], f"{key}.stop")
        if not 0 <= start < stop:
            r.error(f"start = {start} s, stop = {stop} s", f"{key}.stop", stop, "0 <= start < stop")
        pushes.append(Push(robot, start, stop, r.vector(t["torque"], f"{key}.torque")))

    return Scenario(
        path=path,
        name=name,
        description=description,
        t_final=t_final,
        dt=dt,
        record_every=record_every,
        step_check=step_check,
        gravity=gravity,  # type: ignore[arg-type]
        delays=network.delays,
        communication=network.communication,
        control_period=network.control_period,
        controller=controller,
        robots=tuple(robots),
        kind=kind,
        graphs=graphs,
        topology_options=options,
        pushes=tuple(pushes),
        text=text if text is not None else _toml.dumps(doc),
        leader=leader,
        check_step=_parse_check_step(r, doc.get("check_step", False)),
    )


def _parse_check_step(r: _Reader, value: Any) -> bool | float:
    """``check_step``: true, false, or a window [s] > 0."""
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and math.isfinite(value) and value > 0:
        return float(value)
    r.error(
        f"{value!r} is not true, false or a window > 0 [s]",
        "check_step",
        value,
        "true (the whole run at dt/2), false, or a window [s] > 0",
    )


def _parse_controller(r: _Reader, raw: Any) -> dict[str, Any]:
    """The ``[controller]`` table: its kind's keys, validated, defaults filled in."""
    if not isinstance(raw, dict):
        r.error(f"{raw!r} is not a table", "controller", raw, "a TOML table")
    kind = r.choice(raw.get("kind", "dynamic_feedback"), "controller.kind", list(_CONTROLLER_KEYS))
    ctrl = r.table(raw, "controller", _CONTROLLER_KEYS[kind])
    if kind in ISSUE21_KINDS:
        return _parse_issue21_controller(r, ctrl, kind)
    out: dict[str, Any] = {"kind": kind}
    if kind == "pd":
        for key in ("Kp", "Kd"):
            if key not in ctrl:
                r.error("required key is missing", f"controller.{key}", None, "a positive gain")
            out[key] = r.gain(ctrl[key], f"controller.{key}")
        out["gravity"] = r.choice(
            ctrl.get("gravity", "none"), "controller.gravity", ("none", "nominal", "exact")
        )
        return out
    for key in ("alpha", "K", "Gamma"):
        if key not in ctrl:
            r.error("required key is missing", f"controller.{key}", None, "a positive gain")
    out["alpha"] = r.positive(ctrl["alpha"], "controller.alpha")
    out["K"] = r.gain(ctrl["K"], "controller.K")
    out["Gamma"] = r.gain(ctrl["Gamma"], "controller.Gamma")
    out["theta_hat0"] = r.choice(
        ctrl.get("theta_hat0", "zeros"), "controller.theta_hat0", ("zeros", "nominal")
    )
    return out


def _parse_robots(r: _Reader, raw: Any, base_dir: Path) -> list[RobotSpec]:
    from ..models.example_robots import EXAMPLE_ROBOTS
    from ..models.paper_arms import N_PAPER_ARMS

    if not isinstance(raw, list) or not raw:
        r.error(
            "robots must be a non-empty array of tables [[robots]]", "robots", raw, "[[robots]]"
        )
    out: list[RobotSpec] = []
    if len(raw) > MAX_ROBOTS:
        r.error(
            f"{len(raw):,} [[robots]] tables, more than MAX_ROBOTS = {MAX_ROBOTS:,}",
            "robots",
            len(raw),
            f"at most {MAX_ROBOTS:,} robots",
        )
    for k, item in enumerate(raw):
        key = f"robots[{k}]"
        t = r.table(item, key, _ROBOT_KEYS)
        sources = [s for s in ("paper_arm", "example", "urdf") if s in t]
        if len(sources) != 1:
            r.error(
                f"give exactly one of paper_arm, example, urdf (got {sources or 'none'})",
                key,
                sources,
                ["paper_arm", "example", "urdf"],
            )
        kind = sources[0]
        what: Any = t[kind]
        if kind == "paper_arm":
            what = r.integer(what, f"{key}.paper_arm", 0)
            if what >= N_PAPER_ARMS:
                r.error(
                    f"there are {N_PAPER_ARMS} paper arms",
                    f"{key}.paper_arm",
                    what,
                    f"0..{N_PAPER_ARMS - 1}",
                )
            default_name = f"arm{what}"
        elif kind == "example":
            if what not in EXAMPLE_ROBOTS:
                r.choice(what, f"{key}.example", tuple(EXAMPLE_ROBOTS))
            default_name = what
        else:
            if not isinstance(what, str):
                r.error(f"{what!r} is not a path", f"{key}.urdf", what, "a path to a .urdf")
            full = (base_dir / what).resolve()
            if full.is_dir():
                r.error(
                    f"{str(full)!r} is a directory, not a URDF file",
                    f"{key}.urdf",
                    what,
                    "a path to an existing .urdf, relative to the scenario file",
                )
            if not full.is_file():
                r.error(
                    f"no URDF file at {str(full)!r}",
                    f"{key}.urdf",
                    what,
                    "a path to an existing .urdf, relative to the scenario file",
                )
            what = full
            default_name = full.stem
        name = t.get("name", default_name)
        if not isinstance(name, str):
            r.error(f"{name!r} is not a string", f"{key}.name", name, "a string")
        count = r.integer(t.get("count", 1), f"{key}.count", 1)
        if len(out) + count > MAX_ROBOTS:
            r.error(
                f"count = {count:,} makes a fleet of {len(out) + count:,} robots, more than "
                f"MAX_ROBOTS = {MAX_ROBOTS:,}",
                f"{key}.count",
                count,
                f"at most {MAX_ROBOTS - len(out):,} more robots",
            )

        q0s = _per_copy(r, t, key, "q0", count)
        v0s = _per_copy(r, t, key, "v0", count)
        base = None
        if "base" in t:
            b = r.table(t["base"], f"{key}.base", _BASE_KEYS)
            base = np.eye(4)
            base[:3, 3] = r.vector(b.get("xyz", [0.0, 0.0, 0.0]), f"{key}.base.xyz", 3)
            base[:3, :3] = _rpy_matrix(
                r.vector(b.get("rpy", [0.0, 0.0, 0.0]), f"{key}.base.rpy", 3)
            )
        spacing = np.array(r.vector(t.get("spacing", [0.0, 0.0, 0.0]), f"{key}.spacing", 3))
        if "spacing" in t and base is None:
            base = np.eye(4)
        perturb = None
        if "perturb" in t:
            pt = r.table(t["perturb"], f"{key}.perturb", _PERTURB_KEYS)
            spread = r.number(pt.get("spread", 0.1), f"{key}.perturb.spread")
            if not 0 <= spread < 1:
                r.error("spread must be in [0, 1)", f"{key}.perturb.spread", spread, "[0, 1)")
            perturb = (spread, r.integer(pt.get("seed", 0), f"{key}.perturb.seed", 0))
        locked = t.get("locked_joints")
        if locked is not None:
            if isinstance(locked, dict):
                locked = {
                    str(j): r.number(x, f"{key}.locked_joints.{j}") for j, x in locked.items()
                }
            elif not (isinstance(locked, list) and all(isinstance(j, str) for j in locked)):
                r.error(
                    f"{locked!r} is not a list of joint names nor a table",
                    f"{key}.locked_joints",
                    locked,
                    "a list of joint names, or a table name -> position",
                )
        # choice() returns only one of the valid values
        param = cast(
            Literal["base", "full"],
            r.choice(
                t.get("parameterization", "base"), f"{key}.parameterization", ("base", "full")
            ),
        )
        armature: float | tuple[float, ...] | None = None
        if "armature" in t:
            a = t["armature"]
            akey = f"{key}.armature"
            armature = r.vector(a, akey) if isinstance(a, list) else r.number(a, akey)
            if min(np.atleast_1d(armature)) < 0:
                r.error(f"{a!r} has a negative entry", akey, a, "rotor inertias >= 0 [kg m^2]")
        plane = cast(
            Literal["horizontal", "vertical"],
            r.choice(t.get("plane", "vertical"), f"{key}.plane", ("horizontal", "vertical")),
        )
        if "plane" in t and kind != "paper_arm":
            r.error(
                "plane chooses the form of a paper arm; this entry is not a paper_arm",
                f"{key}.plane",
                t["plane"],
                "plane only with paper_arm",
            )
        zeros = t.get("structural_zeros", [])
        if not (isinstance(zeros, list) and all(isinstance(z, str) for z in zeros)):
            r.error(
                f"{zeros!r} is not a list of parameter names",
                f"{key}.structural_zeros",
                zeros,
                'a list of full parameter names, e.g. ["link2.mcy"]',
            )
        frame, tool, offset = _parse_robot_task_keys(r, t, key)
        for c in range(count):
            placement = None
            if base is not None:
                placement = base.copy()
                placement[:3, 3] += c * spacing
                placement.setflags(write=False)
            out.append(
                RobotSpec(
                    source=(kind, what),
                    name=name if count == 1 else f"{name}-{c}",
                    key=key,
                    q0=q0s[c],
                    v0=v0s[c],
                    base=placement,
                    perturb=None if perturb is None else (perturb[0], perturb[1] + c),
                    locked_joints=locked,
                    parameterization=param,
                    armature=armature,
                    plane=plane,
                    structural_zeros=tuple(zeros),
                    basis=_basis_name(r, t, key),
                    frame=frame,
                    tool=tool,
                    offset=offset,
                )
            )
    return out


def _basis_name(r: _Reader, t: dict[str, Any], key: str) -> str:
    """``basis``: a name of lagcons.models.basis.BASES (checked against the robot on build)."""
    from ..models.basis import BASES

    return r.choice(t.get("basis", "structural"), f"{key}.basis", list(BASES))


def _per_copy(
    r: _Reader, t: dict[str, Any], key: str, vkey: str, count: int
) -> list[tuple[float, ...] | None]:
    """``t[vkey]`` for each of ``count`` copies: one list for all, or one list per copy."""
    if vkey not in t:
        return [None] * count
    v = t[vkey]
    if count > 1 and isinstance(v, list) and v and isinstance(v[0], list):
        if len(v) != count:
            r.error(
                f"{plural(len(v), 'list')} for count = {count} copies",
                f"{key}.{vkey}",
                v,
                f"one list, or {count} lists",
            )
        return [r.vector(x, f"{key}.{vkey}[{c}]") for c, x in enumerate(v)]
    return [r.vector(v, f"{key}.{vkey}")] * count


def _parse_topology(r: _Reader, raw: Any, n: int) -> tuple[str, tuple[Any, ...], dict[str, Any]]:
    from ..network.graph import Digraph, paper_graphs

    t = r.table(raw, "topology", _TOPOLOGY_KEYS)
    kind = r.choice(t.get("kind", "random"), "topology.kind", _KINDS)
    paper = t.get("paper", False)
    if not isinstance(paper, bool):
        r.error(f"{paper!r} is not true or false", "topology.paper", paper, "true or false")
    if paper == ("graphs" in t):
        r.error(
            "give either paper = true or [[topology.graphs]]",
            "topology.graphs",
            t.get("graphs"),
            "one of the two",
        )
    if paper:
        graphs: tuple[Any, ...] = paper_graphs()
        if n != graphs[0].n:
            r.error(
                f"the paper graphs have {graphs[0].n} vertices but the fleet has "
                f"{plural(n, 'robot')}",
                "topology.paper",
                paper,
                "a fleet of 6 robots, or your own [[topology.graphs]]",
            )
    else:
        raw_graphs = t["graphs"]
        if not isinstance(raw_graphs, list) or not raw_graphs:
            r.error("graphs must be [[topology.graphs]] tables", "topology.graphs", raw_graphs, "")
        most = min(MAX_GRAPHS, MAX_GRAPH_ENTRIES // max(n * n, 1))
        if len(raw_graphs) > most:
            r.error(
                f"{len(raw_graphs):,} graphs of {plural(n, 'robot')}, more than lagcons holds "
                f"(MAX_GRAPHS = {MAX_GRAPHS:,}, MAX_GRAPH_ENTRIES = {MAX_GRAPH_ENTRIES:.0e})",
                "topology.graphs",
                len(raw_graphs),
                f"at most {most:,} graphs",
            )
        gs = []
        for k, g in enumerate(raw_graphs):
            key = f"topology.graphs[{k}]"
            gt = r.table(g, key, _GRAPH_KEYS)
            try:
                if "adjacency" in gt:
                    if "edges" in gt or "weights" in gt:
                        r.error("give adjacency or edges, not both", key, None, "one of the two")
                    adj = r.matrix(gt["adjacency"], f"{key}.adjacency")
                    if len(adj) != n or len(adj[0]) != n:
                        r.error(
                            f"a {len(adj)} x {len(adj[0])} matrix for {plural(n, 'robot')}",
                            f"{key}.adjacency",
                            adj,
                            f"{n} x {n}",
                        )
                    gs.append(Digraph(np.array(adj)))
                elif "edges" in gt:
                    edges = gt["edges"]
                    if not isinstance(edges, list):
                        r.error("edges must be a list of [i, j]", f"{key}.edges", edges, "[[i, j]]")
                    w = gt.get("weights", 1.0)
                    weights = r.vector(w, f"{key}.weights") if isinstance(w, list) else w
                    gs.append(Digraph.from_edges(n, [tuple(e) for e in edges], weights))
                else:
                    r.error("a graph needs edges or adjacency", key, gt, "edges or adjacency")
            except (LagconsError, TypeError) as exc:
                if isinstance(exc, ScenarioError):
                    raise
                msg = exc.message if isinstance(exc, LagconsError) else str(exc)
                r.error(msg, key, gt, getattr(exc, "valid", None))
        graphs = tuple(gs)
    options: dict[str, Any] = {}
    if kind == "fixed":
        if len(graphs) != 1:
            r.error(
                f"a fixed topology has one graph, {len(graphs)} given",
                "topology.graphs",
                len(graphs),
                "one [[topology.graphs]]",
            )
        extra = [k for k in ("period", "dwell", "seed", "switch_times", "sequence") if k in t]
    elif kind == "schedule":
        for req in ("switch_times", "sequence"):
            if req not in t:
                r.error("required for kind = 'schedule'", f"topology.{req}", None, "a list")
        options["switch_times"] = list(r.vector(t["switch_times"], "topology.switch_times"))
        seq = t["sequence"]
        if not isinstance(seq, list):
            r.error(f"{seq!r} is not a list", "topology.sequence", seq, "graph indices")
        options["sequence"] = seq
        extra = [k for k in ("period", "dwell", "seed") if k in t]
    else:
        if "period" in t and "dwell" in t:
            r.error("give period or dwell, not both", "topology.dwell", t["dwell"], "one of them")
        if "period" in t:
            options["period"] = r.positive(t["period"], "topology.period")
        if "dwell" in t:
            options["dwell"] = r.vector(t["dwell"], "topology.dwell", 2)
        options["seed"] = r.integer(t.get("seed", 0), "topology.seed", 0)
        extra = [k for k in ("switch_times", "sequence") if k in t]
    if extra:
        r.error(f"not used by kind = '{kind}'", f"topology.{extra[0]}", t[extra[0]], "remove it")
    return kind, graphs, options


# ----------------------------------------------------------------------------
# leaders, formations, task space (issue 21): [leader], the tracking and task-space
# controller kinds, and the robots' frame, tool and offset keys
# ----------------------------------------------------------------------------

#: The controller kinds that agree on a frame's position (robots of any dof).
TASK_KINDS = ("task_dynamic_feedback", "task_tracking", "task_pd")
#: Every controller kind of issue 21.
ISSUE21_KINDS = ("distributed_tracking", *TASK_KINDS)
_ADAPTIVE_KEYS = ("kind", "alpha", "K", "Gamma", "theta_hat0")
_TASK_REFERENCE_KEYS = ("reference_gain", "null_space_damping", "pinv_threshold", "pinv_damping")
_CONTROLLER_KEYS.update(
    {
        "distributed_tracking": (*_ADAPTIVE_KEYS, "beta", "boundary_layer"),
        "task_dynamic_feedback": (*_ADAPTIVE_KEYS, "frame", *_TASK_REFERENCE_KEYS),
        "task_tracking": (
            *_ADAPTIVE_KEYS,
            "frame",
            "beta",
            "boundary_layer",
            *_TASK_REFERENCE_KEYS,
        ),
        "task_pd": ("kind", "Kp", "Kd", "gravity", "frame", "orientation", "Kr"),
    }
)
#: ``[leader] motion`` -> its parameters (:mod:`lagcons.motions`), the required ones first.
_MOTION_PARAMS = {
    "rest": ("position",),
    "constant_velocity": ("start", "velocity"),
    "sine": ("center", "amplitude", "period", "phase"),
    "smooth_step": ("start", "stop", "t0", "duration"),
    "circle": ("center", "radius", "period", "normal", "phase"),
    "samples": ("times", "positions"),
}
_MOTION_OPTIONAL = ("phase", "t0", "duration", "normal")
_LEADER_KEYS = (
    "name",
    "motion",
    "receivers",
    "weight",
    "graphs",
    *sorted({k for keys in _MOTION_PARAMS.values() for k in keys}),
)
_TOOL_KEYS = ("name", "parent", "xyz", "rpy")


def _parse_issue21_controller(r: _Reader, ctrl: dict[str, Any], kind: str) -> dict[str, Any]:
    """The tracking and task-space ``[controller]`` kinds, validated, defaults filled in."""
    out: dict[str, Any] = {"kind": kind}
    if kind == "task_pd":
        for key in ("Kp", "Kd"):
            if key not in ctrl:
                r.error("required key is missing", f"controller.{key}", None, "a positive gain")
            out[key] = r.gain(ctrl[key], f"controller.{key}")
        out["gravity"] = r.choice(
            ctrl.get("gravity", "none"), "controller.gravity", ("none", "nominal", "exact")
        )
        orientation = ctrl.get("orientation", False)
        if not isinstance(orientation, bool):
            r.error(
                f"{orientation!r} is not true or false",
                "controller.orientation",
                orientation,
                "true or false",
            )
        out["orientation"] = orientation
        if "Kr" in ctrl:
            out["Kr"] = r.gain(ctrl["Kr"], "controller.Kr")
        elif orientation:
            r.error(
                "orientation = true needs Kr [N m/rad]", "controller.Kr", None, "a positive gain"
            )
    else:
        for key in ("alpha", "K", "Gamma"):
            if key not in ctrl:
                r.error("required key is missing", f"controller.{key}", None, "a positive gain")
        out["alpha"] = r.positive(ctrl["alpha"], "controller.alpha")
        out["K"] = r.gain(ctrl["K"], "controller.K")
        gamma = ctrl["Gamma"]
        out["Gamma"] = 0.0 if gamma == 0 else r.gain(gamma, "controller.Gamma")
        out["theta_hat0"] = r.choice(
            ctrl.get("theta_hat0", "zeros"), "controller.theta_hat0", ("zeros", "nominal")
        )
        if kind != "task_dynamic_feedback":
            if "beta" not in ctrl:
                r.error(
                    "required key is missing: the sliding-mode gain, above the leader's "
                    "acceleration bound",
                    "controller.beta",
                    None,
                    "a number > 0",
                )
            out["beta"] = r.positive(ctrl["beta"], "controller.beta")
            layer = r.number(ctrl.get("boundary_layer", 0.0), "controller.boundary_layer")
            if layer < 0:
                r.error(f"{layer!r} is negative", "controller.boundary_layer", layer, ">= 0")
            out["boundary_layer"] = layer
        for key in _TASK_REFERENCE_KEYS:
            if key in ctrl:
                out[key] = r.positive(ctrl[key], f"controller.{key}")
    if kind in TASK_KINDS and "frame" in ctrl:
        if not isinstance(ctrl["frame"], str) or not ctrl["frame"]:
            r.error(
                f"{ctrl['frame']!r} is not a frame name",
                "controller.frame",
                ctrl["frame"],
                "a frame name",
            )
        out["frame"] = ctrl["frame"]
    return out


def _parse_robot_task_keys(
    r: _Reader, t: dict[str, Any], key: str
) -> tuple[
    str | None,
    tuple[str, str, tuple[float, ...], tuple[float, ...]] | None,
    tuple[float, ...] | None,
]:
    """A ``[[robots]]`` entry's ``frame``, ``tool`` and ``offset`` (issue 21)."""
    frame = t.get("frame")
    if frame is not None and (not isinstance(frame, str) or not frame):
        r.error(
            f"{frame!r} is not a frame name", f"{key}.frame", frame, "a frame name of the robot"
        )
    tool = None
    if "tool" in t:
        tt = r.table(t["tool"], f"{key}.tool", _TOOL_KEYS)
        if "parent" not in tt or not isinstance(tt["parent"], str):
            r.error(
                "a tool needs parent, the frame it is fixed to",
                f"{key}.tool.parent",
                tt.get("parent"),
                "a frame name",
            )
        name = tt.get("name", "tool")
        if not isinstance(name, str) or not name:
            r.error(f"{name!r} is not a frame name", f"{key}.tool.name", name, "a new frame name")
        xyz = r.vector(tt.get("xyz", [0.0, 0.0, 0.0]), f"{key}.tool.xyz", 3)
        rpy = r.vector(tt.get("rpy", [0.0, 0.0, 0.0]), f"{key}.tool.rpy", 3)
        tool = (name, tt["parent"], xyz, rpy)
        frame = frame or name
    offset = r.vector(t["offset"], f"{key}.offset") if "offset" in t else None
    return frame, tool, offset


def _check_issue21_robots(
    r: _Reader, robots: Sequence[RobotSpec], controller: Mapping[str, Any]
) -> None:
    """frame/offset only with the laws that read them; every robot of a task-space law has a
    frame; offsets of 3 numbers in task space."""
    kind = controller["kind"]
    for spec in robots:
        if spec.offset is not None and kind not in ISSUE21_KINDS:
            r.error(
                f"offset is read by the controller kinds {', '.join(ISSUE21_KINDS)}, not {kind!r}",
                f"{spec.key}.offset",
                list(spec.offset),
                "remove it, or choose one of those kinds",
            )
        if spec.frame is not None and kind not in TASK_KINDS and spec.tool is None:
            r.error(
                f"frame is read by the task-space controller kinds, not {kind!r}",
                f"{spec.key}.frame",
                spec.frame,
                ", ".join(TASK_KINDS),
            )
        if kind in TASK_KINDS:
            if spec.frame is None and "frame" not in controller:
                r.error(
                    "a task-space law needs the frame each robot agrees on: give frame (here or "
                    "in [controller]) or a tool",
                    f"{spec.key}.frame",
                    None,
                    "a frame name of the robot, e.g. tool0",
                )
            if spec.offset is not None and len(spec.offset) != 3:
                r.error(
                    f"{plural(len(spec.offset), 'number')} given: a task-space offset is a "
                    "position [m]",
                    f"{spec.key}.offset",
                    list(spec.offset),
                    "3 numbers (x, y, z) [m]",
                )


def _parse_leader(r: _Reader, raw: Any, n: int, n_graphs: int, kind: str) -> dict[str, Any] | None:
    """The ``[leader]`` table: its motion and parameters, its receivers, validated."""
    if raw is None:
        return None
    t = r.table(raw, "leader", _LEADER_KEYS)
    motion = r.choice(t.get("motion", "rest"), "leader.motion", list(_MOTION_PARAMS))
    allowed = _MOTION_PARAMS[motion]
    for k in t:
        if k in _LEADER_KEYS[5:] and k not in allowed:
            r.error(f"not a parameter of motion = {motion!r}", f"leader.{k}", t[k], list(allowed))
    out: dict[str, Any] = {"motion": motion, "name": t.get("name", "leader")}
    if not isinstance(out["name"], str) or not out["name"]:
        r.error(f"{out['name']!r} is not a name", "leader.name", out["name"], "a string")
    for k in allowed:
        if k not in t:
            if k not in _MOTION_OPTIONAL:
                r.error(f"required for motion = {motion!r}", f"leader.{k}", None, list(allowed))
            continue
        value = t[k]
        if k == "positions":
            out[k] = r.matrix(value, f"leader.{k}")
        elif isinstance(value, list):
            out[k] = list(r.vector(value, f"leader.{k}"))
        else:
            out[k] = r.number(value, f"leader.{k}")
    if "receivers" not in t:
        r.error(
            "required: the robots that hear the leader",
            "leader.receivers",
            None,
            f"indices 0..{n - 1}",
        )
    receivers = t["receivers"]
    if not isinstance(receivers, list) or not receivers:
        r.error(
            f"{receivers!r} is not a list of robots",
            "leader.receivers",
            receivers,
            f"indices 0..{n - 1}",
        )
    out["receivers"] = [r.integer(i, f"leader.receivers[{k}]", 0) for k, i in enumerate(receivers)]
    bad = [i for i in out["receivers"] if i >= n]
    if bad:
        r.error(f"robot {bad[0]} does not exist", "leader.receivers", receivers, f"0..{n - 1}")
    out["weight"] = r.positive(t.get("weight", 1.0), "leader.weight")
    if "graphs" in t:
        graphs = t["graphs"]
        if not isinstance(graphs, list) or not graphs:
            r.error(
                f"{graphs!r} is not a list of graph indices",
                "leader.graphs",
                graphs,
                f"0..{n_graphs - 1}",
            )
        out["graphs"] = [r.integer(g, f"leader.graphs[{k}]", 0) for k, g in enumerate(graphs)]
        if max(out["graphs"]) >= n_graphs:
            r.error(
                f"graph {max(out['graphs'])} does not exist",
                "leader.graphs",
                graphs,
                f"0..{n_graphs - 1}",
            )
    return out
