"""Reading and validating scenario files (see :mod:`lagcons.scenario` for the format):
:func:`load_scenario`, :func:`parse_scenario_document` and :func:`read_scenario_document`,
and the top-level keys.

The parser is cut by job, each part a module of this package:

- :mod:`.files`: reading a file safely (size, UTF-8, TOML, depth), names, shipped files;
- :mod:`.schema`: the keys each table accepts, and the limits on a scenario's counts;
- :mod:`.reader`: the value checks, whose errors name the file and the key;
- :mod:`.controller_keys`: ``[controller]``; :mod:`.fleet_keys`: ``[[robots]]`` and
  ``[[pushes]]``; :mod:`.topology_keys`: ``[topology]`` and ``[leader]``;
  :mod:`.network_keys`: ``delays``, ``[communication]`` and ``control_period``;
- :mod:`.spec`: the parsed :class:`Scenario`; :mod:`.build`: what a run needs from it.

The names other modules import from here (the scenario's classes, the file and name
rules, the limits) are re-exported, so ``lagcons.scenario.parse.X`` keeps working.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from . import _toml
from .build import BuiltScenario
from .controller_keys import _check_issue21_robots, _parse_controller
from .files import MAX_DEPTH as MAX_DEPTH
from .files import MAX_FILE_BYTES as MAX_FILE_BYTES
from .files import MAX_NAME_BYTES as MAX_NAME_BYTES
from .files import (
    NAME_RULE,
    name_message,
    name_problem,
    read_toml,
    scenarios_dir,
    shipped_scenario,
    tomllib,
)
from .fleet_keys import _parse_pushes, _parse_robots
from .network_keys import parse_network
from .reader import _Reader
from .schema import _TOP_KEYS as _TOP_KEYS
from .schema import ISSUE21_KINDS as ISSUE21_KINDS
from .schema import MAX_GRAPH_ENTRIES as MAX_GRAPH_ENTRIES
from .schema import MAX_GRAPHS as MAX_GRAPHS
from .schema import MAX_PUSHES as MAX_PUSHES
from .schema import MAX_ROBOTS as MAX_ROBOTS
from .schema import TASK_KINDS as TASK_KINDS
from .schema import _counts_problem
from .spec import Push, RobotSpec, Scenario
from .topology_keys import _parse_leader, _parse_topology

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

    pushes = _parse_pushes(r, doc, n)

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
