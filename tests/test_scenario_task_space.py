"""Scenario files of issue 21: the [leader] table, the tracking and task-space controller
kinds, and the robots' frame, tool and offset keys; each bad value one line naming its key."""

from __future__ import annotations

import textwrap
import warnings

import numpy as np
import pytest

import lagcons
from law_scenarios import assert_runs_equal

EXAMPLE = lagcons.scenarios_dir().parents[3] / "examples" / "task_space_formation.toml"

JOINT = """
t_final = 0.2
dt = 0.002
[controller]
kind = "distributed_tracking"
alpha = 3.0
K = 30.0
Gamma = 6.0
beta = 2.0
boundary_layer = 0.05
[leader]
motion = "sine"
center = [0.1, -0.1]
amplitude = [0.3, 0.2]
period = 4.0
receivers = [0, 2]
[topology]
kind = "fixed"
[[topology.graphs]]
edges = [[0, 1], [1, 0], [1, 2], [2, 1]]
[[robots]]
paper_arm = 0
plane = "horizontal"
q0 = [0.5, -0.5]
offset = [0.4, 0.0]
[[robots]]
paper_arm = 1
plane = "horizontal"
q0 = [-0.5, 0.5]
offset = [-0.7, 0.0]
[[robots]]
paper_arm = 2
plane = "horizontal"
q0 = [0.0, 1.0]
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.slow
def test_the_example_scenario_builds_unlike_robots_a_leader_and_the_placements():
    """task_space_formation.toml: robots of 6, 7 and 2 joints, the leader as vertex 6, the
    law's frames and offsets, and simulate's leader and base placements."""
    built = lagcons.load_scenario(EXAMPLE).build()
    assert [r.dof for r in built.robots] == [6, 7, 2, 6, 7, 2]
    assert built.topology.n == 7 and built.topology.graphs[0].adjacency[0, 6] == 1.0
    kw = built.simulate_kwargs
    assert isinstance(kw["leader"], lagcons.Leader) and kw["leader"].motion.kind == "circle"
    np.testing.assert_allclose(kw["base_placements"], built.base_placements)
    assert kw["q0"].shape == (6, 7) and kw["q0"][2, 2:].tolist() == [0.0] * 5
    law = built.controller
    assert isinstance(law, lagcons.TaskSpaceTracking) and law.frames[2] == "tip"
    np.testing.assert_allclose(law.offsets.at(0.0)[0][1], [0.55, 0.9526, 0.0])


def test_a_joint_space_tracking_scenario_runs_as_the_same_run_built_in_python(tmp_path):
    """A distributed_tracking scenario with a sine [leader] and per-robot offsets records
    the run of the same objects built through the API (to 1e-12)."""
    built = lagcons.load_scenario(write(tmp_path, JOINT)).build()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lagcons.AssumptionWarning)
        from_file = lagcons.simulate(
            built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
        )
        robots = lagcons.load_paper_fleet(plane="horizontal")[:3]
        law = lagcons.DistributedTracking(
            3.0,
            30.0,
            6.0,
            beta=2.0,
            boundary_layer=0.05,
            offsets=[[0.4, 0.0], [-0.7, 0.0], [0.0, 0.0]],
        )
        graph = lagcons.Digraph.from_edges(3, [(0, 1), (1, 0), (1, 2), (2, 1)])
        topo = lagcons.with_leader(graph, [0, 2])
        leader = lagcons.Leader(lagcons.motions.Sine([0.1, -0.1], [0.3, 0.2], 4.0))
        q0 = [[0.5, -0.5], [-0.5, 0.5], [0.0, 1.0]]
        api = lagcons.simulate(
            robots, law, topo, q0, t_final=0.2, dt=0.002, leader=leader, progress=False
        )
    assert_runs_equal(from_file, api)
    summary = lagcons.summarize(from_file)
    assert summary["leader"] == "leader: sine" and summary["error_unit"] == "rad"


@pytest.mark.parametrize(
    "case",
    [
        (('motion = "sine"', 'motion = "spiral"'), "leader.motion", "'spiral' is not one of"),
        (("period = 4.0", "radius = 4.0"), "leader.radius", "not a parameter of motion = 'sine'"),
        (("amplitude = [0.3, 0.2]\n", ""), "leader.amplitude", "required for motion = 'sine'"),
        (
            ("receivers = [0, 2]", "receivers = [0, 5]"),
            "leader.receivers",
            "robot 5 does not exist",
        ),
        (("beta = 2.0\n", ""), "controller.beta", "the sliding-mode gain"),
        (("offset = [0.4, 0.0]", 'frame = "link2"'), "robots[0].frame", "read by the task-space"),
        (
            ('kind = "distributed_tracking"', 'kind = "dynamic_feedback"'),
            ("beta = 2.0\nboundary_layer = 0.05\n", ""),
            "robots[0].offset",
            "offset is read by the controller kinds",
        ),
        (
            (
                "dt = 0.002",
                "dt = 0.002\ndelays = [[0.0, 0.1, 0.1], [0.1, 0.0, 0.1], [0.1, 0.1, 0.0]]",
            ),
            "delays",
            "and the leader (vertex n)",
        ),
    ],
)
def test_bad_issue21_keys_are_one_line_naming_the_key(tmp_path, case):
    """Each bad [leader], controller or robot key of issue 21 is a ScenarioError naming the
    file, the key and what would do."""
    *edits, key, words = case
    text = JOINT
    for old, new in edits:
        assert old in text
        text = text.replace(old, new, 1)
    with pytest.raises(lagcons.ScenarioError) as info:
        lagcons.load_scenario(write(tmp_path, text)).build()
    assert info.value.key == key and words in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.slow
def test_a_task_space_scenario_names_a_missing_or_unknown_frame(tmp_path):
    """A task kind without a frame, or a frame the robot lacks, names robots[k].frame."""
    text = EXAMPLE.read_text()
    missing = text.replace('frame = "tool0"\n', "", 1)
    with pytest.raises(lagcons.ScenarioError, match="needs the frame each robot agrees on") as info:
        lagcons.load_scenario(write(tmp_path, missing))
    assert info.value.key == "robots[0].frame"
    unknown = text.replace('frame = "tool0"', 'frame = "flange"', 1)
    with pytest.raises(
        lagcons.ScenarioError, match="ur5 has no frame 'flange'; its frames"
    ) as info:
        lagcons.load_scenario(write(tmp_path, unknown)).build()
    assert info.value.key == "robots[0].frame"


def test_a_study_varies_the_leader_and_the_tracking_gain(tmp_path):
    """Study keys reach the issue-21 tables: a grid over leader.period and controller.beta
    gives one scenario per point, each with its leader and gain."""
    write(tmp_path, JOINT, "joint.toml")
    study_path = write(
        tmp_path,
        """
        scenario = "joint.toml"
        [grid]
        "leader.period" = [4.0, 8.0]
        "controller.beta" = [2.0, 3.0]
        """,
        "study.toml",
    )
    study = lagcons.read_study(study_path)
    runs = study.runs
    assert len(runs) == 4
    built = [study.scenario_of(run).build() for run in runs]
    periods = sorted({b.simulate_kwargs["leader"].motion.period for b in built})
    assert periods == [4.0, 8.0] and sorted({b.controller.beta for b in built}) == [2.0, 3.0]
