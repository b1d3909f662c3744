"""Scenario files' network keys (issue 20): delay models, [communication], control_period.

A key read from a file runs exactly what the same objects passed to ``simulate`` run;
the record's delays read back give the same run; every bad value names its key.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

import lagcons
from lagcons.errors import ScenarioError
from lagcons.scenario import load_scenario
from lagcons.study.spec import read_study

# three arms on a ring (every edge exists), 0.6 s: long enough for delayed messages
BASE = """
t_final = 0.6
dt = 0.005
{top}
[controller]
alpha = 3.0
K = 30.0
Gamma = 6.0
[topology]
kind = "fixed"
[[topology.graphs]]
edges = [[1, 0], [2, 1], [0, 2]]
[[robots]]
paper_arm = 0
q0 = [0.5, 0.2]
[[robots]]
paper_arm = 1
q0 = [-0.4, 0.6]
[[robots]]
paper_arm = 2
q0 = [0.1, -0.7]
{tables}
"""
RING = [(1, 0), (2, 1), (0, 2)]


def scenario(tmp_path: Path, top: str = "", tables: str = "") -> Path:
    path = tmp_path / "net.toml"
    path.write_text(BASE.format(top=textwrap.dedent(top), tables=textwrap.dedent(tables)))
    return path


def run_file(path: Path) -> lagcons.Trajectory:
    built = load_scenario(path).build()
    return lagcons.simulate(built.robots, built.controller, built.topology, **built.simulate_kwargs)


def run_direct(path_for_fleet: Path, **network) -> lagcons.Trajectory:
    """The file's fleet with the network given to simulate directly."""
    built = load_scenario(path_for_fleet).build()
    kwargs = {**built.simulate_kwargs, "delays": None, "communication": None}
    kwargs["control_period"] = None
    kwargs.update(network)
    return lagcons.simulate(built.robots, built.controller, built.topology, **kwargs)


def test_a_delay_model_on_every_edge_is_the_model_passed_to_simulate(tmp_path):
    path = scenario(
        tmp_path,
        tables="""
        [delays]
        kind = "sinusoidal"
        mean = 0.1
        amplitude = 0.04
        period = 0.3
        phase = 0.5
        """,
    )
    model = lagcons.SinusoidalDelay(0.1, 0.04, 0.3, phase=0.5)
    a, b = run_file(path), run_direct(path, delays=model)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.settings["delay_model"] == model.describe()
    assert not np.array_equal(a.q, run_direct(path, delays=0.1).q)  # the model mattered


def test_per_edge_delays_with_a_default_and_the_record_read_back(tmp_path):
    path = scenario(
        tmp_path,
        tables="""
        [delays]
        kind = "random"
        mean = 0.1
        amplitude = 0.05
        correlation_time = 0.2
        seed = 4
        [delays.edges]
        "2,1" = 0.02
        "0,2" = { kind = "sinusoidal", mean = 0.08, amplitude = 0.03, period = 0.25 }
        """,
    )
    random = lagcons.RandomDelay(0.1, 0.05, 0.2, seed=4)
    direct = {
        (1, 0): random,
        (2, 1): 0.02,
        (0, 2): lagcons.SinusoidalDelay(0.08, 0.03, 0.25),
    }
    a = run_file(path)
    np.testing.assert_array_equal(a.q, run_direct(path, delays=direct).q)
    # the record's delays, pasted back as [delays.edges], give the same run
    recorded = a.settings["delays"]
    assert set(recorded) == {"1,0", "2,1", "0,2"}
    edges = "\n".join(
        f'"{key}" = {{ {", ".join(f"{k} = {_toml(v)}" for k, v in model.items())} }}'
        for key, model in recorded.items()
    )
    again = scenario(tmp_path, tables=f"[delays.edges]\n{edges}\n")
    np.testing.assert_array_equal(run_file(again).q, a.q)


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def test_edges_only_leaves_the_others_undelayed_and_a_matrix_still_works(tmp_path):
    only = scenario(tmp_path, tables='[delays.edges]\n"1,0" = 0.05\n')
    np.testing.assert_array_equal(run_file(only).q, run_direct(only, delays={(1, 0): 0.05}).q)
    matrix = scenario(tmp_path, top="delays = [[0, 0, 0.1], [0.05, 0, 0], [0, 0.2, 0]]")
    m = np.array([[0, 0, 0.1], [0.05, 0, 0], [0, 0.2, 0]])
    np.testing.assert_array_equal(run_file(matrix).q, run_direct(matrix, delays=m).q)


