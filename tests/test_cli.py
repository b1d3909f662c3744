"""The lagcons command: run, demo, check, help and exit codes (issues 5 and 6)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import lagcons
from conftest import SHORT_SCENARIO
from lagcons.cli import main
from lagcons.viz.plots import RUN_FIGURES

SHORT = SHORT_SCENARIO


def scenario(tmp_path: Path, text: str = SHORT) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_run_writes_outputs_with_sane_summary(tmp_path, capsys):
    """`lagcons run` exits 0 and writes trajectory, summaries and figures with sane values."""
    out = tmp_path / "out"
    assert main(["run", str(scenario(tmp_path)), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "joint connectivity on [0, 1) s" in printed
    assert "final consensus error" in printed
    names = {p.name for p in out.iterdir()}
    outputs = {"trajectory.npz", "summary.json", "summary.txt", "scenario.toml", *RUN_FIGURES}
    assert names == {*outputs, ".lagcons-manifest.json"}
    manifest = json.loads((out / ".lagcons-manifest.json").read_text())
    assert set(manifest["files"]) == outputs
    summary = json.loads((out / "summary.json").read_text())
    traj = lagcons.Trajectory.load(out / "trajectory.npz")
    assert summary["steps"] == 200 and summary["dt"] == 0.005 and summary["t_final"] == 1.0
    assert summary["final_consensus_error"] == pytest.approx(traj.consensus_error()[-1])
    assert summary["final_consensus_error"] < traj.consensus_error()[0] == pytest.approx(1.5)
    assert len(summary["peak_torque"]) == 3 and all(x > 0 for x in summary["peak_torque"])
    np.testing.assert_allclose(summary["consensus_value"], traj.q[-1].mean(axis=0))
    assert summary["wall_time"] > 0 and summary["connectivity_ok"] is True
    assert "peak torque arm2" in (out / "summary.txt").read_text()


def test_run_backend_and_threads_options(tmp_path, capsys):
    """--backend numpy / compiled / per_robot and --threads reach simulate; the summary says
    what ran; a bad --threads exits 2 naming the value."""
    for backend in ("numpy", "compiled", "per_robot"):
        if backend == "compiled" and not lagcons.kernel.available():
            continue
        out = tmp_path / backend
        argv = ["run", str(scenario(tmp_path)), "--out", str(out), "--quiet"]
        assert main([*argv, "--backend", backend, "--threads", "2", "--t-final", "0.1"]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["backend"] == backend and summary["threads"] == 1  # 3 arms: one
        assert f"({backend}" in (out / "summary.txt").read_text()
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(["run", str(scenario(tmp_path)), "--threads", "0"])
    assert info.value.code == 2
    assert "--threads: 0 is not a positive integer" in capsys.readouterr().err


def test_run_quiet_prints_nothing_and_html_writes_page(tmp_path, capsys):
    """--quiet silences the output; --html adds playback.html; --t-final overrides the horizon."""
    out = tmp_path / "q"
    argv = ["run", str(scenario(tmp_path)), "--out", str(out), "--quiet", "--html"]
    assert main([*argv, "--t-final", "0.2"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    page = (out / "playback.html").read_text()
    assert page.startswith("<!DOCTYPE html>") or "<html" in page[:200]
    assert json.loads((out / "summary.json").read_text())["t_final"] == pytest.approx(0.2)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("dt = 0.005", "dt = 0.005\nrecord_evry = 2", "did you mean 'record_every'"),
        ("paper_arm = 2", 'urdf = "nowhere/arm.urdf"', "no URDF file"),
        ("paper_arm = 2", 'example = "ur5"', "6 joints but 'arm0' has 2"),
        ("dt = 0.005", "dt = -1", "key 'dt': -1 is not > 0"),
    ],
)
def test_bad_scenarios_exit_nonzero_with_one_line(tmp_path, capsys, old, new, message):
    """Bad files give exit code 1 and one error line naming the file, no traceback."""
    path = scenario(tmp_path, SHORT.replace(old, new, 1))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("lagcons run: error: ") and str(path) in err and message in err
    assert not (tmp_path / "o").exists()


def test_check_reports_connectivity_and_failure(tmp_path, capsys):
    """`lagcons check` prints the report; exit 0 when it holds, 1 when it fails."""
    assert main(["check", str(scenario(tmp_path))]) == 0
    assert "holds" in capsys.readouterr().out
    broken = SHORT.replace("[[1, 0], [2, 1]]", "[[1, 0]]").replace("[[0, 2]]", "[[1, 2]]")
    assert main(["check", str(scenario(tmp_path, broken))]) == 1
    assert "FAILS" in capsys.readouterr().out


def test_check_counts_the_leader_apart_from_the_robots(tmp_path, capsys):
    """`lagcons check` on a scenario with a [leader]: '3 robots and a leader' (not 4 robots),
    and the tree it asks for is rooted at the leader."""
    led = SHORT.replace(
        "[topology]",
        '[leader]\nmotion = "rest"\nposition = [0.1, 0.2]\nreceivers = [0]\n[topology]',
    )
    assert main(["check", str(scenario(tmp_path, led))]) == 0
    printed = capsys.readouterr().out
    assert "on 3 robots and a leader every 0.05 s" in printed and "4 robots" not in printed
    assert "spanning tree rooted at the leader" in printed


@pytest.mark.slow
def test_demo_at_reduced_horizon(tmp_path, capsys):
    """`lagcons demo --t-final` writes both paper simulations' figures, summaries and pages."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--t-final", "1.5", "--quiet"]) == 0
    for name in ("paper_switching", "paper_switching_delays"):
        files = {p.name for p in (out / name).iterdir()}
        assert {"summary.json", "summary.txt", "trajectory.npz", "playback.html"} <= files
        assert set(RUN_FIGURES) <= files
        summary = json.loads((out / name / "summary.json").read_text())
        assert summary["t_final"] == pytest.approx(1.5) and len(summary["robots"]) == 6
    plain = json.loads((out / "paper_switching" / "summary.json").read_text())
    delayed = json.loads((out / "paper_switching_delays" / "summary.json").read_text())
    assert delayed["final_consensus_error"] > plain["final_consensus_error"]
    expected = "compiled" if lagcons.kernel.available() else "numpy"
    assert plain["backend"] == delayed["backend"] == expected  # auto: delays included


