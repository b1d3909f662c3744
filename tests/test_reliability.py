"""Never lose a user's file (issue 10): output folders, signals, the viewer's servers, exit codes.

The process-level behaviours (signals, exit codes, leftovers, listeners) run
the real command in a subprocess.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import json
import os
import re
import shutil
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
from lagcons import _io
from lagcons._io import MANIFEST, OutputFolder, atomic_write_text
from lagcons.cli import main
from lagcons.scenario import load_scenario, run_scenario
from lagcons.scenario.run import run_outputs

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
    # killed once its owner record (beside it) is written (a kill between the folder's
    # creation and that record leaves an unmarked folder, which is then never removed)
    wait_for(lambda: any(tmp_path.glob(".o.*.lagcons-tmp.owner")), what="the owner record")
    proc.kill()
    proc.wait(timeout=30)
    (left,) = tmp_path.glob(".o.*.lagcons-tmp")
    # beside it: a look-alike the user made (no owner record) and a live process's
    mine = tmp_path / ".o.userdata.lagcons-tmp"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    live = tmp_path / ".o.liveproc.lagcons-tmp"
    live.mkdir()
    owner = json.loads(Path(f"{left}.owner").read_text())
    Path(f"{live}.owner").write_text(json.dumps({**owner, "pid": os.getpid()}))
    assert (
        main(["run", str(scenario), "--out", str(tmp_path / "o"), "--quiet", "--t-final", "0.1"])
        == 0
    )
    assert not left.exists() and not Path(f"{left}.owner").exists()
    assert (mine / "notes.txt").read_text() == "keep" and live.is_dir()
    names = sorted(os.listdir(tmp_path))
    assert names == sorted([mine.name, live.name, f"{live.name}.owner", "my.toml", "o"])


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


def http_get(url: str, host: str | None = None) -> tuple[int, bytes]:
    """(status, body) of a GET of ``url``, with another ``Host`` header when given."""
    import http.client
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=10)
    path = parts.path + (f"?{parts.query}" if parts.query else "")
    conn.request("GET", path, headers={"Host": host or parts.netloc})
    resp = conn.getresponse()
    return resp.status, resp.read()


def websocket_status(url: str, origin: str | None, host: str | None = None) -> str:
    """'accepted' or the refusal of a websocket to ``url`` (ws://...) with that Origin/Host."""
    import asyncio

    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    headers = {**({"Origin": origin} if origin else {}), **({"Host": host} if host else {})}

    async def connect() -> str:
        try:
            conn = await asyncio.wait_for(websocket_connect(HTTPRequest(url, headers=headers)), 10)
        except Exception as exc:
            return f"refused: {exc}"
        conn.close()
        return "accepted"

    return asyncio.run(connect())


def test_play_doors_are_locked(finished_run):
    """`lagcons play`'s viewer: a ZeroMQ sender without the session key is refused (the page
    stays the run's), another user cannot reach its socket at all, HTTP answers only
    127.0.0.1/localhost as Host and only with the key of the printed URL, and a websocket only
    from the page's own origin."""
    import zmq

    proc, url = start_play(finished_run)
    try:
        port = int(url.split(":")[2].split("/")[0])
        base, key = url.split("?key=")
        wait_for(lambda: b"lagcons-manifest" in http_get(url)[1], 30, "the scene")
        (pid,) = server_pids(proc.pid)
        sockets = [
            line.split()[4]
            for line in subprocess.run(
                ["ss", "-xlpH"], capture_output=True, text=True
            ).stdout.splitlines()
            if f"pid={pid}," in line
        ]
        (path,) = [p for p in sockets if p.startswith("/")]
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, 5000)
        sock.connect(f"ipc://{path}")
        sock.send_multipart([b"lagcons_page", b"", b"<h1>injected</h1>"])
        assert sock.recv().startswith(b"error: refused")
        sock.close()
        assert b"injected" not in http_get(url)[1] and b"lagcons-manifest" in http_get(url)[1]
        if os.geteuid() == 0:  # another user: the socket's folder is private (0700)
            probe = "import socket, sys; socket.socket(socket.AF_UNIX).connect(sys.argv[1])"
            other = subprocess.run(
                ["/usr/bin/python3", "-c", probe, path], user=65534, capture_output=True, text=True
            )
            assert other.returncode != 0 and "Permission denied" in other.stderr
        assert http_get(url, f"localhost:{port}")[0] == 200
        for host in ("evil.example", f"evil.example:{port}", f"127.0.0.1.evil.example:{port}"):
            status, body = http_get(url, host)
            assert status == 403 and b"wrong Host" in body, host
        assert http_get(base)[0] == 403 and http_get(f"{base}?key=wrong")[0] == 403
        assert http_get(f"{base}static/main.min.js")[0] == 403
        ws = url.replace("http://", "ws://")
        own = f"http://127.0.0.1:{port}"
        assert websocket_status(ws, own) == "accepted"
        assert websocket_status(ws, None) == "accepted"  # not a browser: the key decides
        assert "403" in websocket_status(ws, "http://evil.example")
        assert "403" in websocket_status(ws, "http://evil.example", host="evil.example")
        assert "403" in websocket_status(ws.split("?")[0], own)  # no key
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)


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