def test_communication_and_sampled_data_control_are_what_simulate_takes(tmp_path):
    path = scenario(
        tmp_path,
        top="control_period = 0.005\ndelays = 0.02",
        tables="""
        [communication]
        period = [0.02, 0.03, 0.025]
        offset = 0.001
        jitter = 0.004
        seed = 7
        loss = { kind = "gilbert_elliott", p_good_bad = 0.2, p_bad_good = 0.5, seed = 2 }
        """,
    )
    comm = lagcons.Communication(
        tuple(lagcons.Transmission(p, 0.001, 0.004, 7) for p in (0.02, 0.03, 0.025)),
        lagcons.GilbertElliott(0.2, 0.5, seed=2),
    )
    a = run_file(path)
    b = run_direct(path, delays=0.02, communication=comm, control_period=0.005)
    np.testing.assert_array_equal(a.q, b.q)
    sent, lost = a.settings["communication"]["sent"], a.settings["communication"]["lost"]
    assert sum(sent) > 50 and 0 < sum(lost) < sum(sent)
    assert a.settings["control_period"] == 0.005


def test_bernoulli_loss_probability_is_a_study_key(tmp_path):
    path = scenario(
        tmp_path, tables='[communication]\nperiod = 0.02\nloss = { kind = "bernoulli", p = 0.0 }\n'
    )
    study = tmp_path / "study.toml"
    study.write_text(
        f'scenario = "{path}"\n[grid]\n"communication.loss.p" = [0.0, 0.5]\n'
        '"communication.period" = [0.02, 0.04]\n'
    )
    spec = read_study(study)
    assert len(spec.runs) == 4
    lossy = [r for r in spec.runs if r.overrides["communication.loss.p"] == 0.5][0]
    sc = spec.scenario_of(lossy)
    assert sc.communication is not None and sc.communication.loss.p == 0.5
    bad = tmp_path / "bad.toml"
    bad.write_text(f'scenario = "{path}"\n[grid]\n"communication.loss.p" = [0.5, 1.5]\n')
    with pytest.raises(ScenarioError, match=r"grid\.communication\.loss\.p.*not a probability"):
        read_study(bad)


@pytest.mark.parametrize(
    "top, tables, key, fragment",
    [
        ("", '[delays]\nkind = "sinus"\n', "delays.kind", "'sinus' is not one of"),
        ("", "[delays]\nmean = 0.1\n", "delays.kind", "needs kind"),
        ("", "[delays]\n", "delays", "empty delays table"),
        (
            "",
            '[delays]\nkind = "sinusoidal"\nmean = 0.1\namplitude = 0.2\nperiod = 1.0\n',
            "delays",
            "amplitude 0.2 s > mean 0.1 s",
        ),
        ("", '[delays]\nkind = "constant"\nT = 0.1\nperiod = 1\n', "delays.period", "unknown"),
        ("", '[delays]\nkind = "sinusoidal"\nmean = 0.1\namplitude = 0.0\n', "delays", "period"),
        ("", '[delays.edges]\n"1-0" = 0.1\n', "delays.edges.1-0", "not an edge 'i,j'"),
        ("", '[delays.edges]\n"5,0" = 0.1\n', "delays.edges.5,0", "3 graph vertices"),
        ("", '[delays.edges]\n"1,0" = -0.1\n', "delays.edges.1,0", "negative"),
        ("", '[delays.edges]\n"0,1" = 0.1\n', "delays", "no graph of the topology has"),
        ("", '[delays.edges]\n"1,0" = 0.001\n', "delays", "shorter than dt"),
        ("delays = [[0, 1], [1, 0]]", "", "delays", "2 x 2 matrix for 3 robots"),
        ("", "[communication]\njitter = 0.01\n", "communication.period", "needs a period"),
        ("", "[communication]\nperiod = 0.02\njitter = 0.03\n", "communication", "jitter"),
        ("", "[communication]\nperiod = 0.001\n", "communication", "less than the step"),
        ("", "[communication]\nperiod = [0.02, 0.02]\n", "communication.period", "2 values"),
        ("", "[communication]\nperiod = 0.02\nrate = 3\n", "communication.rate", "unknown"),
        (
            "",
            '[communication]\nperiod = 0.02\nloss = { kind = "bernoulli", p = 1.5 }\n',
            "communication.loss",
            "not a probability",
        ),
        (
            "",
            '[communication]\nperiod = 0.02\nloss = { kind = "burst", p = 0.1 }\n',
            "communication.loss.kind",
            "'burst' is not one of",
        ),
        (
            "",
            '[communication]\nperiod = 0.02\nloss = { kind = "gilbert_elliott", p_bad_good = 1 }\n',
            "communication.loss",
            "needs p_good_bad",
        ),
        ("control_period = 0.001", "", "control_period", "shorter than the step"),
        ("control_period = -1", "", "control_period", "not > 0"),
    ],
)
def test_bad_network_keys_name_the_key(tmp_path, top, tables, key, fragment):
    path = scenario(tmp_path, top=top, tables=tables)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path).build()
    assert info.value.key == key, str(info.value)
    assert fragment in str(info.value)