def test_help_of_every_command_and_argparse_errors(capsys):
    """--help works for the program and each subcommand; a bad command line exits 2."""
    for argv in (["--help"], ["run", "--help"], ["demo", "--help"], ["check", "--help"]):
        with pytest.raises(SystemExit) as info:
            main([*argv])
        assert info.value.code == 0
        assert "usage: lagcons" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:
        main(["play", "--help"])
    assert "127.0.0.1" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2


def test_play_missing_run_is_a_one_line_error(tmp_path, capsys):
    """`lagcons play` on a folder without a run fails with exit 1 and one line."""
    assert main(["play", str(tmp_path), "--no-browser", "--seconds", "0"]) == 1
    err = capsys.readouterr().err
    assert "no trajectory file" in err and err.count("\n") == 1


def test_play_replays_a_finished_run(tmp_path, capsys):
    """`lagcons play DIR` starts the loopback viewer on a finished run and stops it."""
    out = tmp_path / "run"
    assert (
        main(["run", str(scenario(tmp_path)), "--out", str(out), "--quiet", "--t-final", "0.1"])
        == 0
    )
    assert main(["play", str(out), "--no-browser", "--seconds", "0.5"]) == 0
    assert "http://127.0.0.1:" in capsys.readouterr().out
    page_options = ["--ortho", "--view", "top", "--loop", "--no-autoplay"]
    assert main(["play", str(out), "--no-browser", "--seconds", "0.2", *page_options]) == 0
    with pytest.raises(SystemExit) as info:
        main(["play", str(out), "--view", "below"])
    assert info.value.code == 2
    assert "invalid choice: 'below'" in capsys.readouterr().err


def test_page_view_choices_are_the_pages_views():
    """The CLI's --view choices are the playback page's preset views."""
    from lagcons import cli_parser
    from lagcons.viz.playback.page import _VIEWS

    assert cli_parser._PAGE_VIEWS == _VIEWS