# -- issue 18: an output folder changes all at once, names are names, the viewer's doors ----

OUTPUTS = (*run_outputs(html=True), MANIFEST)


def state(folder: Path) -> dict[str, object]:
    """Every entry under ``folder``: files by content and inode, links by target, folders."""
    out: dict[str, object] = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        if p.is_symlink():
            out[key] = ("link", os.readlink(p))
        elif p.is_dir():
            out[key] = ("dir", p.stat().st_ino)
        elif p.is_file():
            out[key] = ("file", p.read_bytes(), p.stat().st_ino)
        else:
            out[key] = ("other", p.lstat().st_ino)
    return out


def lagcons_leftovers(parent: Path) -> list[str]:
    """Staging folders, their records and lock files in ``parent``."""
    return sorted(n for n in os.listdir(parent) if ".lagcons-" in n)


@pytest.fixture(scope="module")
def template_run(tmp_path_factory):
    """An earlier `lagcons run` output (t_final 0.1, with the page) and the user's own entries
    beside it: a file, a link and two folders (one nested)."""
    folder = tmp_path_factory.mktemp("template")
    scenario = write_scenario(folder)
    out = folder / "R"
    argv = ["run", str(scenario), "--out", str(out), "--quiet", "--html", "--t-final", "0.1"]
    assert main(argv) == 0
    (out / "notes.txt").write_text("the user's notes")
    (out / "link").symlink_to("notes.txt")
    (out / "analysis" / "deep").mkdir(parents=True)
    (out / "analysis" / "deep" / "fit.csv").write_text("1,2,3")
    (out / "plots").mkdir()
    return out


@pytest.fixture
def earlier_run(tmp_path, template_run):
    """A copy of :func:`template_run` in tmp_path, with a FIFO of the user's too."""
    scenario = write_scenario(tmp_path)
    out = tmp_path / "R"
    shutil.copytree(template_run, out, symlinks=True)
    os.mkfifo(out / "fifo")
    return scenario, out


def rerun(scenario: Path, out: Path, *extra: str) -> int:
    """`lagcons run` into ``out`` again (t_final 0.05), in this process."""
    return main(["run", str(scenario), "--out", str(out), "--quiet", "--t-final", "0.05", *extra])


def rerun_quick(scenario: Path, out: Path, t_final: float = 0.05) -> None:
    """What `lagcons run` does, without the figures (the same commit, seconds faster)."""
    run_scenario(load_scenario(scenario).with_t_final(t_final), out, quiet=True, figures=False)


def t_final_of(out: Path) -> float:
    return json.loads((out / "summary.json").read_text())["t_final"]


def user_entries(snapshot: dict[str, object]) -> dict[str, object]:
    """The entries of a :func:`state` that are not lagcons's."""
    return {k: v for k, v in snapshot.items() if k.split("/")[0] not in OUTPUTS}


@pytest.mark.parametrize("name", OUTPUTS[:-1])
def test_a_users_file_of_an_output_name_is_never_replaced_without_force(earlier_run, capsys, name):
    """A file the manifest does not list, of any output name, makes the run refuse before it
    starts (one line naming it and --force); nothing changes."""
    scenario, out = earlier_run
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["files"].pop(name)
    (out / MANIFEST).write_text(json.dumps(manifest))
    (out / name).write_bytes(b"<h1>mine</h1>")
    before = state(out)
    assert rerun(scenario, out, "--html") == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err and "did not write" in err and "--force" in err
    assert state(out) == before and lagcons_leftovers(out.parent) == []


def test_force_replaces_a_users_file_of_an_output_name_and_keeps_the_rest(earlier_run):
    """--force replaces a user's file of an output name (its documented meaning) and keeps
    every other entry of the user's."""
    scenario, out = earlier_run
    (out / MANIFEST).write_text(json.dumps({"format": "lagcons-output", "files": {}}))
    (out / "playback.html").write_text("<h1>mine</h1>")
    user = user_entries(state(out))
    assert rerun(scenario, out, "--html", "--force") == 0
    assert "<h1>mine</h1>" not in (out / "playback.html").read_text()
    assert user_entries(state(out)) == user and lagcons_leftovers(out.parent) == []