def test_sampled_links_accept_delays_below_the_step(tmp_path):
    """With sampled communication a message is an event: a delay < dt is allowed."""
    path = scenario(tmp_path, top="delays = 0.002", tables="[communication]\nperiod = 0.02\n")
    traj = run_file(path)
    assert np.isfinite(traj.q).all()


def test_per_edge_loss_overrides_the_default_and_unlisted_edges_keep_it(tmp_path):
    path = scenario(
        tmp_path,
        tables="""
        [communication]
        period = 0.01
        [communication.loss]
        kind = "bernoulli"
        p = 0.1
        seed = 5
        [communication.loss.edges]
        "2,1" = { kind = "bernoulli", p = 1.0 }
        """,
    )
    traj = run_file(path)
    per_edge = {tuple(e["edge"]): e for e in lagcons.summarize(traj)["network"]["per_edge"]}
    assert per_edge[(2, 1)]["lost"] == per_edge[(2, 1)]["sent"] > 0  # p = 1 on that edge
    for e in [(1, 0), (0, 2)]:
        assert 0 <= per_edge[e]["lost"] < per_edge[e]["sent"] / 2  # p = 0.1 elsewhere
    loss = {(1, 0): lagcons.BernoulliLoss(0.1, 5), (0, 2): lagcons.BernoulliLoss(0.1, 5)}
    loss[(2, 1)] = lagcons.BernoulliLoss(1.0)
    comm = lagcons.Communication(lagcons.Transmission(0.01), loss)
    np.testing.assert_array_equal(traj.q, run_direct(path, communication=comm).q)
    only = scenario(
        tmp_path,
        tables='[communication]\nperiod = 0.01\n[communication.loss.edges]\n"2,1" = '
        '{ kind = "bernoulli", p = 1.0 }\n',
    )
    lost = {
        tuple(e["edge"]): e["lost"]
        for e in lagcons.summarize(run_file(only))["network"]["per_edge"]
    }
    assert lost[(1, 0)] == lost[(0, 2)] == 0 and lost[(2, 1)] > 0
    bad = scenario(
        tmp_path,
        tables='[communication]\nperiod = 0.01\n[communication.loss.edges]\n"1,2" = '
        '{ kind = "bernoulli", p = 1.0 }\n',
    )
    with pytest.raises(ScenarioError, match="loss names edge") as info:
        load_scenario(bad).build()
    assert info.value.key == "communication"


