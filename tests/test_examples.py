"""Every example runs headless with a short horizon (issue 5)."""

from __future__ import annotations

import csv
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
    "controller_comparison.py": (["--t-final", "0.5"], "controller_comparison.png"),
    "decay_rates.py": (["--t-final", "2.0", "--seeds", "1", "--dense", "5"], "fitted l2"),
    "network_limits.py": (
        ["--only", "loss_pd", "--t-final", "0.3", "--seeds", "1", "--workers", "1"],
        "## loss_pd",
    ),
    "task_space_formation.py": (["--t-final", "0.2", "--only-file-law"], "formation error"),
}


def test_every_example_is_listed_in_the_readme():
    """examples/README.md has a row for every example script, and the tests cover them all."""
    readme = (EXAMPLES / "README.md").read_text()
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts == sorted(CASES)
    for name in scripts:
        assert f"`{name}`" in readme


SLOW = {
    "task_space_formation.py",  # ~6 s: loads two UR5 and two panda with their base parameters
    "ur_fleet_consensus.py",  # ~8 s: loads and simulates six UR arms
    "controller_comparison.py",  # ~6 s: twelve runs (most on the per-robot path) and a figure
    "network_limits.py",  # ~15 s: a study of 25 short runs on a local Dask cluster
}


def run_example(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run an example headless in ``cwd`` with this checkout's lagcons."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


@pytest.mark.parametrize(
    "script", [pytest.param(s, marks=[pytest.mark.slow] * (s in SLOW)) for s in sorted(CASES)]
)
def test_example_runs_headless(script, tmp_path):
    """The example exits 0 with a short horizon and prints its result."""
    args, expected = CASES[script]
    if script == "ur_fleet_consensus.py":
        args = [*args, "--out", str(tmp_path / "ur")]
    proc = run_example(script, args, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert expected in proc.stdout


@pytest.mark.slow
def test_controller_comparison_measures_what_it_claims(tmp_path):
    """controller_comparison.py writes its figure, table and CSV: twelve runs, k = m, 2m, m;
    the paper's V_i never rises at a switch, static feedback's does; refuses a foreign folder."""
    out = tmp_path / "out"
    proc = run_example(
        "controller_comparison.py", ["--t-final", "0.3", "--out", str(out)], tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "controller_comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "controller_comparison.md").read_text()
    assert table in proc.stdout
    assert sum(line.startswith("| (") for line in table.splitlines()) == 12
    with open(out / "controller_comparison.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12
    assert {(r["setting"], r["controller"]) for r in rows} == {
        (s, c)
        for s in ("switching", "fixed", "delays", "perturbed")
        for c in ("dynamic", "static", "pd")
    }
    for r in rows:
        assert int(r["k"]) == {"dynamic": 2, "static": 4, "pd": 2}[r["controller"]]
        assert r["diverged"] == ""
        assert float(r["t_final"]) == 0.3
        adaptive = r["controller"] != "pd"
        assert (r["v_max"] != "") == adaptive
        if adaptive:  # V_i never rises between switches: the runs are resolved at 1 ms
            assert float(r["v_rise_between"]) <= 1e-12 * float(r["v_max"])
        if adaptive and r["setting"] != "fixed":
            rise = float(r["v_rise_switch"])
            if r["controller"] == "dynamic":
                assert rise <= 1e-12 * float(r["v_max"])
            else:  # the jump of s at a switch (the dropped impulse, Remark 1)
                assert rise > 1e-2 * float(r["v_max"])
        if r["setting"] == "fixed":
            assert r["v_rise_switch"] == r["torque_step_switch"] == ""
    # a folder holding a file lagcons did not write is refused before any run
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    proc = run_example("controller_comparison.py", ["--out", str(tmp_path / "mine")], tmp_path)
    assert proc.returncode == 1
    assert "notes.txt" in proc.stderr and "switching_dynamic" not in proc.stdout
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["notes.txt"]