def test_user_entries_are_carried_into_the_new_output(earlier_run):
    """A rerun replaces lagcons's files at once and carries the user's: the same files (same
    inodes), link, FIFO and folders; nothing is left beside the folder."""
    scenario, out = earlier_run
    user = user_entries(state(out))
    old_inode = out.stat().st_ino
    assert rerun(scenario, out, "--html") == 0
    after = state(out)
    assert user_entries(after) == user and set(after) - set(user) == set(OUTPUTS)
    assert t_final_of(out) == 0.05
    assert out.stat().st_ino != old_inode  # a new folder, swapped in by one rename
    assert lagcons_leftovers(out.parent) == []


@pytest.mark.parametrize("how", ["folder", "immutable"])
def test_each_output_made_a_folder_or_immutable_is_refused(earlier_run, tmp_path, capsys, how):
    """Each lagcons file in turn (the manifest too) made a folder, or immutable: the rerun is
    refused before it starts (also with --force), naming it; the folder is untouched."""
    scenario, out = earlier_run
    keep = tmp_path / "keep"
    for name in OUTPUTS:
        target = out / name
        shutil.copy(target, keep)
        if how == "folder":
            target.unlink()
            target.mkdir()
            (target / "inside.txt").write_text("the user's")
        elif subprocess.run(["chattr", "+i", str(target)], capture_output=True).returncode:
            pytest.skip("chattr +i is not available on this file system")
        before = state(out)
        try:
            for extra in ([], ["--force"]):
                assert rerun(scenario, out, "--html", *extra) == 1
                err = capsys.readouterr().err
                assert err.count("\n") == 1 and name in err, err
                assert ("is a folder" if how == "folder" else "immutable (chattr +i)") in err
                assert state(out) == before and lagcons_leftovers(out.parent) == []
        finally:
            if how == "folder":
                shutil.rmtree(target)
                shutil.copy(keep, target)
            else:
                subprocess.run(["chattr", "-i", str(target)], check=True)


def test_outputs_made_unwritable_are_still_lagcons_files(earlier_run):
    """lagcons files made unwritable (mode 0) are still lagcons's: the rerun replaces them."""
    scenario, out = earlier_run
    for name in OUTPUTS:
        (out / name).chmod(0)
    rerun_quick(scenario, out)
    mode = 0o666 & ~_io._umask()
    written = run_outputs(html=False, figures=False)
    assert all((out / n).stat().st_mode & 0o777 == mode for n in written)
    assert t_final_of(out) == 0.05 and lagcons_leftovers(out.parent) == []


COMMIT_STEPS = [
    "commit.hash",
    "commit.check",
    "commit.carry",
    "commit.carry:3",
    "commit.manifest",
    "commit.swap",
    "commit.move",
    "commit.move:2",
    "commit.clean",
]


@pytest.mark.parametrize("step", COMMIT_STEPS)
def test_a_commit_failing_at_any_step_leaves_the_old_output_or_the_new(
    earlier_run, monkeypatch, step
):
    """A commit that fails at any step (test hook) before the swap leaves the folder as it was
    (file contents, inodes, links, folders); after the swap the new output is complete with
    the user's entries; nothing is left beside the folder either way."""
    scenario, out = earlier_run
    before = state(out)
    monkeypatch.setenv("LAGCONS_TEST_HOOK", f"fail:{step}")
    if step == "commit.clean":
        rerun_quick(scenario, out)
        assert t_final_of(out) == 0.05 and user_entries(state(out)) == user_entries(before)
    else:
        with pytest.raises(lagcons.OutputError, match="the folder is untouched"):
            rerun_quick(scenario, out)
        assert state(out) == before
    assert lagcons_leftovers(out.parent) == []


@pytest.mark.parametrize("step", ["commit.carry:3", "commit.move:2"])
def test_a_failed_commit_through_the_command(earlier_run, monkeypatch, capsys, step):
    """`lagcons run` whose commit fails (before the swap, and after it while moving the user's
    folders, which swaps back): exit 1, one line saying the folder is untouched; its files,
    links and folders are as they were."""
    scenario, out = earlier_run
    before = state(out)
    monkeypatch.setenv("LAGCONS_TEST_HOOK", f"fail:{step}")
    assert rerun(scenario, out) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the folder is untouched" in err and step[:11] in err
    assert state(out) == before and lagcons_leftovers(out.parent) == []


def test_a_swap_without_rename_exchange(earlier_run, monkeypatch):
    """Where the file system cannot exchange two folders, three journalled renames do the
    same: the new output with the user's entries, nothing left."""
    scenario, out = earlier_run

    def no_exchange(a, b):
        raise OSError(errno.EINVAL, "not supported")

    monkeypatch.setattr(_io.fs, "_exchange", no_exchange)
    user = user_entries(state(out))
    rerun_quick(scenario, out)
    assert t_final_of(out) == 0.05 and user_entries(state(out)) == user
    assert lagcons_leftovers(out.parent) == []