def test_summary_figures_and_page_name_the_network(tmp_path):
    from lagcons.viz.link_plot import link_of_interest, plot_link, received_signal
    from lagcons.viz.playback.page import _delays_text
    from lagcons.viz.plots import theorem

    lossy = scenario(
        tmp_path,
        top="control_period = 0.005",
        tables="""
        [delays]
        kind = "sinusoidal"
        mean = 0.05
        amplitude = 0.02
        period = 0.2
        [communication]
        period = 0.02
        loss = { kind = "bernoulli", p = 0.3, seed = 1 }
        """,
    )
    traj = run_file(lossy)
    summary = lagcons.summarize(traj)
    net = summary["network"]
    assert net["delays"].startswith("0.05 + 0.02 sin") and not net["within_paper"]
    assert net["messages_sent"] == sum(e["sent"] for e in net["per_edge"]) > 0
    assert net["loss_fraction"] == pytest.approx(net["messages_lost"] / net["messages_sent"])
    text = lagcons.format_summary(summary)
    assert "messages sent, lost (all edges)" in text and "torque held 0.005 s" in text
    assert theorem(traj) == (
        "beyond Theorems 1-3 (time-varying delays, sampled links with loss, sampled-data "
        "control (h = 0.005 s))"
    )
    overlay = _delays_text(traj)
    assert "sin" in overlay and "sampled links with loss" in overlay
    # the link figure: the recorded held message, the edge that lost the largest share
    edge = link_of_interest(traj)
    shares = {tuple(e["edge"]): e["lost"] / e["sent"] for e in net["per_edge"]}
    assert shares[edge] == max(shares.values())
    held, how = received_signal(traj, edge)
    assert how == "recorded" and held.shape == traj.t.shape
    fig = plot_link(traj)
    assert len(fig.axes) == 2 and "lost" in fig.axes[0].get_title()
    import matplotlib.pyplot as plt

    plt.close(fig)
    with pytest.raises(lagcons.LagconsError, match="not an edge of the run's graphs"):
        plot_link(traj, (0, 1))
    # a continuous constant delay: y_j(t - T) read from the record, exactly the shifted
    # record on the grid (T a multiple of the record's step)
    delayed = run_file(scenario(tmp_path, top="delays = 0.1"))
    held, how = received_signal(delayed, (1, 0))
    y = delayed.y[:, 0, 0]
    shift = round(0.1 / 0.005)
    np.testing.assert_allclose(held[shift:], y[:-shift], atol=1e-12)
    assert np.all(held[:shift] == y[0]) and theorem(delayed) == "Theorem 2"
    assert network_words(delayed) == "delays Tij = 0.1 s"
    ideal = run_file(scenario(tmp_path))
    assert _delays_text(ideal) is None and lagcons.summarize(ideal)["network"]["within_paper"]


def network_words(traj) -> str:
    import re

    from lagcons.viz.playback.page import _delays_text

    return re.sub("<[^>]+>", "", _delays_text(traj))


def test_a_run_with_a_network_writes_the_link_figure_and_a_run_without_drops_it(tmp_path):
    from lagcons.scenario import run_scenario

    out = tmp_path / "out"
    run_scenario(load_scenario(scenario(tmp_path, top="delays = 0.05")), out, quiet=True)
    assert (out / "link.png").is_file()
    ideal = tmp_path / "ideal"
    ideal.mkdir()
    plain = scenario(ideal)
    run_scenario(load_scenario(plain), out, quiet=True, force=True)
    assert not (out / "link.png").exists() and (out / "convergence.png").is_file()


def test_a_study_builds_one_delay_model_from_keys_at_the_top_and_in_the_grid(tmp_path):
    """Keys of one table validate together (alone neither is a model); a bad value still
    names its study key."""
    path = scenario(tmp_path, top="delays = 0.1")
    study = tmp_path / "study.toml"
    head = f'scenario = "{path}"\n"delays.kind" = "sinusoidal"\n"delays.mean" = 0.1\n'
    study.write_text(head + '[grid]\n"delays.amplitude" = [0.0, 0.05]\n"delays.period" = [1.0]\n')
    spec = read_study(study)
    sc = spec.scenario_of(spec.runs[1])
    assert isinstance(sc.delays, lagcons.SinusoidalDelay) and sc.delays.amplitude == 0.05
    study.write_text(head + '[grid]\n"delays.amplitude" = [0.0, 0.5]\n"delays.period" = [1.0]\n')
    with pytest.raises(ScenarioError, match="amplitude 0.5 s > mean 0.1 s") as info:
        read_study(study)
    assert info.value.key == "grid.delays.amplitude"
    study.write_text(head + '[grid]\n"delays.amplitude" = [0.0, 0.05]\n')
    with pytest.raises(ScenarioError, match="needs period") as info:
        read_study(study)
    assert info.value.key == "delays.kind"
    study.write_text(head + '"delays.perod" = 1.0\n[grid]\n"delays.amplitude" = [0.0]\n')
    with pytest.raises(ScenarioError, match="unknown key 'perod'") as info:
        read_study(study)
    assert info.value.key == "delays.perod"