def test_console_entry_point_module():
    """`python -m lagcons.cli --version` runs in a fresh interpreter."""
    src = Path(lagcons.__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-m", "lagcons.cli", "--version"],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert proc.returncode == 0 and proc.stdout.strip() == f"lagcons {lagcons.__version__}"


@pytest.mark.parametrize(
    "controller",
    [
        'kind = "static_feedback"\nalpha = 3.0\nK = 30.0\nGamma = 6.0',
        'kind = "pd"\nKp = 90.0\nKd = 30.0\ngravity = "nominal"',
    ],
    ids=["static_feedback", "pd"],
)
def test_run_writes_every_output_for_the_baselines(tmp_path, controller):
    """`lagcons run --html` on a baseline controller writes all the figures, the summary and the
    page; the convergence figure shows speeds when there is no Lyapunov function."""
    text = SHORT.replace("alpha = 3.0\nK = 30.0\nGamma = 6.0", controller)
    out = tmp_path / "out"
    assert main(["run", str(scenario(tmp_path, text)), "--out", str(out), "--quiet", "--html"]) == 0
    assert {"playback.html", "summary.json", *RUN_FIGURES} <= {p.name for p in out.iterdir()}
    traj = lagcons.Trajectory.load(out / "trajectory.npz")
    assert traj.controller_kind == controller.split('"')[1]
    assert traj.has_lyapunov == (traj.controller_kind == "static_feedback")


# -- issue 23: every count a scenario sets is bounded, parser limits are one line ----------

TWO_GRAPHS = "[[topology.graphs]]\nedges = [[1, 0], [2, 1]]\n[[topology.graphs]]\nedges = [[0, 2]]"


@pytest.mark.parametrize(
    "old, new, key, words",
    [
        (
            "paper_arm = 0\n",
            "paper_arm = 0\ncount = 1000000000\n",
            "robots[0].count",
            "MAX_ROBOTS = 2,000",
        ),
        ("dt = 0.005", "dt = 1e-12", "t_final", "MAX_STEPS = 1e+10"),
        ("t_final = 1.0", "t_final = 4e7", "record_every", "recorded samples"),
        ("period = 0.05", "period = 1e-9", "topology.period", "MAX_SWITCHES"),
        (
            TWO_GRAPHS,
            "[[topology.graphs]]\nedges = [[1, 0], [2, 1], [0, 2]]\n" * 1001,
            "topology.graphs",
            "1,001 graphs",
        ),
        (
            "seed = 1\n",
            "seed = 1\n" + "[[pushes]]\nrobot = 0\nstart = 0\nstop = 1\ntorque = [0, 0]\n" * 1001,
            "pushes",
            "MAX_PUSHES",
        ),
        (
            "q0 = [0.5, -0.5]",
            f'q0 = ["{"1+" * 500}1", 0]',
            "robots[0].q0[0]",
            "not a number nor an expression",
        ),
    ],
    ids=["count", "steps", "samples", "switches", "graphs", "pushes", "expression"],
)
def test_counts_a_scenario_sets_are_bounded(tmp_path, capsys, old, new, key, words):
    """Every count a scenario sets (robots, steps, recorded samples, switches, graphs, pushes)
    and an angle expression too long to be one are refused, before anything is loaded, in
    `run` and in `check`: one line naming the key, the number and the limit."""
    text = SHORT.replace(old, new, 1)
    assert text != SHORT
    path = scenario(tmp_path, text)
    for argv in (["run", str(path), "--out", str(tmp_path / "o"), "--quiet"], ["check", str(path)]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"key '{key}'" in err and words in err, err
    assert not (tmp_path / "o").exists()


def test_t_final_on_the_command_line_is_bounded_too(tmp_path, capsys):
    """--t-final that makes more steps than MAX_STEPS is refused like the file's t_final."""
    argv = ["run", str(scenario(tmp_path)), "--out", str(tmp_path / "o"), "--t-final", "1e9"]
    assert main([*argv, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "MAX_STEPS" in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["run", "check"])
def test_parser_limits_are_one_line(tmp_path, capsys, command):
    """A scenario file nested thousands of levels deep, nested past MAX_DEPTH, or larger than
    MAX_FILE_BYTES is one line (never an internal error), in run and in check."""
    from lagcons.scenario.parse import MAX_DEPTH, MAX_FILE_BYTES

    cases = {
        "deep.toml": ("a = " + "[" * 5000 + "]" * 5000, "nested"),
        "nested.toml": ("a = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "nested more than"),
        "big.toml": ("# " + "x" * MAX_FILE_BYTES, "MiB, more than lagcons reads"),
    }
    for name, (text, words) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        argv = [command, str(path)] + (["--out", str(tmp_path / "o")] if command == "run" else [])
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err and "internal error" not in err, err
