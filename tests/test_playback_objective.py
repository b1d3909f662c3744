"""The playback page's issue-21 objects: the leader (a marker in task space, a ghost in
joint space) with its arrows and label, the end-effector trails and the formation targets."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons.motions import Circle, Sine
from lagcons.viz import browser, playback

SIZE = (480, 320)


def _scene(traj, robots, bases=None):
    return playback._build_scene(
        traj,
        robots,
        fps=50.0,
        base_placements=bases,
        edge_anchor="base",
        colors=None,
        edge_height=None,
    )


def _paths(scene):
    return {c["path"] for c in scene.commands if "path" in c}


def _track(scene, path, name):
    """The values of one animation track of the scene's node ``path``, (F, 3)."""
    import umsgpack

    (anim,) = [c for c in scene.commands if c.get("type") == "set_animation"]
    for a in anim["animations"]:
        if a["path"] == path:
            for tr in a["clip"]["tracks"]:
                if tr["name"] == name:
                    raw = tr["values"]
                    data = raw.data if isinstance(raw, umsgpack.Ext) else raw
                    return np.frombuffer(data, dtype="<f4").reshape(-1, 3)
    raise AssertionError(f"no {name} track of {path}")


@pytest.fixture(scope="module")
def task_run():
    """Three tip-frame arms on shifted bases agreeing on their tips in a formation that
    follows a circling leader heard by robot 0."""
    arm = lagcons.load_paper_fleet(plane="horizontal")[0].with_frame("tip", "link2", [1.0, 0, 0])
    robots = [arm] * 3
    bases = np.tile(np.eye(4), (3, 1, 1))
    bases[:, :3, 3] = [[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 2.5, 0.0]]
    d = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])
    law = lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip", offsets=d)
    topo = lagcons.with_leader(lagcons.Digraph.from_edges(3, [(1, 0), (2, 1)]), [0])
    leader = lagcons.Leader(Circle([1.2, 0.9, 0.4], 0.1, 2.0), name="circler")
    traj = lagcons.simulate(
        lagcons.Fleet(robots, base_placements=bases),
        law,
        topo,
        [[0.3, 1.0], [2.0, 0.8], [-1.0, 1.2]],
        t_final=1.0,
        dt=0.005,
        leader=leader,
        progress=False,
    )
    return traj, robots, bases


def test_a_task_space_page_draws_the_leader_its_arrows_the_trails_and_the_targets(task_run):
    """The scene has the leader's sphere moving along p_0(t), its path, one trail per robot,
    one target ring per robot at p_0(t) + d_i, and an arrow from the leader's vertex to the
    robot that hears it; the legend says what each is."""
    traj, robots, bases = task_run
    scene = _scene(traj, robots, bases)
    paths = _paths(scene)
    assert {"/lagcons/leader", "/lagcons/leader_path"} <= paths
    assert {f"/lagcons/trails/{i}" for i in range(3)} <= paths
    assert {f"/lagcons/targets/{i}" for i in range(3)} <= paths
    assert [0, 3] in scene.manifest["edges"]
    assert scene.manifest["leader"]["kind"] == "marker"
    assert scene.manifest["marks"][0]["text"] == "circler"
    samples = playback.frame_samples(traj.t, 50.0)
    leader = np.asarray(traj.outputs["leader"])[samples, 0]
    np.testing.assert_allclose(_track(scene, "/lagcons/leader", ".position"), leader, atol=1e-6)
    target = leader + np.asarray(traj.outputs["offset"])[samples, 1]
    np.testing.assert_allclose(_track(scene, "/lagcons/targets/1", ".position"), target, atol=1e-6)
    assert any("rings: each robot's target" in line for line in scene.manifest["legend"])


def test_a_joint_space_page_draws_the_leaders_ghost(fleet, paper_topology):
    """A joint-space leader is a translucent ghost of robot 0's model at the fleet's centre,
    its joints following q_0(t); the arrows from it go to the robots that hear it."""
    topo = lagcons.with_leader(paper_topology, receivers=[0, 3])
    leader = lagcons.Leader(Sine([0.3, -0.2], [0.6, 0.4], 3.0))
    traj = lagcons.simulate(
        fleet,
        lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0),
        topo,
        lagcons.paper_initial_positions(),
        t_final=0.5,
        dt=0.005,
        leader=leader,
        progress=False,
    )
    scene = _scene(traj, fleet)
    ghost = [p for p in _paths(scene) if p.startswith("/lagcons/leader/j")]
    assert ghost and scene.manifest["leader"]["kind"] == "ghost"
    assert {(0, 6), (3, 6)} <= {tuple(e) for e in scene.manifest["edges"]}
    assert not any(p.startswith("/lagcons/trails") for p in _paths(scene))


@pytest.mark.browser
def test_the_leaders_label_stands_at_the_leader_on_the_page(task_run, tmp_path):
    """In headless Chromium the page labels the leader ("L circler") where its sphere is
    drawn, and shows the arrow from it."""
    traj, robots, bases = task_run
    page = playback.export_html(traj, robots, tmp_path / "p.html", base_placements=bases)
    state = browser.page_state(page, time=0.5, size=SIZE)
    (mark,) = state["marks"]
    assert mark["text"] == "L circler"
    x0, y0, x1, y1 = mark["label"]
    sx, sy = mark["screen"]
    # beside the sphere: within a label's height of it (labels of a crowded view move apart)
    gap = max(x0 - sx, sx - x1, 0), max(y0 - sy, sy - y1, 0)
    assert max(gap) <= 1.5 * (y1 - y0), (mark, gap)
    assert [0, 3] in state["edges"]
