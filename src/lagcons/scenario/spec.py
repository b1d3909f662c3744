"""The parsed scenario: :class:`Scenario` (a validated file), :class:`RobotSpec` (one robot
of its fleet as written) and :class:`Push` (an external torque).

The file is read into these by :mod:`.parse`; :meth:`Scenario.build` and its parts load
the robots and make what :func:`lagcons.simulate` needs (the work is done in
:mod:`.build`). See :mod:`lagcons.scenario` for the format.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..errors import ScenarioError
from . import _toml
from . import build as _build
from .build import BuiltScenario
from .files import tomllib
from .reader import _positive_number
from .schema import _counts_problem

if TYPE_CHECKING:  # pragma: no cover
    from ..control.protocol import Controller
    from ..models.robot import Robot
    from ..network.communication import Communication
    from ..network.topology import Topology

__all__ = ["Scenario", "RobotSpec", "Push", "BuiltScenario"]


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


@dataclass(frozen=True)
class Push:
    """An external torque [N m] on robot ``robot`` (0-based) for ``start <= t < stop`` [s]."""

    robot: int
    start: float
    stop: float
    torque: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario file (see :mod:`lagcons.scenario` for the format).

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
        return _build.build_topology(self)

    def build_robots(self) -> list[Robot]:
        """Load the fleet (``lagcons.Robot``), in file order, copies expanded.

        An error names the key at fault: ``robots[k].locked_joints``,
        ``robots[k].armature``, ``robots[k].perturb``, ``gravity``, or the
        source key (``paper_arm``, ``example``, ``urdf``) for the model itself.
        """
        return _build.build_robots(self)

    def build_controller(self, robots: Sequence[Robot]) -> Controller:
        """The ``[controller]`` of the file for the plant ``robots``, bound to them.

        ``kind = "pd"`` with ``gravity = "nominal"`` compensates with the file's robots
        loaded without ``perturb``; ``"exact"`` with the plant robots themselves.
        """
        return _build.build_controller(self, robots)

    def build(self) -> BuiltScenario:
        """Load the robots and make the controller, topology and ``simulate`` arguments.

        Returns ``(robots, controller, topology, simulate_kwargs, base_placements)``;
        ``lagcons.simulate(robots, controller, topology, **simulate_kwargs)`` runs it.
        ``base_placements`` is (n, 4, 4) [m], or None when no robot gives ``base``.
        """
        return _build.build_scenario(self)