@pytest.mark.parametrize("moment", ["before the first rename", "between", "after the second"])
def test_a_swap_of_renames_killed_midway_is_completed_or_undone(earlier_run, moment):
    """A process killed among the renames of a swap without RENAME_EXCHANGE: the next writer
    puts the previous output back (killed between the two) or clears it (after), from the
    journal in the staging folder's record; the user's entries are all there."""
    scenario, out = earlier_run
    user = user_entries(state(out))
    folder = OutputFolder(out, names=["trajectory.npz"], known=OUTPUTS)
    staging = folder.staging()
    (staging / "trajectory.npz").write_bytes(b"new")
    entry = {"size": 3, "sha256": hashlib.sha256(b"new").hexdigest()}
    doc = {"format": "lagcons-output", "version": 1, "files": {"trajectory.npz": entry}}
    (staging / MANIFEST).write_text(json.dumps(doc))
    survey = folder._survey(folder.known)
    plan = folder._plan(survey, frozenset(["trajectory.npz"]), True)
    folder._link(staging, survey, plan, ["trajectory.npz"])
    old = out.parent / f".{out.name}.deadbeef{_io._STAGING_SUFFIX}"
    # the journal as _swap writes it, left by a process that no longer exists
    _io._write_record(staging, {**folder._record, "old": old.name, "pid": 2**22 + 1})
    folder._lock.release()
    os.mkdir(old)
    if moment != "before the first rename":
        os.rename(out, old)
    if moment == "after the second":
        os.rename(staging, out)
    rerun_quick(scenario, out, 0.2)
    assert t_final_of(out) == 0.2 and user_entries(state(out)) == user
    assert lagcons_leftovers(out.parent) == []


@pytest.mark.parametrize("phase", ["commit.carry", "commit.swap", "commit.move", "commit.clean"])
def test_a_run_killed_mid_commit_is_cleaned_up_by_the_next(earlier_run, phase):
    """SIGKILL at a step of the commit (paused there by the test hook): the folder holds the
    old output or the new one, never a mix; the next run returns every user entry to the
    folder, removes what the killed run left, and leaves nothing beside the folder."""
    scenario, out = earlier_run
    user = user_entries(state(out))
    flag = out.parent / "paused"
    env = {**ENV, "LAGCONS_TEST_HOOK": f"pause:{phase}:{flag}"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", "run", str(scenario), "--out", str(out)]
        + ["--quiet", "--t-final", "0.05"],
        env=env,
        stderr=subprocess.PIPE,
    )
    wait_for(lambda: flag.exists() or proc.poll() is not None, what=phase)
    proc.kill()
    proc.wait(timeout=30)
    flag.unlink()
    manifest = json.loads((out / MANIFEST).read_text())  # a consistent folder at every step
    for name, info in manifest["files"].items():
        assert _io._digest(out / name) == info["sha256"], name
    rerun_quick(scenario, out, 0.2)
    assert t_final_of(out) == 0.2 and user_entries(state(out)) == user
    assert lagcons_leftovers(out.parent) == []


