"""Studies: study files, runs on a real Dask cluster, resume, failures, the table and figures."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import lagcons
from lagcons.cli import main
from lagcons.errors import OutputError, ScenarioError
from lagcons.scenario.parse import read_scenario_document
from lagcons.study import load_study, read_study, run_study
from lagcons.study.run import execute_run, run_metrics
from lagcons.study.spec import apply_overrides

SRC = str(Path(lagcons.__file__).resolve().parents[1])
ENV = {**os.environ, "PYTHONPATH": SRC}

#: the issue's small study: a 2 x 2 grid x 2 seeds of a 1 s run of the paper's Simulation 2
SMALL = """
scenario = "paper_switching_delays"
t_final = 1.0
[grid]
"delays" = [0.0, 0.5]
"controller.alpha" = [1.0, 3.0]
[repeat]
"topology.seed" = { range = 2 }
"""


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    """Write a study file into tmp_path."""
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def same(a: object, b: object) -> bool:
    """Equality with NaN equal to NaN (lists elementwise)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


# -- study files -------------------------------------------------------------------------


def test_runs_of_a_grid_with_repeats(tmp_path):
    """A 2 x 2 grid with 2 repeats is 8 runs, repeats innermost, each with a distinct id."""
    study = read_study(write(tmp_path, SMALL))
    assert len(study.runs) == 8
    assert study.axes == ("delays", "controller.alpha", "topology.seed")
    assert [r.varied["topology.seed"] for r in study.runs[:4]] == [0, 1, 0, 1]
    assert len({r.run_id for r in study.runs}) == 8
    assert study.runs[3].overrides == {
        "t_final": 1.0,
        "delays": 0.0,
        "controller.alpha": 3.0,
        "topology.seed": 1,
    }
    scenario = study.scenario_of(study.runs[3])
    assert scenario.controller["alpha"] == 3.0 and scenario.t_final == 1.0


def test_run_ids_are_stable(tmp_path):
    """The same run has the same id in two study files; a changed value changes it."""
    a = read_study(write(tmp_path, SMALL, "a.toml"))
    b = read_study(write(tmp_path, SMALL.replace("[0.0, 0.5]", "[0.5, 2.0]"), "b.toml"))
    ids_a = {r.run_id: dict(r.varied) for r in a.runs}
    ids_b = {r.run_id: dict(r.varied) for r in b.runs}
    shared = set(ids_a) & set(ids_b)
    assert len(shared) == 4 and all(ids_a[k]["delays"] == 0.5 for k in shared)


def test_sampled_designs(tmp_path):
    """[sample] draws count values per key inside the ranges, the same for the same seed."""
    text = """
    scenario = "paper_switching"
    t_final = 1.0
    [sample]
    count = 6
    seed = 3
    "controller.alpha" = { uniform = [1.0, 4.0] }
    "controller.Gamma" = { log_uniform = [0.1, 10.0] }
    [repeat]
    "topology.seed" = [5, 6]
    """
    study = read_study(write(tmp_path, text))
    assert len(study.runs) == 12
    alphas = [r.varied["controller.alpha"] for r in study.runs]
    gammas = [r.varied["controller.Gamma"] for r in study.runs]
    assert all(1.0 <= x <= 4.0 for x in alphas) and all(0.1 <= g <= 10.0 for g in gammas)
    again = read_study(write(tmp_path, text, "again.toml"))
    assert [r.run_id for r in again.runs] == [r.run_id for r in study.runs]


