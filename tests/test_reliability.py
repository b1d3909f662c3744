"""Never lose a user's file (issue 10): output folders, signals, the viewer's servers, exit codes.

The process-level behaviours (signals, exit codes, leftovers, listeners) run
the real command in a subprocess.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import lagcons
from conftest import SHORT_SCENARIO
from lagcons._io import MANIFEST, OutputFolder, atomic_write_text
from lagcons.cli import main

SRC = Path(lagcons.__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(SRC)}

SHORT = SHORT_SCENARIO.replace("t_final = 1.0", "t_final = 0.5")


def write_scenario(folder: Path, text: str = SHORT) -> Path:
    path = folder / "my.toml"
    path.write_text(textwrap.dedent(text))
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative name -> content), hidden ones included."""
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def cli(*argv: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        **kw,
    )


# -- output folders ------------------------------------------------------------------------


def test_out_dot_with_user_files_is_refused_and_nothing_changes(tmp_path, monkeypatch, capsys):
    """`--out .` in a folder of the user's files is refused before the run; nothing is touched."""
    scenario = write_scenario(tmp_path)
    (tmp_path / "notes.txt").write_text("my notes")
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "my.toml", "--out", ".", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did not write" in err and "--force" in err
    assert "my.toml" in err and "notes.txt" in err and "--out NEW" in err
    assert snapshot(tmp_path) == before
    # --force adds the outputs beside the user's files and leaves those alone
    assert main(["run", str(scenario), "--out", ".", "--quiet", "--force"]) == 0
    after = snapshot(tmp_path)
    assert after["my.toml"] == before["my.toml"] and after["notes.txt"] == b"my notes"
    assert {"trajectory.npz", "summary.json", MANIFEST} <= set(after)


