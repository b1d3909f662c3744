"""Scenario files: parsing, validation errors, building the simulation (issue 5)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

import lagcons
from lagcons.scenario import load_scenario, shipped_scenario

BASE = """
t_final = 0.2
dt = 0.005
[controller]
alpha = 3.0
K = 30.0
Gamma = 6.0
[topology]
kind = "fixed"
[[topology.graphs]]
edges = [[1, 0]]
[[robots]]
paper_arm = 0
q0 = ["pi/6", 0.5]
[[robots]]
paper_arm = 1
q0 = [-0.5, "-2*pi/3"]
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_shipped_paper_scenarios_match_the_paper():
    """The shipped files hold the paper's q0, gains, 50 ms random switching, dt and delays."""
    s1 = load_scenario(shipped_scenario("paper_switching"))
    s2 = load_scenario(shipped_scenario("paper_switching_delays"))
    built = s1.build()
    q0 = built.simulate_kwargs["q0"]
    np.testing.assert_allclose(q0[4], [-2 * np.pi / 3, -2 * np.pi / 3])
    np.testing.assert_allclose(q0[0], [np.pi / 6, np.pi / 3])
    gains = {"kind": "dynamic_feedback", "alpha": 3.0, "K": 30.0, "Gamma": 6.0}
    assert s1.controller == {**gains, "theta_hat0": "zeros"}
    assert (s1.dt, s1.t_final) == (0.005, 20.0)
    assert isinstance(built.topology, lagcons.RandomSwitching)
    assert built.topology.period == 0.05
    assert built.topology.graphs == lagcons.paper_graphs()
    assert s1.delays is None and s2.delays == 1.0 and s2.t_final == 40.0
    for scenario in (s1, s2):  # the paper's form: horizontal arms, 3 parameters
        assert all(spec.plane == "horizontal" for spec in scenario.robots)
    assert {r.n_parameters for r in built.robots} == {3}
    for stem in ("paper_switching_gravity", "paper_switching_delays_gravity"):
        gravity = load_scenario(shipped_scenario(stem))
        assert all(spec.plane == "vertical" for spec in gravity.robots)
        assert {r.n_parameters for r in gravity.build().robots} == {6}


def test_build_gives_a_runnable_simulation(tmp_path):
    """build() returns robots, gains, topology and kwargs that simulate() accepts."""
    built = load_scenario(write(tmp_path, BASE)).build()
    assert [r.name for r in built.robots] == ["arm0", "arm1"]
    assert built.base_placements is None
    traj = lagcons.simulate(built.robots, built.controller, built.topology, **built.simulate_kwargs)
    np.testing.assert_allclose(traj.q[0], [[np.pi / 6, 0.5], [-0.5, -2 * np.pi / 3]])
    assert traj.t[-1] == pytest.approx(0.2)


def test_count_copies_perturb_and_base_spacing(tmp_path):
    """count makes copies with their own seeds, names, q0 lists and spaced bases."""
    text = BASE.replace(
        '[[robots]]\npaper_arm = 1\nq0 = [-0.5, "-2*pi/3"]\n',
        "[[robots]]\npaper_arm = 1\ncount = 2\nq0 = [[0.1, 0.2], [0.3, 0.4]]\n"
        "perturb = { spread = 0.2, seed = 5 }\nbase = { xyz = [1, 0, 0] }\n"
        "spacing = [0, 2, 0]\n",
    ).replace("edges = [[1, 0]]", "edges = [[1, 0], [2, 1]]")
    s = load_scenario(write(tmp_path, text))
    assert [r.name for r in s.robots] == ["arm0", "arm1-0", "arm1-1"]
    assert [r.perturb for r in s.robots] == [None, (0.2, 5), (0.2, 6)]
    built = s.build()
    np.testing.assert_allclose(built.base_placements[1][:3, 3], [1, 0, 0])
    np.testing.assert_allclose(built.base_placements[2][:3, 3], [1, 2, 0])
    np.testing.assert_allclose(built.simulate_kwargs["q0"][2], [0.3, 0.4])
    m1 = built.robots[1].mass_matrix(np.zeros(2))
    m2 = built.robots[2].mass_matrix(np.zeros(2))
    assert not np.allclose(m1, m2)


