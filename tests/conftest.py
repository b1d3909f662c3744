"""Shared fixtures and scenario texts of the test suite."""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest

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