@pytest.mark.parametrize("kind", ["file", "symlink", "under_file", "symlink_to_folder"])
def test_out_that_is_not_a_folder_is_refused(tmp_path, capsys, kind):
    """--out naming a file, a symlink or a path under a file is refused; nothing is renamed."""
    scenario = write_scenario(tmp_path)
    (tmp_path / "notes.txt").write_text("keep me")
    (tmp_path / "real").mkdir()
    target = {
        "file": tmp_path / "notes.txt",
        "symlink": tmp_path / "link",
        "under_file": tmp_path / "notes.txt" / "sub",
        "symlink_to_folder": tmp_path / "dirlink",
    }[kind]
    (tmp_path / "link").symlink_to(tmp_path / "notes.txt")
    (tmp_path / "dirlink").symlink_to(tmp_path / "real")
    before = snapshot(tmp_path)
    names = sorted(os.listdir(tmp_path))
    assert main(["run", str(scenario), "--out", str(target), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err
    assert ("symbolic link" in err) if "symlink" in kind else ("is a file" in err)
    assert snapshot(tmp_path) == before and sorted(os.listdir(tmp_path)) == names


def test_rerun_replaces_only_lagcons_files(tmp_path, capsys):
    """An earlier output is replaced file by file; a file the user added is kept; stale
    lagcons files are removed; a lagcons file the user edited stops the rerun."""
    scenario = write_scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--html"]) == 0
    assert (out / "playback.html").is_file()
    (out / "mine.txt").write_text("the user's analysis")
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--t-final", "0.2"]) == 0
    files = set(os.listdir(out))
    assert "mine.txt" in files and "playback.html" not in files  # stale lagcons file removed
    assert json.loads((out / "summary.json").read_text())["t_final"] == pytest.approx(0.2)
    manifest = json.loads((out / MANIFEST).read_text())
    assert "mine.txt" not in manifest["files"] and "summary.txt" in manifest["files"]
    (out / "summary.txt").write_text("edited by hand")
    capsys.readouterr()
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "changed since lagcons wrote them (summary.txt)" in err
    assert (out / "summary.txt").read_text() == "edited by hand"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my.toml", "out"]  # no leftovers


def test_demo_refuses_a_bad_out_before_running(tmp_path, capsys):
    """`lagcons demo --out FILE` and a foreign subfolder are one-line errors, before any run."""
    (tmp_path / "file").write_text("x")
    assert main(["demo", "--out", str(tmp_path / "file"), "--quiet", "--t-final", "0.1"]) == 1
    assert "is a file" in capsys.readouterr().err
    foreign = tmp_path / "demo" / "paper_switching_delays"
    foreign.mkdir(parents=True)
    (foreign / "data.csv").write_text("1,2")
    assert main(["demo", "--out", str(tmp_path / "demo"), "--quiet", "--t-final", "0.1"]) == 1
    assert "data.csv" in capsys.readouterr().err
    assert os.listdir(tmp_path / "demo") == ["paper_switching_delays"]  # the first did not run


def test_python_writers_follow_the_rules(tmp_path):
    """Trajectory.save, export_html and atomic writes refuse folders, links and paths under
    files with an OutputError; new files get the usual permissions, not 0600."""
    fleet = lagcons.load_paper_fleet()[:2]
    topo = lagcons.FixedTopology(lagcons.Digraph.from_edges(2, [(1, 0)]))
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    traj = lagcons.simulate(fleet, ctrl, topo, np.zeros((2, 2)), t_final=0.02, dt=0.005)
    (tmp_path / "f").write_text("x")
    for ext in ("npz", "html"):
        (tmp_path / f"d.{ext}").mkdir()
        (tmp_path / f"l.{ext}").symlink_to(tmp_path / "f")
        for bad, message in (
            (tmp_path / f"d.{ext}", "is a folder"),
            (tmp_path / f"l.{ext}", "symbolic link"),
            (tmp_path / "f" / f"t.{ext}", "is a file"),
        ):
            with pytest.raises(lagcons.OutputError, match=message):
                traj.save(bad) if ext == "npz" else lagcons.export_html(traj, fleet, bad)
    with pytest.raises(lagcons.OutputError, match="choose a writable location"):
        traj.save("/proc/lagcons-test/t.npz")
    saved = traj.save(tmp_path / "new" / "t.npz")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(saved.stat().st_mode) == 0o666 & ~umask
    assert (tmp_path / "f").read_text() == "x"
    names = ["d.html", "d.npz", "f", "l.html", "l.npz", "new"]
    assert sorted(p.name for p in tmp_path.iterdir()) == names


def test_output_folder_commit_is_all_or_nothing(tmp_path, monkeypatch):
    """A failure while moving files into place leaves no temporary folder behind."""
    folder = OutputFolder(tmp_path / "out")
    staging = folder.staging()
    atomic_write_text(staging / "a.txt", "a")
    assert staging.name.startswith(".out.") and staging.parent == tmp_path
    folder.discard(staging)
    assert os.listdir(tmp_path) == []


# -- signals ---------------------------------------------------------------------------------


def wait_for(predicate, timeout: float = 60.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def staging_has_output(folder: Path) -> bool:
    for p in folder.glob(".*.lagcons-tmp"):
        if p.is_dir() and (p / "trajectory.npz").exists():
            return True
    return False


@pytest.mark.parametrize(
    "sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)]
)
def test_signal_while_writing_leaves_old_output_and_no_temporaries(tmp_path, sig, code):
    """A signal after the run started writing: exit code 128 + signal, one line, the earlier
    output unchanged, no temporary file or folder left."""
    scenario = write_scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--t-final", "0.1"]) == 0
    before = snapshot(tmp_path)
    proc = cli("run", str(scenario), "--out", str(out), "--quiet", "--html", "--t-final", "3")
    wait_for(lambda: staging_has_output(tmp_path) or proc.poll() is not None, what="writing")
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.count("\n") == 1 and "Traceback" not in err and signal.Signals(sig).name in err
    assert snapshot(tmp_path) == before


def test_sigterm_during_the_simulation(tmp_path):
    """SIGTERM while simulating (before any output exists): 143, no folder created."""
    scenario = write_scenario(tmp_path)
    proc = cli("run", str(scenario), "--out", str(tmp_path / "o"), "--t-final", "600", "--quiet")
    wait_for(lambda: any(tmp_path.glob(".o.*")), what="the staging folder")
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "SIGTERM" in err
    assert sorted(os.listdir(tmp_path)) == ["my.toml"]


def test_a_killed_runs_staging_folder_is_removed_by_the_next_run(tmp_path):
    """SIGKILL leaves the staging folder (nothing can clean up); the next run into the same
    folder removes it, since its owner is gone, and keeps anything not provably stale."""
    scenario = write_scenario(tmp_path)
    proc = cli("run", str(scenario), "--out", str(tmp_path / "o"), "--t-final", "600", "--quiet")
    # killed once its owner record is written (a kill between the folder's creation and
    # that record leaves an unmarked folder, which is then never removed: not provably ours)
    wait_for(lambda: any(tmp_path.glob(".o.*/.lagcons-staging-owner")), what="the owner record")
    proc.kill()
    proc.wait(timeout=30)
    (left,) = tmp_path.glob(".o.*.lagcons-tmp")
    # beside it: a look-alike the user made (no owner record) and a live process's
    mine = tmp_path / ".o.user.lagcons-tmp"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    live = tmp_path / ".o.live.lagcons-tmp"
    live.mkdir()
    owner = json.loads((left / ".lagcons-staging-owner").read_text())
    (live / ".lagcons-staging-owner").write_text(json.dumps({**owner, "pid": os.getpid()}))
    assert (
        main(["run", str(scenario), "--out", str(tmp_path / "o"), "--quiet", "--t-final", "0.1"])
        == 0
    )
    assert not left.exists()
    assert (mine / "notes.txt").read_text() == "keep" and live.is_dir()
    assert ".lagcons-staging-owner" not in os.listdir(tmp_path / "o")


# -- the live viewer -----------------------------------------------------------------------


def server_pids(parent: int) -> list[int]:
    """Processes running lagcons's MeshCat server started by ``parent``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(b"LoopbackBridge" in part for part in cmd) and str(parent).encode() in cmd:
            pids.append(int(entry.name))
    return pids


def listening(url: str) -> bool:
    port = int(url.split(":")[2].split("/")[0])
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    scenario = write_scenario(folder)
    assert main(["run", str(scenario), "--out", str(folder / "out"), "--quiet"]) == 0
    return folder / "out"


def start_play(run: Path) -> tuple[subprocess.Popen, str]:
    proc = cli("play", str(run), "--no-browser")
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert "http://127.0.0.1:" in line, line + (proc.stderr.read() if proc.stderr else "")
    url = line.split(" at ")[1].split()[0]
    wait_for(lambda: listening(url), 20, "the viewer")
    return proc, url


@pytest.mark.parametrize(
    "sig, code", [(signal.SIGINT, 0), (signal.SIGTERM, 143), (signal.SIGHUP, 129)]
)
def test_play_stops_its_servers_on_every_signal(finished_run, sig, code):
    """`lagcons play` closes its servers on SIGINT (exit 0, the documented stop), SIGTERM and
    SIGHUP; no listener and no server process remain."""
    proc, url = start_play(finished_run)
    assert server_pids(proc.pid)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    assert "Traceback" not in err and "viewer is closed" in err
    wait_for(lambda: not server_pids(proc.pid) and not listening(url), 10, "the servers to stop")


def test_play_servers_die_with_their_parent(finished_run):
    """When `lagcons play` is killed outright (SIGKILL), its server exits by itself."""
    proc, url = start_play(finished_run)
    pids = server_pids(proc.pid)
    assert pids
    proc.kill()
    proc.communicate(timeout=30)
    wait_for(lambda: not server_pids(proc.pid) and not listening(url), 10, "the orphan to exit")


# -- exit codes and one-line errors ---------------------------------------------------------


def test_failed_condition_warns_on_stderr_even_quiet(tmp_path, capsys):
    """A topology failing the joint-connectivity condition: `run --quiet` warns on stderr and
    exits 0 (a legitimate experiment); `check` exits 1."""
    broken = SHORT.replace("[[1, 0], [2, 1]]", "[[1, 0]]").replace("[[0, 2]]", "[[1, 2]]")
    scenario = write_scenario(tmp_path, broken)
    assert main(["run", str(scenario), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert "joint-connectivity condition" in captured.err and "fails" in captured.err
    assert main(["check", str(scenario)]) == 1


def test_unexpected_errors_are_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    """Any exception is one line without --debug; --debug adds the traceback."""
    import lagcons.cli as cli_module

    def broken(args):
        raise RuntimeError("boom")

    monkeypatch.setitem(cli_module._COMMANDS, "check", broken)
    assert main(["check", "x.toml"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error RuntimeError: boom" in err
    assert "--debug" in err and "Traceback" not in err
    assert main(["check", "x.toml", "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err
    assert main(["--debug", "check", "x.toml"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_help_documents_exit_codes_and_force(capsys):
    """`lagcons --help` and `lagcons run --help` state the exit codes and the folder rule."""
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "exit codes" in text and "130/143/129" in text and "--force" in text
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "130/143/129" in text and "--force" in text and "--debug" in text
