"""Every example runs headless with a short horizon (issue 5)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

CASES = {
    "paper_switching.py": (["--t-final", "0.3"], "final consensus error"),
    "paper_switching_delays.py": (["--t-final", "1.2"], "final consensus error"),
    "ur_fleet_consensus.py": (["--t-final", "0.2", "--quiet"], "RK4 step limit"),
    "horizontal_vs_vertical.py": (["--t-final", "0.3"], "horizontal gravity"),
    "push_one_arm.py": (["--t-final", "6.0"], "invariant's prediction"),
    "user_controller.py": (["--t-final", "0.5"], "your controller vs lagcons.PDConsensus"),
    "decay_rates.py": (["--t-final", "2.0", "--seeds", "1"], "predicted l2"),
}


def test_every_example_is_listed_in_the_readme():
    """examples/README.md has a row for every example script, and the tests cover them all."""
    readme = (EXAMPLES / "README.md").read_text()
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts == sorted(CASES)
    for name in scripts:
        assert f"`{name}`" in readme


SLOW = {"ur_fleet_consensus.py"}  # ~8 s: loads and simulates six UR arms


@pytest.mark.parametrize(
    "script", [pytest.param(s, marks=[pytest.mark.slow] * (s in SLOW)) for s in sorted(CASES)]
)
def test_example_runs_headless(script, tmp_path):
    """The example exits 0 with a short horizon and prints its result."""
    args, expected = CASES[script]
    if script == "ur_fleet_consensus.py":
        args = [*args, "--out", str(tmp_path / "ur")]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert expected in proc.stdout