def test_a_full_disk_leaves_the_old_output(tmp_path, capsys):
    """On a full file system (a 1 MB tmpfs) a run whose outputs do not fit fails with one
    line and leaves the earlier output as it was; nothing is left beside it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)]
    if subprocess.run(mount, capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        scenario = write_scenario(tmp_path)
        out = disk / "R"
        rerun_quick(scenario, out, 0.1)
        (out / "notes.txt").write_text("mine")
        before = state(out)
        assert rerun(scenario, out, "--html") == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "No space left on device" in err
        assert "the folder is untouched" in err
        assert state(out) == before and lagcons_leftovers(disk) == []
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_an_edited_manifest_cannot_make_lagcons_delete_a_users_file(earlier_run):
    """A manifest edited to list the user's data.csv with its true hash does not make it
    lagcons's (not a name lagcons writes): the rerun keeps it. One edited to list a file of an
    output name with its true hash does (the documented rule): it is replaced."""
    scenario, out = earlier_run
    (out / "data.csv").write_text("my data")
    (out / "playback.html").write_text("my page")
    manifest = json.loads((out / MANIFEST).read_text())
    for name in ("data.csv", "playback.html"):
        data = (out / name).read_bytes()
        manifest["files"][name] = {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    (out / MANIFEST).write_text(json.dumps(manifest))
    rerun_quick(scenario, out)
    assert (out / "data.csv").read_text() == "my data"
    assert not (out / "playback.html").exists()
    assert "data.csv" not in json.loads((out / MANIFEST).read_text())["files"]


HOSTILE_NAMES = [
    "../../escaped",
    "/tmp/absolute",
    "",
    " ",
    ".",
    "..",
    "a/b",
    "a\\\\b",
    ".hidden",
    "CON",
    "nul.txt",
    " padded",
    "\\u001b[2Jclear",
    "bidi\\u202eevil",
    "x" * 250,
]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_a_name_is_one_folder_name(tmp_path, monkeypatch, capsys, name):
    """A scenario's or a study's name that is not a single folder name (separators, '..',
    empty, control characters, reserved, too long) is refused with one line naming the key
    and the rule; nothing is written anywhere."""
    monkeypatch.chdir(tmp_path)
    scenario = write_scenario(tmp_path, SHORT.replace('name = "short"', f'name = "{name}"'))
    assert main(["run", str(scenario), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "key 'name'" in err and "a single folder name" in err
    assert "\x1b" not in err and "\u202e" not in err
    (tmp_path / "good.toml").write_text(textwrap.dedent(SHORT))
    study = tmp_path / "study.toml"
    study.write_text(f'scenario = "good.toml"\nname = "{name}"\n[grid]\n"controller.K" = [20.0]\n')
    assert main(["sweep", str(study), "--out", "S", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert str(study) in err and "key 'name'" in err and "a single folder name" in err
    assert sorted(os.listdir(tmp_path)) == ["good.toml", "my.toml", "study.toml"]
    assert not Path("/tmp/absolute").exists() and not (tmp_path.parent / "escaped").exists()


def test_an_unusual_but_good_name_makes_its_folder(tmp_path, monkeypatch):
    """A name with spaces, a colon and non-ASCII letters is a folder name: the run is written
    under lagcons-runs/ by that name."""
    monkeypatch.chdir(tmp_path)
    name = "Sim 1: paper (α)"
    write_scenario(tmp_path, SHORT.replace('name = "short"', f'name = "{name}"'))
    assert main(["run", "my.toml", "--quiet", "--t-final", "0.05"]) == 0
    assert (tmp_path / "lagcons-runs" / name / "summary.json").is_file()


def test_the_record_reproduces_the_run(tmp_path):
    """The scenario.toml beside a run is the scenario that ran: --t-final applied (with a note,
    the file's comments kept), relative urdf paths made absolute; rerun from elsewhere it gives
    a bit-identical trajectory."""
    arm = Path(lagcons.paper_arm_paths("vertical")[2])
    (tmp_path / "arms").mkdir()
    shutil.copy(arm, tmp_path / "arms" / "arm.urdf")
    text = SHORT.replace("paper_arm = 2", 'urdf = "arms/arm.urdf"  # my own arm')
    scenario = write_scenario(tmp_path, text)
    out = tmp_path / "R"
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--t-final", "0.3"]) == 0
    record = (out / "scenario.toml").read_text()
    assert "t_final = 0.3 (from the command line)" in record and "# my own arm" in record
    assert f'urdf = "{tmp_path / "arms" / "arm.urdf"}"' in record
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(out / "scenario.toml", elsewhere / "again.toml")
    rerun_quick(elsewhere / "again.toml", tmp_path / "R2", 0.3)  # the record's own t_final
    a = lagcons.Trajectory.load(out / "trajectory.npz")
    b = lagcons.Trajectory.load(tmp_path / "R2" / "trajectory.npz")
    for key in ("t", "q", "v", "tau"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overrides"] == {"t_final": 0.3}


def test_names_and_values_echoed_to_a_terminal_are_escaped(tmp_path):
    """Escape sequences, carriage returns and bidirectional overrides in a file's path and a
    robot's name reach stdout and stderr escaped (\\x1b, \\u202e), never raw."""
    evil = tmp_path / "evil\x1b]0;pwned\x07.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "lagcons.cli", "run", str(evil)], capture_output=True, env=ENV
    )
    assert proc.returncode == 1 and b"\x1b" not in proc.stderr and b"\x07" not in proc.stderr
    assert b"evil\\x1b]0;pwned\\x07.toml" in proc.stderr
    text = SHORT.replace("paper_arm = 1", 'paper_arm = 1\nname = "arm\\u001b[31m\\r\\u202eevil"')
    scenario = write_scenario(tmp_path, text)
    proc = subprocess.run(
        [sys.executable, "-m", "lagcons.cli", "run", str(scenario), "--out", str(tmp_path / "o")]
        + ["--t-final", "0.05"],
        capture_output=True,
        env=ENV,
    )
    assert proc.returncode == 0, proc.stderr
    for stream in (proc.stdout, proc.stderr):
        assert not any(c in stream.decode() for c in "\x1b\x07\u202e"), stream
        assert b"\r" not in stream.replace(b"\r[", b"")  # the progress bar's own
    assert b"arm\\x1b[31m\\x0d\\u202eevil" in proc.stdout