def test_overrides_with_indices():
    """apply_overrides sets dotted keys with list indices and leaves the document as it was."""
    doc = {"robots": [{"paper_arm": 0}, {"paper_arm": 1}], "controller": {"alpha": 3.0}}
    out = apply_overrides(doc, {"robots[1].perturb.spread": 0.2, "controller.K": 5.0})
    assert out["robots"][1]["perturb"] == {"spread": 0.2}
    assert out["controller"] == {"alpha": 3.0, "K": 5.0}
    assert "perturb" not in doc["robots"][1]
    with pytest.raises(ValueError, match=r"no element \[7\]"):
        apply_overrides(doc, {"robots[7].paper_arm": 0})


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (("controller.alpha", "controller.alpah"), "grid.controller.alpah", "did you mean 'alpha'"),
        (("t_final = 1.0", "t_fianl = 1.0"), "t_fianl", "did you mean 't_final'"),
        (("[grid]", "[gird]"), "gird", "did you mean 'grid'"),
        (("[0.0, 0.5]", '["x", 0.5]'), "grid.delays", "'x' is not a number"),
        (("[0.0, 0.5]", "[]"), "grid.delays", "not a non-empty list"),
        (("{ range = 2 }", "{ rnage = 2 }"), "repeat.topology.seed", "did you mean 'range'"),
        (("{ range = 2 }", "{ range = -1 }"), "repeat.topology.seed", "range = -1"),
        (('"paper_switching_delays"', '"paper_swiching"'), "scenario", "no shipped scenario"),
        (("t_final = 1.0", "t_final = -1.0"), "t_final", "is not > 0"),
    ],
)
def test_bad_study_files(tmp_path, capsys, edit, key, words):
    """A bad study file is refused before anything runs, with one line naming the key."""
    path = write(tmp_path, SMALL.replace(*edit))
    with pytest.raises(ScenarioError, match=words) as info:
        read_study(path)
    assert info.value.key == key and info.value.file == str(path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"key '{key}'" in err and words in err
    assert not (tmp_path / "out").exists()


def test_bad_sample_tables(tmp_path):
    """Unknown distributions and empty ranges in [sample] name the key."""
    base = 'scenario = "paper_switching"\n[sample]\ncount = 2\n'
    with pytest.raises(ScenarioError, match="did you mean 'log_uniform'"):
        read_study(write(tmp_path, base + '"controller.K" = { loguniform = [1.0, 2.0] }\n'))
    with pytest.raises(ScenarioError, match="0 < low < high") as info:
        read_study(write(tmp_path, base + '"controller.K" = { log_uniform = [0.0, 2.0] }\n'))
    assert info.value.key == "sample.controller.K"


def test_folder_rules(tmp_path):
    """A folder of other files, or of a changed study, is refused unless force."""
    study = read_study(write(tmp_path, SMALL))
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not a lagcons study"):
        run_study(study, other)
    assert (other / "notes.txt").read_text() == "mine" and len(list(other.iterdir())) == 1
    with pytest.raises(lagcons.InvalidArgumentError, match="not a study folder"):
        load_study(other)


# -- running -----------------------------------------------------------------------------


def test_a_failing_run_is_recorded():
    """A run above the RK4 step limit gives a failed row with its error; it does not raise."""
    study_doc = read_scenario_document(lagcons.shipped_scenario("paper_switching"))[0]
    doc = apply_overrides(study_doc, {"t_final": 0.5, "controller.K": 3000.0})
    row = execute_run(doc, str(lagcons.shipped_scenario("paper_switching")), "x", False)
    assert row["status"] == "failed" and row["error_type"] == "StepSizeError"
    assert "stability limit" in row["error"] and "\n" not in row["error"]
    assert math.isnan(row["final_consensus_error"]) and row["converged"] is False


@pytest.mark.slow
def test_local_cluster_matches_simulate(tmp_path):
    """8 runs on a local cluster of 2 workers: 8 rows, metrics bit-identical to simulate."""
    study = read_study(write(tmp_path, SMALL))
    res = run_study(study, tmp_path / "out", workers=2, progress=False)
    assert (res.total, res.ok, res.failed, res.skipped) == (8, 8, 0, 0)
    df = load_study(tmp_path / "out")
    assert len(df) == 8 and (df["status"] == "ok").all()
    assert len(set(df["pid"])) >= 1
    table = __import__("pandas").read_parquet(tmp_path / "out" / "study.parquet")
    assert list(table["run_id"]) == [r.run_id for r in study.runs]
    assert (tmp_path / "out" / "stability_map.png").stat().st_size > 1000
    for run, row in zip(study.runs, df.to_dict("records")):
        built = study.scenario_of(run).build()
        traj = lagcons.simulate(
            built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
        )
        expected = run_metrics(traj)
        summary = lagcons.summarize(traj)
        assert row["final_consensus_error"] == summary["final_consensus_error"]
        assert row["peak_torque_max"] == max(summary["peak_torque"])
        for key, value in expected.items():
            assert same(list(row[key]) if isinstance(value, list) else row[key], value), key
        for key, value in run.varied.items():
            assert row[key] == value


def _free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _gone(pid: int, timeout: float = 20.0) -> bool:
    """Whether the process group ``pid`` has no process left within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_sweep_on_a_scheduler(tmp_path, capsys):
    """--scheduler runs the study on a 'dask scheduler' and one 'dask worker' started here."""
    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = {
        "env": ENV,
        "start_new_session": True,
        "stdout": subprocess.DEVNULL,
        "stderr": subprocess.DEVNULL,
    }
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            **common,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                **common,
            )
        )
        from dask.distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
        path = write(tmp_path, SMALL)
        assert (
            main(
                [
                    "sweep",
                    str(path),
                    "--out",
                    str(tmp_path / "out"),
                    "--scheduler",
                    address,
                    "--quiet",
                ]
            )
            == 0
        )
        df = load_study(tmp_path / "out")
        assert len(df) == 8 and (df["status"] == "ok").all()
        assert set(df["pid"]) == {procs[1].pid}  # every run on the test's worker
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
            p.wait(timeout=30)
    assert all(_gone(p.pid) for p in procs)
    capsys.readouterr()


@pytest.mark.slow
def test_resume_after_interrupt(tmp_path):
    """SIGINT mid-study keeps the finished rows; the rerun computes only the others."""
    text = SMALL.replace("t_final = 1.0", "t_final = 8.0").replace("range = 2", "range = 4")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "lagcons.cli",
            "sweep",
            str(path),
            "--out",
            str(out),
            "--workers",
            "2",
            "--quiet",
        ],
        env=ENV,
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
    )
    rows = out / "runs"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (rows.is_dir() and len(list(rows.glob("*.json")))):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().count("\n") == 0 and "interrupted" in err and "rows are kept" in err
    assert _gone(proc.pid)
    assert not list(rows.glob(".*lagcons-tmp"))
    finished = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in rows.glob("*.json")}
    assert 1 <= len(finished) < 16
    computed: list[str] = []
    study = read_study(path)
    res = run_study(
        study, out, workers=2, progress=False, on_row=lambda r: computed.append(r["run_id"])
    )
    assert res.skipped == len(finished) and res.total == 16
    assert not {f"{i}.json" for i in computed} & set(finished)
    assert len(computed) == 16 - len(finished)
    for name, (mtime, data) in finished.items():
        assert (rows / name).stat().st_mtime_ns == mtime and (rows / name).read_bytes() == data
    assert len(load_study(out)) == 16


@pytest.mark.slow
def test_failures_changed_study_and_redraw(tmp_path, capsys):
    """A failing run is a row; a changed study is refused unless --force; plot-study redraws."""
    text = """
    scenario = "paper_switching"
    t_final = 0.5
    [grid]
    "controller.K" = [30.0, 3000.0]
    """
    path = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    df = load_study(out)
    assert list(df["status"]) == ["ok", "failed"]
    assert df.loc[1, "error_type"] == "StepSizeError"
    # the same command again: nothing to compute
    res = run_study(read_study(path), out, workers=1, progress=False)
    assert res.skipped == 2 and res.ok == 1 and res.failed == 1
    changed = write(tmp_path, text.replace("0.5", "0.6"))
    capsys.readouterr()
    assert main(["sweep", str(changed), "--out", str(out), "--quiet"]) == 1
    assert "another study file" in capsys.readouterr().err
    assert (
        main(["sweep", str(changed), "--out", str(out), "--workers", "1", "--quiet", "--force"])
        == 0
    )
    forced = load_study(out)
    assert list(forced["run_id"]) == [r.run_id for r in read_study(changed).runs]
    assert len(list((out / "runs").glob("*.json"))) == 4  # the old study's rows are kept
    for png in out.glob("*.png"):
        png.unlink()
    (out / "study.parquet").unlink()
    assert main(["plot-study", str(out)]) == 0
    assert (out / "study.parquet").is_file()
    info = json.loads((out / "study.json").read_text())
    assert len(info["runs"]) == 2
    # a row file cut short: plot-study leaves the run out and says which, on stderr
    first = info["runs"][0]["run_id"]
    row_file = out / "runs" / f"{first}.json"
    row_file.write_text(row_file.read_text()[:40])
    capsys.readouterr()
    assert main(["plot-study", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: 1 run row file(s)" in err and first in err and "run the study again" in err
    with pytest.warns(RuntimeWarning, match=first):
        assert list(load_study(out).attrs["unreadable"]) == [first]


def test_load_study_of_partial_rows(tmp_path):
    """load_study reads the rows on disk, in study order, for an unfinished study too."""
    study = read_study(write(tmp_path, SMALL))
    out = tmp_path / "out"
    from lagcons.study.run import _marker

    (out / "runs").mkdir(parents=True)
    (out / "study.json").write_text(json.dumps(_marker(study)))
    for run in (study.runs[5], study.runs[2]):
        row = {"run_id": run.run_id, "index": run.index, "status": "ok", **run.varied}
        (out / "runs" / f"{run.run_id}.json").write_text(json.dumps(row))
    df = load_study(out)
    assert list(df["index"]) == [2, 5] and df.attrs["total"] == 8
    assert np.all(df["delays"].to_numpy() == [0.0, 0.5])


def test_shipped_stability_map_study():
    """examples/stability_map.toml is valid: 5 delays x 4 alphas x 20 seeds = 400 runs."""
    path = Path(__file__).resolve().parents[1] / "examples" / "stability_map.toml"
    study = read_study(path)
    assert len(study.runs) == 400 and list(study.grid) == ["delays", "controller.alpha"]


def test_fitted_decay_and_step_check_in_a_row():
    """fit_decay adds eq. (9)'s fitted l1, l2 and Phi's measured rate; check_step its estimate."""
    path = lagcons.shipped_scenario("paper_switching")
    doc = apply_overrides(read_scenario_document(path)[0], {"t_final": 2.0, "check_step": True})
    row = execute_run(doc, str(path), "x", True)
    assert row["status"] == "ok" and row["l2_fitted"] > 0 and row["l1_fitted"] >= 1
    assert row["phi_decay_rate"] > 0 and row["horizon"] == 2.0
    assert 0 < row["step_max_dq"] < 1e-4 and row["step_ok"] is True
    assert row["peak_torque_max_half"] == pytest.approx(row["peak_torque_max"], rel=1e-3)


def test_fit_decay_keeps_its_former_name(tmp_path):
    """predict_decay (fit_decay's former name) is still read; both at once are refused."""
    for key in ("fit_decay", "predict_decay"):
        text = f'scenario = "paper_switching"\n{key} = true\n[grid]\n"delays" = [0.0]\n'
        assert read_study(write(tmp_path, text)).fit_decay is True
    both = 'scenario = "paper_switching"\nfit_decay = true\npredict_decay = true\n'
    with pytest.raises(lagcons.ScenarioError, match="both given"):
        read_study(write(tmp_path, both + '[grid]\n"delays" = [0.0]\n'))


def test_censored_median_is_not_biased_low():
    """Runs past the horizon count as longer: the Kaplan-Meier median equals the median of the
    uncensored times (while fewer than half are censored); the converged-only median is lower."""
    from lagcons.study.table import censored_times

    rng = np.random.default_rng(3)
    for _ in range(50):
        times = rng.lognormal(3.0, 0.3, size=int(rng.integers(3, 12)))
        horizon = float(np.quantile(times, rng.uniform(0.55, 0.95)))
        seen = np.where(times <= horizon, times, np.nan)
        stats = censored_times(seen, horizon)
        if np.isnan(seen).sum() * 2 < times.size:
            assert stats.median_known and stats.median == pytest.approx(np.median(times))
        if np.isnan(seen).any():
            assert np.median(seen[np.isfinite(seen)]) < np.median(times)
    # half or more censored: only a lower bound is known, and it is said
    stats = censored_times([10.0, np.nan, np.nan], 40.0)
    assert not stats.median_known and stats.median == 40.0 and stats.label() == ">= 40.0 s"


def test_cell_statistics_of_a_censored_cell():
    """A cell where one run of three did not converge shows 19.3 s, not the biased 14.7 s."""
    from lagcons.study.table import cell_statistics

    rows = [
        {
            "index": k,
            "delays": 0.0,
            "time_to_consensus": t,
            "horizon": 40.0,
            "status": "ok",
            "diverged": False,
            "peak_torque_max": 10.0 + k,
        }
        for k, t in enumerate([10.0, 19.3, float("nan")])
    ]
    rows.append(
        {
            "index": 3,
            "delays": 0.0,
            "time_to_consensus": float("nan"),
            "horizon": float("nan"),
            "status": "failed",
            "diverged": True,
            "peak_torque_max": float("nan"),
        }
    )
    cell = cell_statistics(_table(rows, ["delays"]), ["delays"]).iloc[0]
    assert cell["median_time"] == 19.3 and cell["median_known"]
    assert (cell["runs"], cell["failed"], cell["reached"], cell["censored"]) == (4, 1, 2, 1)
    assert not cell["q3_known"] and cell["q3_time"] == 40.0
    assert cell["peak_torque_median"] == 11.0


@pytest.mark.slow
def test_no_scheduler_at_the_address(tmp_path, capsys):
    """--scheduler with nothing listening is one line naming the address, exit code 1."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    path = write(tmp_path, SMALL)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", address]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"no Dask scheduler answers at {address!r}" in err


def _table(rows: list[dict], grid: list[str]) -> object:
    """A study table as load_study returns it, from hand-written rows."""
    import pandas as pd

    df = pd.DataFrame(rows)
    df.attrs.update(name="t", axes={"grid": grid, "sample": [], "repeat": ["topology.seed"]})
    return df


def test_figures_of_one_and_two_keys(tmp_path):
    """One grid key gives metric-vs-key plots; two give a stability map marking bad cells."""
    from lagcons.study.figures import save_study_figures

    nan = float("nan")
    rows = []
    for k, (d, a, ttc, status, div) in enumerate(
        [
            (0.0, 1.0, 3.0, "ok", False),
            (0.0, 1.0, 4.0, "ok", False),
            (0.0, 3.0, nan, "ok", False),  # never converged
            (0.0, 3.0, nan, "ok", False),
            (1.0, 1.0, 9.0, "ok", False),
            (1.0, 1.0, nan, "failed", True),  # diverged
            (1.0, 3.0, 6.0, "ok", False),
            (1.0, 3.0, 7.0, "ok", False),
        ]
    ):
        rows.append(
            {
                "index": k,
                "delays": d,
                "controller.alpha": a,
                "topology.seed": k % 2,
                "time_to_consensus": ttc,
                "final_consensus_error": 1e-4 * (k + 1),
                "status": status,
                "diverged": div,
                "horizon": 10.0,
                "peak_torque_max": 5.0 + k,
            }
        )
    one = save_study_figures(_table(rows, ["delays"]), tmp_path / "one")
    assert sorted(p.name for p in one) == [
        "final_consensus_error_vs_delays.png",
        "peak_torque_max_vs_delays.png",
        "time_to_consensus_vs_delays.png",
    ]
    two = save_study_figures(_table(rows, ["delays", "controller.alpha"]), tmp_path / "two")
    assert [p.name for p in two] == ["stability_map.png"] and two[0].stat().st_size > 5000
    assert save_study_figures(_table(rows, []), tmp_path / "none") == []
    from lagcons.study.figures import _axis_label

    assert _axis_label("delays") == "delays [s]"
    assert _axis_label("controller.alpha") == "controller.alpha [1/s]"
    assert _axis_label("topology.period") == "topology.period [s]"
    assert _axis_label("topology.seed") == "topology.seed"  # no unit


def test_figures_of_failed_runs_only(tmp_path):
    """A table whose runs all failed still gets its figures (no time, no torque: empty cells)."""
    from lagcons.study.figures import save_study_figures

    nan = float("nan")
    rows = [
        {
            "index": k,
            "delays": d,
            "controller.alpha": 1.0,
            "topology.seed": 0,
            "status": "failed",
            "diverged": True,
            "time_to_consensus": nan,
            "final_consensus_error": nan,
            "horizon": nan,
            "peak_torque_max": nan,
        }
        for k, d in enumerate([0.0, 0.5])
    ]
    assert len(save_study_figures(_table(rows, ["delays"]), tmp_path / "one")) == 3
    two = save_study_figures(_table(rows, ["delays", "controller.alpha"]), tmp_path / "two")
    assert [p.name for p in two] == ["stability_map.png"]


def test_scenario_by_path_and_nested_tables(tmp_path, scenario_file):
    """A scenario path relative to the study file, and [grid.controller] tables, are read."""
    scenario_file()  # tmp_path/short.toml, three arms
    text = """
    scenario = "short.toml"
    [controller]
    K = 20.0
    [grid.controller]
    alpha = [1.0, 2.0]
    """
    study = read_study(write(tmp_path, text))
    assert study.scenario_path == (tmp_path / "short.toml").resolve()
    assert [dict(r.overrides) for r in study.runs] == [
        {"controller.K": 20.0, "controller.alpha": 1.0},
        {"controller.K": 20.0, "controller.alpha": 2.0},
    ]
    assert study.scenario_of(study.runs[1]).controller["K"] == 20.0


def test_kept_trajectories_are_the_runs_decimated(tmp_path):
    """trajectories = N keeps each run's trajectory, one sample in N (and the last), as
    runs/<id>.npz; load_run_trajectory and the table's trajectory column find them; it is
    what simulate gives, decimated."""
    text = SMALL.replace('"delays" = [0.0, 0.5]', '"delays" = [0.5]').replace(
        '"controller.alpha" = [1.0, 3.0]', '"controller.alpha" = [3.0]'
    )
    study = read_study(write(tmp_path, "trajectories = 7\n" + text))
    assert study.trajectories == 7 and len(study.runs) == 2
    run_study(study, tmp_path / "out", workers=1, progress=False, figures=False)
    df = load_study(tmp_path / "out")
    for run, path in zip(study.runs, df["trajectory"]):
        kept = lagcons.load_run_trajectory(tmp_path / "out", run.run_id)
        assert path is not None and Path(path).name == f"{run.run_id}.npz"
        built = study.scenario_of(run).build()
        full = lagcons.simulate(
            built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
        )
        expected = full.decimate(7)
        assert kept.t.size == len(range(0, full.t.size, 7)) + (1 if (full.t.size - 1) % 7 else 0)
        assert kept.t[-1] == full.t[-1] and kept.settings["decimated_every"] == 7
        for name in ("t", "q", "v", "tau", "y", "x", "graph_index", "s"):
            np.testing.assert_array_equal(getattr(kept, name), getattr(expected, name))
    with pytest.raises(lagcons.TrajectoryFileError, match="no trajectory file"):
        lagcons.load_run_trajectory(tmp_path / "out", "0123456789abcdef")  # no such run
    kept.save(tmp_path / "elsewhere.npz")  # a trajectory outside runs/: never reached
    for bad in ("nope", "../../elsewhere", f"../runs/{study.runs[0].run_id}", 7):
        with pytest.raises(lagcons.InvalidArgumentError, match="is not a run id") as info:
            lagcons.load_run_trajectory(tmp_path / "out", bad)
        assert repr(bad) in str(info.value) and "16 hex digits" in str(info.value)
    with pytest.raises(ScenarioError, match="trajectories"):
        read_study(write(tmp_path, "trajectories = -1\n" + SMALL, "bad.toml"))


def test_decimate_keeps_the_record_consistent():
    """Trajectory.decimate keeps one sample in N plus the last, every array alike."""
    fleet = lagcons.load_paper_fleet()[:2]
    topo = lagcons.FixedTopology(lagcons.Digraph.from_edges(2, [(1, 0)]))
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    traj = lagcons.simulate(fleet, ctrl, topo, np.zeros((2, 2)), t_final=0.1, dt=0.005)
    thin = traj.decimate(4)
    np.testing.assert_array_equal(thin.t, traj.t[[0, 4, 8, 12, 16, 20]])
    np.testing.assert_array_equal(thin.lyapunov(), traj.lyapunov()[[0, 4, 8, 12, 16, 20]])
    assert traj.decimate(1) is traj
    with pytest.raises(lagcons.InvalidArgumentError, match="every"):
        traj.decimate(0)


# -- issue 23: studies refuse the impossible, Dask keeps to itself ---------------------------


@pytest.mark.parametrize(
    "body, key, words",
    [
        ('[grid]\n"controller.K" = { range = [1, 100001] }', "grid.controller.K", "100,000 values"),
        (
            '[grid]\n"controller.K" = { range = 1001 }\n"controller.alpha" = { range = [1, 1001] }',
            "grid",
            "1,001,000 runs (1,001 x 1,000)",
        ),
        (
            '[sample]\ncount = 1000000000\n"controller.K" = { uniform = [1, 2] }',
            "sample.count",
            "1,000,000,000 samples",
        ),
        (
            '[repeat]\n"topology.seed" = { range = 1000000000000 }',
            "repeat.topology.seed",
            "1,000,000,000,000 values",
        ),
        (
            '[grid]\n"controller.K" = { range = 100 }\n[repeat]\n"topology.seed" = { range = 101 }',
            "grid",
            "10,100 runs (100 x 101)",
        ),
        ("[grid]\n[grid.controller]", "grid", "has no keys"),
        ("[repeat]", "repeat", "has no keys"),
        ('[grid]\n"robots[0].count" = [1000000000]', "grid.robots[0].count", "MAX_ROBOTS"),
    ],
    ids=[
        "axis",
        "product",
        "samples",
        "repeat",
        "grid-x-repeat",
        "empty-grid",
        "empty-repeat",
        "count",
    ],
)
def test_a_study_that_asks_the_impossible_is_refused_before_it_starts(
    tmp_path, capsys, body, key, words
):
    """A study too big (an axis, the product of the design, samples, repeats: more than
    MAX_RUNS runs), with no runs (an empty [grid] or [repeat]) or with an impossible scenario
    is one line naming the key, the number and the limit; no folder, no cluster."""
    path = write(tmp_path, f'scenario = "paper_switching"\n{body}\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"key '{key}'" in err and words in err, err
    assert not (tmp_path / "out").exists()


def test_a_deeply_nested_study_file_is_one_line(tmp_path, capsys):
    """A study file nested thousands of levels deep is one line, not an internal error."""
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nested" in err and "internal error" not in err


@pytest.mark.parametrize(
    "address, words",
    [
        ("", "is not HOST:PORT"),
        ("http://127.0.0.1:8786", "uses http://"),
        ("tcp://127.0.0.1:notaport", "is not HOST:PORT"),
        ("tcp://127.0.0.1:99999", "port 99999, not 1..65535"),
        ("tçp://127.0.0.1:8786", "is not HOST:PORT"),
        ("ucx://127.0.0.1:8786", "uses ucx://"),
        ("tcp://:8786", "is not HOST:PORT"),
    ],
)
def test_scheduler_addresses_are_checked_before_connecting(tmp_path, capsys, address, words):
    """A --scheduler that is not tcp://HOST:PORT (empty, http://, a bad port, non-ASCII) is
    one line naming it and the form, before the study is read or anything connects."""
    path = write(tmp_path, SMALL)
    argv = ["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", address]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and repr(address) in err and words in err, err
    assert "tcp://HOST:PORT" in err and not (tmp_path / "out").exists()


def test_scheduler_address_forms():
    """HOST:PORT means tcp://; tcp and tls keep their scheme; IPv6 hosts are bracketed."""
    from lagcons.study.run import check_scheduler_address

    assert check_scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert check_scheduler_address("TLS://node-1.lab:09") == "tls://node-1.lab:9"
    assert check_scheduler_address("tcp://[::1]:8786") == "tcp://[::1]:8786"


#: a study long enough to watch its cluster: 6 runs of 60 s of the small scenario
LONG = """
scenario = "paper_switching_delays"
t_final = 60.0
[grid]
"controller.alpha" = [1.0, 2.0, 3.0]
[repeat]
"topology.seed" = { range = 2 }
"""


def _tree(pid: int) -> set[int]:
    """``pid`` and every process below it."""
    out, todo = {pid}, [pid]
    while todo:
        parent = todo.pop()
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if int(fields[1]) == parent and int(entry.name) not in out:
                    out.add(int(entry.name))
                    todo.append(int(entry.name))
    return out


def _listeners(pids: set[int]) -> list[str]:
    """The TCP addresses the processes ``pids`` listen on (`ss -ltnp`)."""
    lines = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout.splitlines()
    return [line.split()[3] for line in lines if any(f"pid={p}," in line for p in pids)]


def _sweep(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    """`lagcons sweep` of LONG in a subprocess whose temporary folder is tmp_path/tmp."""
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    proc = subprocess.Popen(
        [sys.executable, "-m", "lagcons.cli", "sweep", str(write(tmp_path, LONG)), "--out"]
        + [str(tmp_path / "out"), "--workers", "2", "--quiet", *extra],
        env={**ENV, "TMPDIR": str(tmp)},
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, tmp


def _wait_for_workers(proc: subprocess.Popen) -> list[str]:
    """Wait until the sweep's two workers listen; their and its listeners."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        listening = _listeners(_tree(proc.pid))
        if len(_tree(proc.pid)) >= 3 and len(listening) >= 5:  # scheduler, 2 nannies, 2 workers
            return listening
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError("the cluster did not start")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_local_cluster_keeps_to_itself(tmp_path, sig):
    """A sweep's local cluster listens on 127.0.0.1 only, serves no dashboard, and keeps its
    scratch space in a private folder of the temporary folder: gone when the sweep is
    stopped (SIGTERM: 143, one line); after a SIGKILL the next sweep removes it."""
    proc, tmp = _sweep(tmp_path)
    listening = _wait_for_workers(proc)
    assert all(a.startswith("127.0.0.1:") for a in listening), listening
    for address in listening:  # no dashboard: nothing answers /status
        try:
            with urllib.request.urlopen(f"http://{address}/status", timeout=5) as resp:
                assert resp.status != 200, address
        except Exception:
            pass
    (scratch,) = tmp.iterdir()
    assert (
        scratch.name.startswith("lagcons-dask-") and stat.S_IMODE(scratch.stat().st_mode) == 0o700
    )
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    assert _gone(proc.pid)
    if sig == signal.SIGTERM:
        assert proc.returncode == 143 and err.count("\n") == 1 and "rows are kept" in err, err
        assert list(tmp.iterdir()) == []
        return
    assert [p.name for p in tmp.iterdir()] == [scratch.name]  # nobody could clean up
    (tmp / "dask-scratch-space").mkdir()  # not lagcons's: kept
    path = write(tmp_path, SMALL, "small.toml")
    done = subprocess.run(
        [sys.executable, "-m", "lagcons.cli", "sweep", str(path), "--out", str(tmp_path / "o2")]
        + ["--workers", "1", "--quiet"],
        env={**ENV, "TMPDIR": str(tmp)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert [p.name for p in tmp.iterdir()] == ["dask-scratch-space"]


def test_the_dashboard_only_when_asked_and_on_loopback(tmp_path):
    """--dashboard prints the dashboard's address, on 127.0.0.1, and it answers there."""
    proc, _ = _sweep(tmp_path, "--dashboard")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("dask dashboard: http://127.0.0.1:"), line
        _wait_for_workers(proc)
        with urllib.request.urlopen(line.split()[-1], timeout=10) as resp:
            assert resp.status == 200
        assert all(a.startswith("127.0.0.1:") for a in _listeners(_tree(proc.pid)))
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # the whole group, as Ctrl-C on a terminal
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.count("\n") == 1 and "Traceback" not in err, err
    assert _gone(proc.pid)


def _external_cluster(port: int) -> list[subprocess.Popen]:
    """A 'dask scheduler' on 127.0.0.1:port and one single-threaded 'dask worker'."""
    dask = str(Path(sys.executable).with_name("dask"))
    common = {
        "env": ENV,
        "start_new_session": True,
        "stdout": subprocess.DEVNULL,
        "stderr": subprocess.DEVNULL,
    }
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            **common,
        )
    ]
    procs.append(
        subprocess.Popen(
            [dask, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"]
            + ["--host", "127.0.0.1"],
            **common,
        )
    )
    from dask.distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(1, timeout=60)
    return procs


def test_a_scheduler_that_dies_mid_study_is_one_line_and_the_study_resumes(tmp_path):
    """The external scheduler and its worker killed mid-study: the sweep ends within seconds
    with one line saying what to do, every finished row kept; the rerun (here on a local
    cluster) computes only the others."""
    port = _free_port()
    procs = _external_cluster(port)
    text = LONG.replace("t_final = 60.0", "t_final = 10.0")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "lagcons.cli", "sweep", str(path), "--out", str(out)]
            + ["--scheduler", f"tcp://127.0.0.1:{port}", "--quiet"],
            env=ENV,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while not list((out / "runs").glob("*.json")) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and err.count("\n") == 1, err
    assert "stopped answering" in err and "rows are kept" in err and "rerun" in err
    finished = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert 1 <= len(finished) < 6
    study = read_study(path)
    res = run_study(study, out, workers=1, progress=False)
    assert res.skipped == len(finished) and res.ok == 6
    assert all((out / "runs" / n).read_bytes() == data for n, data in finished.items())


@pytest.mark.slow
def test_a_scheduler_without_workers_stops_the_study(tmp_path, monkeypatch):
    """A scheduler whose only worker died: after WORKER_WAIT s without a worker the study
    stops (ClusterError naming the address, rows kept)."""
    import lagcons.study.cluster as study_cluster

    monkeypatch.setattr(study_cluster, "WORKER_WAIT", 3.0)
    port = _free_port()
    procs = _external_cluster(port)
    try:
        os.killpg(procs[1].pid, signal.SIGKILL)
        procs[1].wait(timeout=30)
        study = read_study(write(tmp_path, SMALL))
        with pytest.raises(lagcons.ClusterError, match="no Dask worker has been connected"):
            run_study(study, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


def test_two_sweeps_into_one_folder(tmp_path):
    """Two `lagcons sweep` into the same --out at once: the second is refused with one line
    naming the other process; the first completes."""
    path = write(
        tmp_path, SMALL.replace("t_final = 1.0", "t_final = 6.0").replace("range = 2", "range = 1")
    )
    argv = [sys.executable, "-m", "lagcons.cli", "sweep", str(path), "--out", str(tmp_path / "out")]
    first = subprocess.Popen(
        [*argv, "--workers", "1", "--quiet"], env=ENV, stderr=subprocess.PIPE, text=True
    )
    lock = tmp_path / ".out.lagcons-lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    second = subprocess.run(
        [*argv, "--quiet"], env=ENV, capture_output=True, text=True, timeout=120
    )
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert second.returncode == 1 and second.stderr.count("\n") == 1
    assert f"being written by another lagcons process {first.pid}" in second.stderr
    assert len(load_study(tmp_path / "out")) == 4 and not lock.exists()
