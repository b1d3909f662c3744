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

if TYPE_CHECKING:  # pragma: no cover
    from ..control.protocol import Controller
    from ..models.robot import Robot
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
    "gravity",
    "delays",
    "controller",
    "robots",
    "topology",
    "pushes",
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
    from ..sim.simulator import MAX_RECORD_BYTES, MAX_STEPS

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


class _FleetOptions(TypedDict):
    """The ``Robot.from_urdf`` options every entry of ``[[robots]]`` passes."""

    gravity: tuple[float, float, float]
    parameterization: Literal["base", "full"]
    armature: float | tuple[float, ...] | None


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

    Times in s; ``gravity`` [m/s^2] shape (3,); ``delays`` None, a scalar or an
    (n, n) nested list [s]; ``graphs`` the possible graphs (``Digraph``);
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
    #: values set after the file was read (``{"t_final": 0.5}`` from ``--t-final``)
    overrides: Mapping[str, Any] = field(default_factory=dict)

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
        """The topology (``FixedTopology``, ``SwitchingTopology`` or ``RandomSwitching``)."""
        from ..network.topology import FixedTopology, RandomSwitching, SwitchingTopology

        opts = self.topology_options
        try:
            if self.kind == "fixed":
                return FixedTopology(self.graphs[0])
            if self.kind == "schedule":
                return SwitchingTopology(self.graphs, opts["switch_times"], opts["sequence"])
            dwell = opts.get("dwell")
            return RandomSwitching(
                self.graphs,
                period=opts.get("period", 0.05),
                seed=opts.get("seed", 0),
                dwell=None if dwell is None else tuple(dwell),
            )
        except LagconsError as exc:
            key = f"topology.{exc.argument}" if exc.argument else "topology"
            raise self._error(exc.message, key, exc.value, exc.valid) from exc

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
                elif exc.argument in ("locked_joints", "armature", "structural_zeros"):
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
            robots.append(robot)
        m0 = robots[0].dof
        for spec, robot in zip(self.robots, robots):
            if robot.dof != m0:
                raise self._error(
                    f"robot {spec.name!r} has {plural(robot.dof, 'joint')} but "
                    f"{self.robots[0].name!r} has {m0}: a fleet needs one dof",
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
            if len(push.torque) != m0:
                raise self._error(
                    f"{plural(len(push.torque), 'torque')} for robots with {plural(m0, 'joint')}",
                    f"pushes[{k}].torque",
                    list(push.torque),
                    f"{plural(m0, 'number')} [N m]",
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

        c = self.controller
        kind = c["kind"]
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
                controller = StaticFeedbackConsensus(c["alpha"], c["K"], c["Gamma"], theta0)
            else:
                controller = DynamicFeedbackConsensus(c["alpha"], c["K"], c["Gamma"])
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
        from ..network.delays import validate_delays
        from ..sim.simulator import _check_switching

        robots = self.build_robots()
        topology = self.build_topology()
        controller = self.build_controller(robots)
        try:
            _check_switching(topology, self.t_final, self.dt)
        except LagconsError as exc:
            raise self._error(exc.message, self._switching_key(), exc.value, exc.valid) from exc
        if self.delays is not None:
            try:
                delays = validate_delays(self.delays, topology)
            except LagconsError as exc:
                raise self._error(exc.message, "delays", exc.value, exc.valid) from exc
            positive = delays[delays > 0]
            if positive.size and positive.min() < self.dt * (1 - 1e-9):
                raise self._error(
                    f"the smallest positive delay ({positive.min():g} s) is shorter than "
                    f"dt = {self.dt:g} s: delays must be 0 or >= dt",
                    "delays",
                    float(positive.min()),
                    f"delays of 0 or >= {self.dt:g} s (or dt <= {positive.min():g} s)",
                )
        m = robots[0].dof
        q0 = np.array([s.q0 if s.q0 is not None else np.zeros(m) for s in self.robots], float)
        v0 = np.array([s.v0 if s.v0 is not None else np.zeros(m) for s in self.robots], float)
        kwargs: dict[str, Any] = {
            "q0": q0,
            "v0": v0,
            "t_final": self.t_final,
            "dt": self.dt,
            "delays": self.delays,
            "record_every": self.record_every,
            "step_check": self.step_check,
            "external_torque": _push_torque(self.pushes, m) if self.pushes else None,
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
        return BuiltScenario(robots, controller, topology, kwargs, bases)


def _push_torque(pushes: Sequence[Push], m: int) -> Callable[..., np.ndarray]:
    """The ``external_torque(t, i, q, v)`` of the pushes: their sum on robot i at time t."""
    table = [(p.robot, p.start, p.stop, np.array(p.torque, dtype=float)) for p in pushes]
    zero = np.zeros(m)

    def external_torque(t: float, i: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        out = zero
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
    problem = _counts_problem(t_final, dt, record_every, n, kind, options)
    if problem is not None:
        r.error(*problem)

    delays: Any = None
    if "delays" in doc:
        d = doc["delays"]
        if isinstance(d, list):
            delays = r.matrix(d, "delays")
            if len(delays) != n or len(delays[0]) != n:
                r.error(
                    f"a {len(delays)} x {len(delays[0])} matrix for {plural(n, 'robot')}",
                    "delays",
                    d,
                    f"an {n} x {n} matrix",
                )
            if any(x < 0 for row in delays for x in row):
                r.error("negative delay", "delays", d, "delays >= 0 [s]")
        else:
            delays = r.number(d, "delays")
            if delays < 0:
                r.error(f"{d!r} is negative", "delays", d, "delays >= 0 [s]")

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
        delays=delays,
        controller=controller,
        robots=tuple(robots),
        kind=kind,
        graphs=graphs,
        topology_options=options,
        pushes=tuple(pushes),
        text=text if text is not None else _toml.dumps(doc),
    )


def _parse_controller(r: _Reader, raw: Any) -> dict[str, Any]:
    """The ``[controller]`` table: its kind's keys, validated, defaults filled in."""
    if not isinstance(raw, dict):
        r.error(f"{raw!r} is not a table", "controller", raw, "a TOML table")
    kind = r.choice(raw.get("kind", "dynamic_feedback"), "controller.kind", list(_CONTROLLER_KEYS))
    ctrl = r.table(raw, "controller", _CONTROLLER_KEYS[kind])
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
                )
            )
    return out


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