# -- issue 23: signals at every moment, leftovers, concurrent writers, outside meshes -------

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def cli_run(
    scenario: Path, out: Path, *extra: str, env: dict | None = None, html: bool = True
) -> subprocess.Popen:
    """`lagcons run` of ``scenario`` into ``out`` (t_final 0.3, the page too), a subprocess."""
    return subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", "run", str(scenario), "--out", str(out)]
        + ["--quiet", "--t-final", "0.3", *(["--html"] if html else []), *extra],
        env=env or ENV,
        stderr=subprocess.PIPE,
        text=True,
    )


def check_stopped(proc: subprocess.Popen, sig: int, out: Path, before: dict, err: str) -> str:
    """A stopped run's promises: 128 + signal and one line naming it; the folder untouched
    or the complete new output, as the line says; nothing left beside it. Which it was."""
    if proc.returncode == 0:  # it ended before the signal came
        assert err == "" and t_final_of(out) == 0.3
        return "done"
    assert proc.returncode == 128 + sig, err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("lagcons "), err
    assert (signal.Signals(sig).name in err) if sig != signal.SIGINT else "interrupted" in err
    if f"the new output is complete in {str(out)!r}" in err:
        manifest = json.loads((out / MANIFEST).read_text())
        assert t_final_of(out) == 0.3 and set(manifest["files"]) <= set(OUTPUTS[:-1])
        assert set(run_outputs(html=False)) <= set(manifest["files"])
        for name, info in manifest["files"].items():
            assert _io._digest(out / name) == info["sha256"], name
        assert user_entries(state(out)) == user_entries(before)
        outcome = "new"
    else:
        assert "no output folder was changed" in err, err
        assert state(out) == before
        outcome = "old"
    assert lagcons_leftovers(out.parent) == []
    return outcome


RUN_PHASES = [
    "run.setup",
    "run.integrate",
    "run.write",
    "commit.hash",
    "commit.check",
    "commit.swap",
    "commit.move",
]


@pytest.mark.parametrize("phase", RUN_PHASES)
def test_a_signal_in_every_phase_of_a_run(earlier_run, phase):
    """A signal (seeded choice of SIGINT/SIGTERM/SIGHUP) while a run into an earlier output
    is paused at each phase, from its set-up to the move-in and clean-up: the documented code
    and one line; before the commit's checks the folder is untouched, from them on the move-in
    finishes first and the new output is complete, as the line says."""
    scenario, out = earlier_run
    before = state(out)
    sig = SIGNALS[RUN_PHASES.index(phase) % 3]
    flag = out.parent / "paused"
    hook = {**ENV, "LAGCONS_TEST_HOOK": f"pause:{phase}:{flag}"}
    proc = cli_run(scenario, out, env=hook, html=False)
    wait_for(lambda: flag.exists() or proc.poll() is not None, what=phase)
    proc.send_signal(sig)
    time.sleep(0.1)
    flag.unlink()
    _, err = proc.communicate(timeout=120)
    outcome = check_stopped(proc, sig, out, before, err)
    held = phase.startswith("commit.") and phase != "commit.hash"
    assert outcome == ("new" if held else "old"), (phase, err)


RANDOM_CASES = 4  # in the default suite; the slow one runs 8 more