def test_schedule_adjacency_delays_and_pushes(tmp_path):
    """A schedule of adjacency graphs, a delay matrix and a push build and run."""
    text = """
    t_final = 0.3
    dt = 0.005
    delays = [[0, 0.1], [0.1, 0]]
    [controller]
    alpha = 3.0
    K = [30.0, 20.0]
    Gamma = 6.0
    theta_hat0 = "nominal"
    [topology]
    kind = "schedule"
    switch_times = [0.1]
    sequence = [0, 1]
    [[topology.graphs]]
    adjacency = [[0, 0], [1, 0]]
    [[topology.graphs]]
    adjacency = [[0, 2], [0, 0]]
    [[robots]]
    paper_arm = 0
    [[robots]]
    paper_arm = 2
    q0 = [0.3, 0.0]
    [[pushes]]
    robot = 0
    start = 0.05
    stop = 0.15
    torque = [5.0, 0.0]
    """
    built = load_scenario(write(tmp_path, text)).build()
    assert isinstance(built.topology, lagcons.SwitchingTopology)
    push = built.simulate_kwargs["external_torque"]
    np.testing.assert_allclose(push(0.1, 0, None, None), [5.0, 0.0])
    np.testing.assert_allclose(push(0.1, 1, None, None), [0.0, 0.0])
    np.testing.assert_allclose(push(0.2, 0, None, None), [0.0, 0.0])
    traj = lagcons.simulate(built.robots, built.controller, built.topology, **built.simulate_kwargs)
    assert set(np.unique(traj.graph_index)) == {0, 1}


def test_urdf_path_is_relative_to_the_scenario_file(tmp_path):
    """urdf = "..." is resolved against the scenario's folder."""
    urdf = lagcons.paper_arm_paths()[3]
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "arm.urdf").write_text(urdf.read_text())
    text = BASE.replace("paper_arm = 1", 'urdf = "models/arm.urdf"')
    built = load_scenario(write(tmp_path, text)).build()
    assert built.robots[1].name == "arm"
    assert built.robots[1].urdf_path.resolve() == (tmp_path / "models" / "arm.urdf").resolve()


@pytest.mark.parametrize(
    "old, new, key, fragment",
    [
        ("dt = 0.005", "dt = 0.005\nt_finale = 3", "t_finale", "did you mean 't_final'"),
        ("alpha = 3.0", "alpah = 3.0", "controller.alpah", "did you mean 'alpha'"),
        ("paper_arm = 1", "paper_arm = 1\nqo = [0, 0]", "robots[1].qo", "did you mean 'q0'"),
        ("dt = 0.005", "dt = -0.005", "dt", "not > 0"),
        ("dt = 0.005", "dt = 0.0", "dt", "not > 0"),
        ('kind = "fixed"', 'kind = "fixd"', "topology.kind", "did you mean 'fixed'"),
        ("paper_arm = 1", 'urdf = "missing.urdf"', "robots[1].urdf", "no URDF file"),
        ("paper_arm = 1", "paper_arm = 9", "robots[1].paper_arm", "6 paper arms"),
        ('q0 = ["pi/6", 0.5]', 'q0 = ["pie/6", 0.5]', "robots[0].q0[0]", "not a number"),
        ("edges = [[1, 0]]", "edges = [[1, 1]]", "topology.graphs[0]", "self-loop"),
        ("edges = [[1, 0]]", "edges = [[1, 0]]\nweight = 2", "topology.graphs[0].weight", "mean"),
    ],
)
def test_bad_values_name_file_key_and_value(tmp_path, old, new, key, fragment):
    """Each bad entry raises ScenarioError naming the file and the key, with a hint."""
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(lagcons.ScenarioError) as info:
        load_scenario(path)
    assert info.value.file == str(path)
    assert info.value.key == key
    assert str(path) in str(info.value) and fragment in str(info.value)


