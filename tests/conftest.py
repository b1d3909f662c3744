"""Shared fixtures, scenario texts and controller adapters of the test suite, and its
two markers.

Markers (registered in pyproject.toml): ``browser`` tests launch headless
Chromium and are skipped, with one reason, when none is found; ``slow`` tests
take more than ~3 s. ``pytest -m "not slow and not browser"`` leaves both out.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import lagcons
from lagcons import Controller, DynamicFeedbackConsensus
from lagcons.control.gains import expand_gain
from lagcons.viz.browser import find_chromium

#: The Chromium the ``browser`` tests use (decided once per run), or None.
CHROMIUM = find_chromium()
NO_CHROMIUM = "no Chromium found (install Debian's chromium or set LAGCONS_CHROMIUM)"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip every ``browser`` test, with one reason, when no Chromium is installed."""
    if CHROMIUM is not None:
        return
    skip = pytest.mark.skip(reason=NO_CHROMIUM)
    for item in items:
        if "browser" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="module")
def fleet() -> list[lagcons.Robot]:
    """The paper's six 2-link arms (``lagcons.load_paper_fleet()``)."""
    return lagcons.load_paper_fleet()


@pytest.fixture(scope="module")
def paper_topology() -> lagcons.RandomSwitching:
    """Random switching among the paper's three graphs, every 0.05 s, seed 0."""
    return lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)


#: A 1 s, three-arm scenario with random switching between two graphs whose union has a
#: spanning tree (the command-line tests run it).
SHORT_SCENARIO = """
name = "short"
t_final = 1.0
dt = 0.005
[controller]
alpha = 3.0
K = 30.0
Gamma = 6.0
[topology]
kind = "random"
period = 0.05
seed = 1
[[topology.graphs]]
edges = [[1, 0], [2, 1]]
[[topology.graphs]]
edges = [[0, 2]]
[[robots]]
paper_arm = 0
q0 = [0.5, -0.5]
[[robots]]
paper_arm = 1
q0 = [-0.5, 0.5]
[[robots]]
paper_arm = 2
q0 = [0.0, 1.0]
"""


@pytest.fixture
def scenario_file(tmp_path: Path) -> Callable[..., Path]:
    """``scenario_file(text=SHORT_SCENARIO, name="short.toml")`` writes a scenario into tmp_path."""

    def write(text: str = SHORT_SCENARIO, name: str = "short.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write


class DynamicFeedbackProtocol(Controller):
    """The paper's law through the per-robot protocol methods only (until
    DynamicFeedbackConsensus has them): y = v + alpha q; z' = -alpha v - e, s = v - z,
    tau = -K s + Y(q, v, z, z') theta_hat, theta_hat' = -Gamma Y^T s; x = (z, theta_hat)."""

    kind = "dynamic_feedback"

    def __init__(self, ctrl: DynamicFeedbackConsensus, theta_hat0: Any = None) -> None:
        self.alpha, self.K, self.Gamma = ctrl.alpha, ctrl.K, ctrl.Gamma  # validated forms
        self.theta_hat0 = theta_hat0

    def bind(self, robots: Any) -> None:
        n = len(robots)
        self.K_i = expand_gain("K", self.K, [r.dof for r in robots], n, "m")
        self.Gamma_i = expand_gain("Gamma", self.Gamma, [r.n_parameters for r in robots], n, "p")

    def signal_size(self, robot: Any) -> int:
        return robot.dof

    def state_size(self, robot: Any) -> int:
        return robot.dof + robot.n_parameters

    def state_parts(self, robot: Any) -> list[tuple[str, int]]:
        return [("z", robot.dof), ("theta_hat", robot.n_parameters)]

    def initial_state(self, i: int, robot: Any, q0: Any, v0: Any) -> np.ndarray:
        th = self.theta_hat0
        theta = np.zeros(robot.n_parameters) if th is None else np.asarray(th[i], float)
        return np.concatenate([np.zeros(robot.dof), theta])

    def signal(self, i: int, robot: Any, q: Any, v: Any, x: Any) -> np.ndarray:
        return v + self.alpha * q

    def signal_rate(self, i, robot, q, v, x, a, x_dot):  # type: ignore[no-untyped-def]
        return a + self.alpha * v

    def control(self, i, robot, t, q, v, x, e):  # type: ignore[no-untyped-def]
        m = robot.dof
        z, theta = x[:m], x[m:]
        z_dot = -self.alpha * v - e
        s = v - z
        Y = robot.regressor(q, v, z, z_dot)
        tau = -self.K_i[i] @ s + Y @ theta
        return tau, np.concatenate([z_dot, -self.Gamma_i[i] @ (Y.T @ s)])