def handles_stop_signals(pid: int) -> bool:
    """Whether process ``pid`` catches SIGTERM and SIGHUP (SigCgt in /proc): lagcons has
    begun (lagcons._early, first in the package's imports, installs its handlers)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True  # gone: it began and ended
    mask = int(status.split("SigCgt:")[1].split()[0], 16)
    return all(mask >> (sig - 1) & 1 for sig in (signal.SIGTERM, signal.SIGHUP))


def random_signal_cases(tmp_path: Path, template: Path, seed: int, cases: int) -> dict[str, int]:
    """``cases`` runs into an earlier output, each sent a random stop signal at a random
    moment over a whole run (seeded); every one checked by :func:`check_stopped`."""
    rng = np.random.default_rng(seed)
    scenario = write_scenario(tmp_path)
    out = tmp_path / "R"
    t0 = time.monotonic()
    timing = cli_run(scenario, tmp_path / "timing")
    timing.communicate(timeout=120)
    length = time.monotonic() - t0
    shutil.rmtree(tmp_path / "timing")
    seen: dict[str, int] = {}
    for _ in range(cases):
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(template, out, symlinks=True)
        before = state(out)
        sig = SIGNALS[int(rng.integers(3))]
        proc = cli_run(scenario, out)
        # from when lagcons handles the signals on: before, the interpreter itself starts
        # (the first ~0.1 s; lagcons has not run a line yet)
        wait_for(functools.partial(handles_stop_signals, proc.pid), what="lagcons to begin")
        time.sleep(float(rng.uniform(0.0, 1.1 * length)))
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        outcome = check_stopped(proc, sig, out, before, err)
        seen[outcome] = seen.get(outcome, 0) + 1
    return seen


def test_signals_at_random_moments(tmp_path, template_run):
    """A few runs (seeded) stopped at a random moment of their life each keep every promise
    of :func:`check_stopped` (more in the slow test)."""
    seen = random_signal_cases(tmp_path, template_run, seed=23, cases=RANDOM_CASES)
    assert sum(seen.values()) == RANDOM_CASES


@pytest.mark.slow
def test_signals_at_many_random_moments(tmp_path, template_run):
    """Eight more runs stopped at random moments (another seed): every promise kept."""
    seen = random_signal_cases(tmp_path, template_run, seed=2023, cases=8)
    assert sum(seen.values()) == 8 and seen.get("old", 0) > 0


@pytest.mark.parametrize(
    "phase, count, complete",
    [("run.integrate", 1, 0), ("commit.swap", 2, 2), ("run.integrate", 2, 1)],
    ids=["first-run", "second-move-in", "second-run"],
)
def test_a_signal_in_the_demo(tmp_path, phase, count, complete):
    """`lagcons demo` stopped in its first simulation, in the move-in of its second, or in
    the second's simulation: 143 and one line naming the folders complete (0, 2 or 1); the
    others do not exist; nothing is left."""
    flag = tmp_path / "paused"
    out = tmp_path / "demo"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", "demo", "--out", str(out), "--quiet"]
        + ["--no-html", "--t-final", "0.2"],
        env={**ENV, "LAGCONS_TEST_HOOK": f"pause:{phase}@{count}:{flag}"},
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: flag.exists() or proc.poll() is not None, 120, phase)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.1)
    flag.unlink(missing_ok=True)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 143 and err.count("\n") == 1, err
    written = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert len(written) == complete, (written, err)
    for name in written:
        assert f"{str(out / name)!r}" in err
        assert (out / name / MANIFEST).is_file()
    assert ("no output folder was changed" in err) == (complete == 0)
    assert lagcons_leftovers(out) == [] and lagcons_leftovers(tmp_path) == []


def test_killed_at_random_moments_then_one_clean_run(tmp_path, template_run):
    """Runs killed outright (SIGKILL) at random moments, again and again into one folder
    (seeded), leave what they must; one clean run afterwards leaves the parent holding only
    the output (the user's entries in it intact): no staging folder, nested or not, no
    record, no lock file."""
    rng = np.random.default_rng(7)
    scenario = write_scenario(tmp_path)
    out = tmp_path / "R"
    shutil.copytree(template_run, out, symlinks=True)
    user = user_entries(state(out))
    for _ in range(5):
        proc = cli_run(scenario, out)
        time.sleep(float(rng.uniform(0.3, 4.0)))
        proc.kill()
        proc.communicate(timeout=60)
    # a nested leftover of an older lagcons (a staging folder of a staging folder)
    dead = {"pid": 2**22 + 1, "host": socket.gethostname(), "boot": _io._boot_id()}
    outer = tmp_path / f".R.olderabc{_io._STAGING_SUFFIX}"
    nested = tmp_path / f".{outer.name}.nestedab{_io._STAGING_SUFFIX}"
    for folder, target in ((outer, "R"), (nested, outer.name)):
        folder.mkdir()
        (folder / "graphs.png").write_bytes(b"png")
        _io._write_record(folder, {**dead, "target": target, "phase": "writing"})
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--t-final", "0.2"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["R", "my.toml"]
    assert user_entries(state(out)) == user and t_final_of(out) == 0.2


@pytest.mark.parametrize("round_", range(2))
def test_two_runs_into_one_folder_at_the_same_instant(earlier_run, round_):
    """Two `lagcons run` into the same --out released at the same instant (each paused at its
    set-up, then both let go): one wins, the other is refused with one line naming the winner;
    the folder is the winner's complete output, never a mix; nothing is left."""
    scenario, out = earlier_run
    flags = [out.parent / f"go{k}" for k in range(2)]
    procs = [
        cli_run(scenario, out, env={**ENV, "LAGCONS_TEST_HOOK": f"pause:run.setup:{flag}"})
        for flag in flags
    ]
    wait_for(lambda: all(f.exists() for f in flags), what="both at their start")
    for flag in flags:
        flag.unlink()
    errs = [p.communicate(timeout=180)[1] for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 1], errs
    loser = [e for p, e in zip(procs, errs) if p.returncode == 1][0]
    winner = [p for p in procs if p.returncode == 0][0]
    assert loser.count("\n") == 1 and f"another lagcons process {winner.pid}" in loser
    manifest = json.loads((out / MANIFEST).read_text())
    assert set(manifest["files"]) == set(OUTPUTS[:-1]) and t_final_of(out) == 0.3
    for name, info in manifest["files"].items():
        assert _io._digest(out / name) == info["sha256"], name
    assert lagcons_leftovers(out.parent) == []


SWEEP_PHASES = ["sweep.start", "sweep.row", "sweep.close"]


@pytest.mark.parametrize("phase", SWEEP_PHASES)
def test_a_signal_in_every_phase_of_a_sweep(tmp_path, phase):
    """A sweep stopped while its cluster starts, while it writes a row, and while its cluster
    closes (the signal waits for the start and the close): the documented code and one line;
    every row on disk is whole; no worker process, scratch folder or lock is left."""
    study = tmp_path / "study.toml"
    grid = '[grid]\n"controller.alpha" = [1.0, 2.0, 3.0]\n'
    study.write_text(f'scenario = "paper_switching"\nt_final = 0.5\n{grid}')
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    flag = tmp_path / "paused"
    sig = SIGNALS[SWEEP_PHASES.index(phase) % 3]
    proc = subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", "sweep", str(study), "--out", str(tmp_path / "out")]
        + ["--workers", "1", "--quiet"],
        env={**ENV, "TMPDIR": str(tmp), "LAGCONS_TEST_HOOK": f"pause:{phase}:{flag}"},
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    wait_for(lambda: flag.exists() or proc.poll() is not None, 180, phase)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    time.sleep(0.2)
    flag.unlink()
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 128 + sig and err.count("\n") == 1, err
    assert "rows are kept" in err and "Traceback" not in err
    for row in (tmp_path / "out" / "runs").glob("*"):
        json.loads(row.read_text())  # whole
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("a worker process is left")
    assert list(tmp.iterdir()) == [] and lagcons_leftovers(tmp_path) == []


def mesh_robot(tmp_path: Path, mesh: str) -> Path:
    """The short scenario, its three arms a paper arm whose pedestal is the mesh ``mesh``
    (a URDF path), the URDF three folders deep in tmp_path/deep."""
    folder = tmp_path / "deep" / "a" / "b" / "robot"
    folder.mkdir(parents=True, exist_ok=True)
    urdf = Path(lagcons.paper_arm_paths("horizontal")[0]).read_text()
    (folder / "arm.urdf").write_text(
        urdf.replace('<box size="0.12 0.12 0.3" />', f'<mesh filename="{mesh}" />', 1)
    )
    scenario = folder / "mesh.toml"
    text = SHORT.replace("t_final = 0.5", "t_final = 0.1")
    for k in range(3):
        text = text.replace(f"paper_arm = {k}", 'urdf = "arm.urdf"')
    scenario.write_text(textwrap.dedent(text))
    return scenario


def a_mesh(where: Path) -> Path:
    """A real mesh file (one of example-robot-data's) copied into ``where``."""
    import sysconfig

    share = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data"
    source = share / "robots/cassie_description/meshes/pelvis.stl"
    where.mkdir(parents=True, exist_ok=True)
    shutil.copy(source, where / "scan.stl")
    return where / "scan.stl"


@pytest.mark.parametrize("form", ["absolute", "file-uri"])
def test_meshes_from_outside_the_robot_need_permission(tmp_path, capsys, form):
    """A URDF naming a mesh outside its folder and package directories (an absolute path, a
    file:// URI): `run --html` is refused before the run, one line naming the file and the
    option; with --allow-outside-meshes it is embedded, and the page's manifest and the
    summary list it (outside); `play` refuses it likewise."""
    secret = a_mesh(tmp_path / "elsewhere")
    scenario = mesh_robot(tmp_path, str(secret) if form == "absolute" else secret.as_uri())
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--html", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(secret) in err and "--allow-outside-meshes" in err
    assert not out.exists() and lagcons_leftovers(tmp_path) == []
    argv = ["run", str(scenario), "--out", str(out), "--html", "--quiet", "--allow-outside-meshes"]
    assert main(argv) == 0
    listed = json.loads((out / "summary.json").read_text())["meshes"]
    assert listed == [{"path": str(secret), "robots": ["arm"], "outside": True}]
    page = (out / "playback.html").read_text()
    manifest = json.loads(
        re.search(r'id="lagcons-manifest">(.*?)</script>', page, re.S)
        .group(1)
        .replace("<\\/", "</")
    )
    assert manifest["meshes"] == [{"path": str(secret), "outside": True}]
    assert main(["play", str(out), "--no-browser", "--seconds", "0"]) == 1
    assert "--allow-outside-meshes" in capsys.readouterr().err


def test_meshes_inside_the_robot_are_listed(tmp_path):
    """A mesh beside the URDF is embedded without asking and listed as inside."""
    folder = tmp_path / "deep" / "a" / "b" / "robot"
    mesh = a_mesh(folder / "meshes")
    scenario = mesh_robot(tmp_path, "meshes/scan.stl")
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--html", "--quiet"]) == 0
    listed = json.loads((out / "summary.json").read_text())["meshes"]
    assert listed == [{"path": str(mesh), "robots": ["arm"], "outside": False}]