def test_dof_mismatch_and_wrong_q0_length_fail_at_build(tmp_path):
    """A 6-DOF arm among 2-DOF arms, or a q0 of the wrong length, is a ScenarioError."""
    ur = write(tmp_path, BASE.replace("paper_arm = 1\n", 'example = "ur3"\n'), "ur.toml")
    with pytest.raises(lagcons.ScenarioError, match="6 joints but 'arm0' has 2") as info:
        load_scenario(ur).build()
    assert info.value.key == "robots[1]"
    short = write(tmp_path, BASE.replace('q0 = ["pi/6", 0.5]', "q0 = [0.1]"), "q.toml")
    with pytest.raises(lagcons.ScenarioError, match="1 value for a robot with 2 joints"):
        load_scenario(short).build()


def test_missing_required_key_and_bad_toml(tmp_path):
    """A missing [controller] and a TOML syntax error are ScenarioErrors."""
    start = BASE.index("[controller]")
    no_ctrl = BASE[:start] + BASE[BASE.index("[topology]") :]
    with pytest.raises(lagcons.ScenarioError, match="required key is missing") as info:
        load_scenario(write(tmp_path, no_ctrl))
    assert info.value.key == "controller"
    with pytest.raises(lagcons.ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "t_final = = 2", "bad.toml"))
    with pytest.raises(lagcons.ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.toml")


def test_run_scenario_writes_everything_or_nothing(tmp_path, monkeypatch):
    """run_scenario writes all outputs; a failure while writing leaves no folder behind."""
    scenario = load_scenario(write(tmp_path, BASE))
    result = lagcons.run_scenario(scenario, tmp_path / "out", quiet=True, figures=False)
    assert set(result.files) == {"trajectory.npz", "summary.json", "summary.txt", "scenario.toml"}
    assert result.summary["steps"] == 40

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(lagcons.Trajectory, "save", broken)
    with pytest.raises(KeyboardInterrupt):
        lagcons.run_scenario(scenario, tmp_path / "never", quiet=True, figures=False)
    with pytest.raises(KeyboardInterrupt):
        lagcons.run_scenario(scenario, tmp_path / "out", quiet=True, figures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.toml"]
    assert (tmp_path / "out" / "trajectory.npz").is_file()


# ---------------------------------------------------------------- the key at fault (issue 10)
ZERO_AXIS_URDF = (
    Path(__file__).resolve().parents[1] / "robots" / "planar_2link_0.urdf"
).read_text()
ZERO_AXIS_URDF = ZERO_AXIS_URDF.replace('<axis xyz="0.0 1.0 0.0" />', '<axis xyz="0 0 0" />', 1)


@pytest.mark.parametrize(
    ("old", "new", "key", "fragment"),
    [
        (
            "paper_arm = 1\n",
            'paper_arm = 1\nlocked_joints = ["elbow"]\n',
            "robots[1].locked_joints",
            "locked joint 'elbow' is not a joint",
        ),
        (
            "paper_arm = 1\n",
            'paper_arm = 1\nlocked_joints = ["joint1", "joint2"]\n',
            "robots[1].locked_joints",
            "locks every joint",
        ),
        (
            "paper_arm = 1\n",
            "paper_arm = 1\narmature = [0.1, 0.1, 0.1]\n",
            "robots[1].armature",
            "armature has shape (3,)",
        ),
        ("K = 30.0", "K = [[1.0, 2.0], [0.0, 1.0]]", "controller.K", "symmetric"),
        ("Gamma = 6.0", "Gamma = [[1.0, 0.0], [0.0, 1.0]]", "controller.Gamma", "parameter count"),
        ('kind = "fixed"', 'kind = "random"\ndwell = [0.1, 0.05]', "topology.dwell", "T_D = 0.1"),
        (
            'kind = "fixed"',
            'kind = "schedule"\nswitch_times = [0.1, 0.05]\nsequence = [0, 0, 0]',
            "topology.switch_times",
            "not increasing",
        ),
        (
            'kind = "fixed"',
            'kind = "schedule"\nswitch_times = [0.1]\nsequence = [0, 4]',
            "topology.sequence",
            "sequence[1] = 4",
        ),
        ('kind = "fixed"', 'kind = "random"\nperiod = 1e-9', "topology.period", "1e-09 s apart"),
        ("dt = 0.005", "dt = 0.005\ndelays = 0.001", "delays", "shorter than dt (0.005 s)"),
    ],
)
def test_build_errors_name_the_key_at_fault(tmp_path, old, new, key, fragment):
    """Errors found while building name the key that caused them, not the robot's source."""
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(lagcons.ScenarioError) as info:
        load_scenario(path).build()
    assert info.value.key == key, str(info.value)
    assert fragment in str(info.value) and str(path) in str(info.value)


def test_model_file_errors_name_the_source_key(tmp_path):
    """A degenerate URDF is reported under robots[k].urdf, naming the joint."""
    (tmp_path / "flat.urdf").write_text(ZERO_AXIS_URDF)
    path = write(tmp_path, BASE.replace("paper_arm = 1\n", 'urdf = "flat.urdf"\n', 1))
    with pytest.raises(lagcons.ScenarioError, match="joint 'joint1'.*zero axis") as info:
        load_scenario(path).build()
    assert info.value.key == "robots[1].urdf"
    bad_example = write(
        tmp_path, BASE.replace("paper_arm = 1\n", 'example = "ur5"\nlocked_joints = ["x"]\n')
    )
    with pytest.raises(lagcons.ScenarioError, match="locked joint 'x'") as info:
        load_scenario(bad_example).build()
    assert info.value.key == "robots[1].locked_joints"


def test_perturb_errors_name_the_perturb_key(tmp_path):
    """An error while perturbing the parameters is reported under robots[k].perturb."""
    import dataclasses

    scenario = load_scenario(write(tmp_path, BASE))
    spec = dataclasses.replace(scenario.robots[1], perturb=(1.5, 0))
    broken = dataclasses.replace(scenario, robots=(scenario.robots[0], spec))
    with pytest.raises(lagcons.ScenarioError, match=r"spread=1.5 must be in \[0, 1\)") as info:
        broken.build_robots()
    assert info.value.key == "robots[1].perturb"


def test_unreadable_scenario_files_are_scenario_errors(tmp_path):
    """A non-UTF-8 file and a directory raise ScenarioError naming the path."""
    latin = tmp_path / "latin.toml"
    latin.write_bytes(BASE.replace('name = "x"', "").encode() + b'description = "caf\xe9"\n')
    with pytest.raises(lagcons.ScenarioError, match=r"not UTF-8 text \(byte 0xe9") as info:
        load_scenario(latin)
    assert info.value.file == str(latin)
    (tmp_path / "inside.toml").write_text(BASE)
    with pytest.raises(lagcons.ScenarioError, match="is a directory.*inside.toml") as info:
        load_scenario(tmp_path)
    assert info.value.file == str(tmp_path)
    folder = tmp_path / "arm.urdf"
    folder.mkdir()
    path = write(tmp_path, BASE.replace("paper_arm = 1\n", 'urdf = "arm.urdf"\n', 1), "d.toml")
    with pytest.raises(lagcons.ScenarioError, match="is a directory, not a URDF") as info:
        load_scenario(path)
    assert info.value.key == "robots[1].urdf"


CONTROLLER_TABLES = {
    "dynamic_feedback": (
        'kind = "dynamic_feedback"\nalpha = 3.0\nK = 30.0\nGamma = 6.0\ntheta_hat0 = "nominal"',
        {"alpha": 3.0, "K": 30.0, "Gamma": 6.0},
    ),
    "static_feedback": (
        'kind = "static_feedback"\nalpha = 2.0\nK = [[30.0, 0.0], [0.0, 20.0]]\nGamma = 5.0',
        {
            "kind": "static_feedback",
            "alpha": 2.0,
            "K": [[30.0, 0.0], [0.0, 20.0]],
            "Gamma": 5.0,
            "theta_hat0": "zeros",
        },
    ),
    "pd": (
        'kind = "pd"\nKp = [50.0, 40.0]\nKd = 20.0\ngravity = "exact"',
        {"kind": "pd", "Kp": [50.0, 40.0], "Kd": 20.0, "gravity_model": ["arm0", "arm1"]},
    ),
}


@pytest.mark.parametrize("kind", list(CONTROLLER_TABLES))
def test_each_controller_kind_round_trips(tmp_path, kind):
    """[controller] kind = ... is loaded and built into that controller, whose to_dict()
    holds the file's gains."""
    table, expected = CONTROLLER_TABLES[kind]
    text = BASE.replace("alpha = 3.0\nK = 30.0\nGamma = 6.0", table)
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.controller["kind"] == kind
    built = scenario.build()
    assert built.controller.to_dict().items() >= expected.items()
    assert ("theta_hat0" in built.simulate_kwargs) == (kind == "dynamic_feedback")
    if kind == "pd":
        assert built.controller.gravity_model == tuple(built.robots)


def test_pd_nominal_gravity_is_the_unperturbed_fleet(tmp_path):
    """gravity = "nominal" compensates with the file's robots loaded without perturb."""
    text = BASE.replace("alpha = 3.0\nK = 30.0\nGamma = 6.0", 'kind = "pd"\nKp = 50.0\nKd = 20.0')
    text = text.replace("Kd = 20.0", 'Kd = 20.0\ngravity = "nominal"')
    text = text.replace("paper_arm = 0\n", "paper_arm = 0\nperturb = { spread = 0.3, seed = 2 }\n")
    built = load_scenario(write(tmp_path, text)).build()
    plant, model = built.robots[0], built.controller.gravity_model[0]
    plain = lagcons.load_paper_fleet()[0]
    q = np.array([0.3, -0.4])
    np.testing.assert_allclose(model.gravity_torque(q), plain.gravity_torque(q), rtol=1e-12)
    assert np.abs(plant.gravity_torque(q) - plain.gravity_torque(q)).max() > 1e-3
    assert built.controller.gravity_model[1] is not built.robots[1]


@pytest.mark.parametrize(
    "table, key, fragment",
    [
        ('kind = "pd"\nKp = 1.0\nKd = 1.0\nalpha = 3.0', "controller.alpha", "keys: kind, Kp"),
        ('kind = "pd"\nKp = 1.0\nKd = 1.0\ngravty = "exact"', "controller.gravty", "'gravity'"),
        ('kind = "pd"\nKp = 1.0', "controller.Kd", "missing"),
        ('kind = "pd"\nKp = 1.0\nKd = 1.0\ngravity = "exakt"', "controller.gravity", "'exact'"),
        ('kind = "pd"\nKp = [[1.0, 0.0, 0.0]]\nKd = 1.0', "controller.Kp", "square"),
        ('kind = "static"\nalpha = 1.0\nK = 1.0\nGamma = 1.0', "controller.kind", "'static_"),
    ],
)
def test_bad_controller_tables_name_the_key(tmp_path, table, key, fragment):
    """Keys of another kind, misspelt keys and choices, bad gains: a ScenarioError on the key."""
    text = BASE.replace("alpha = 3.0\nK = 30.0\nGamma = 6.0", table)
    with pytest.raises(lagcons.ScenarioError) as info:
        load_scenario(write(tmp_path, text)).build()
    assert info.value.key == key and fragment in str(info.value), str(info.value)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("stem", "t_check", "bound"),
    [("paper_switching", 20.0, 1e-3), ("paper_switching_delays", 40.0, 1e-6)],
)
def test_paper_form_simulations_reach_consensus(stem, t_check, bound):
    """Both shipped paper-form simulations (3-parameter horizontal arms) reach consensus."""
    built = load_scenario(shipped_scenario(stem)).build()
    assert {r.n_parameters for r in built.robots} == {3}
    traj = lagcons.simulate(
        built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
    )
    err = traj.consensus_error()
    assert err[0] > 1.0
    assert err[np.searchsorted(traj.t, t_check)] < bound
    assert traj.velocity_norm()[-1] < 1e-3
