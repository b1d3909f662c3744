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

import pytest

import lagcons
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
