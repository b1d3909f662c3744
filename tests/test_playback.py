"""3D playback: the offline page (checked in headless Chromium) and the live viewer.

Every page here is made from real ``lagcons.Robot`` models and real
``lagcons.simulate`` runs (short ones).
"""

from __future__ import annotations

import base64
import os
import re
import sysconfig
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from scipy.spatial.transform import Rotation

import lagcons
from lagcons.viz import browser, playback

SIZE = (480, 320)  # small windows keep each browser run at a few seconds
Q0 = np.random.default_rng(1).uniform(-2.0, 2.0, (6, 2))  # six 2-link arms [rad]
UR5_URDF = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
)


def _edges(n, pairs):
    return lagcons.Digraph.from_edges(n, pairs)


def _pair_run(robots, *, dt, t_final, K=20.0):
    """Two robots; robot 0 listens to 1 until t_final / 2, then 1 listens to 0."""
    q0 = np.random.default_rng(0).uniform(-1.0, 1.0, (2, robots[0].dof))
    topo = lagcons.SwitchingTopology(
        [_edges(2, [(0, 1)]), _edges(2, [(1, 0)])], [t_final / 2], [0, 1]
    )
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=K, Gamma=2.0)
    return lagcons.simulate(robots, ctrl, topo, q0, t_final=t_final, dt=dt, progress=False)


def _scene(traj, robots):
    """The scene export_html would build with its defaults (50 fps)."""
    return playback._build_scene(
        traj,
        robots,
        fps=50.0,
        base_placements=None,
        edge_anchor="base",
        colors=None,
        edge_height=None,
    )


def active_edges(traj, time: float) -> set[tuple[int, int]]:
    """Edges (i, j) of the graph holding at ``time`` [s] (sample at or before)."""
    k = int(np.searchsorted(traj.t, time + 1e-9, side="right") - 1)
    a = traj.graph_adjacency[traj.graph_index[k]]
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(a > 0), strict=True) if i != j}


@pytest.fixture(scope="module")
def paper_run(fleet):
    """The paper's fleet and gains; the graph switches 0 -> 1 -> 2 at 1 s and 2 s."""
    topo = lagcons.SwitchingTopology(lagcons.paper_graphs(), [1.0, 2.0], [0, 1, 2])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    return lagcons.simulate(fleet, ctrl, topo, Q0, t_final=3.0, dt=0.005, progress=False)


@pytest.fixture(scope="module")
def ur5():
    return lagcons.Robot.from_example_robot_data("ur5")


@pytest.fixture(scope="module")
def ur5_without_meshes():
    """UR5 whose package:// meshes cannot be found: visual_model is None."""
    with pytest.warns(UserWarning, match="geometry not loaded"):
        robot = lagcons.Robot.from_urdf(UR5_URDF, package_dirs=[os.devnull], name="ur5_bare")
    assert robot.visual_model is None and robot.collision_model is None
    return robot


@pytest.fixture(scope="module")
def two_link_page(tmp_path_factory, fleet, paper_run):
    path = playback.export_html(paper_run, fleet, tmp_path_factory.mktemp("two") / "p.html")
    return path, paper_run, fleet


@pytest.fixture(scope="module")
def ur_page(tmp_path_factory, ur5, ur5_without_meshes):
    robots = [ur5, ur5_without_meshes]
    traj = _pair_run(robots, dt=0.001, t_final=0.6)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("ur") / "p.html")
    return path, traj, robots


@pytest.fixture(scope="module")
def panda_page(tmp_path_factory):
    panda = lagcons.Robot.from_example_robot_data("panda")  # fingers locked: 7 DOF
    robots = [panda, panda.with_parameters_scaled(seed=1)]
    traj = _pair_run(robots, dt=0.0005, t_final=0.3)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("panda") / "p.html")
    return path, traj, robots


# ---------------------------------------------------------------------------- no browser


def test_frames_show_the_sample_at_or_before():
    """Frame k shows the last sample at or before t[0] + k / fps."""
    t = np.array([0.0, 0.013, 0.02, 0.05, 0.1])
    assert playback.frame_samples(t, 50.0).tolist() == [0, 2, 2, 3, 3, 4]
    assert playback.frame_samples(np.arange(0, 1.0001, 0.001), 50.0).tolist() == list(
        range(0, 1001, 20)
    )


def test_every_switch_is_a_frame():
    """Frame instants are the fps grid plus every switch instant (once, even on the grid)."""
    t = np.arange(0.0, 0.2001, 0.005)
    times = playback.frame_times(t, 50.0, [0.025, 0.04, 0.075, 0.3])
    expected = sorted({*np.round(np.arange(0, 0.2001, 0.02), 9), 0.025, 0.075})
    np.testing.assert_allclose(times, expected)
    np.testing.assert_array_equal(playback.frame_samples(t, 50.0, times), np.round(times / 0.005))


def test_scene_keys_a_frame_at_each_switch_between_grid_frames(fleet):
    """Switches at odd multiples of 25 ms (between 50 fps frames) are frames of the scene: the
    manifest's frame at 0.45 s shows the new graph, and the pose tracks have a key there."""
    switches = [0.025 * k for k in range(1, 40, 2)]  # 0.025, 0.075, ..., 0.975
    graphs = [_edges(6, [(1, 0)]), _edges(6, [(2, 1)])]
    topo = lagcons.SwitchingTopology(graphs, switches, [k % 2 for k in range(len(switches) + 1)])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    traj = lagcons.simulate(fleet, ctrl, topo, Q0, t_final=1.0, dt=0.005, progress=False)
    scene = _scene(traj, fleet)
    times = np.asarray(scene.manifest["frame_times"])
    at = int(np.flatnonzero(np.isclose(times, 0.475))[0])
    k = int(np.searchsorted(traj.t, 0.475 + 1e-9) - 1)
    assert scene.manifest["frame_graph"][at] == traj.graph_index[k] != traj.graph_index[k - 1]
    anim = next(c for c in scene.commands if c["type"] == "set_animation")["animations"]
    keys = np.frombuffer(anim[0]["clip"]["tracks"][0]["times"].data, dtype="<f4")
    assert np.isclose(keys, 0.475 * 50).any() and keys.size == times.size


def test_planar_horizontal_fleets_open_from_the_top(tmp_path, fleet):
    """view="auto" (the default) is "top" for arms turning about the vertical, "iso" else."""
    horizontal = lagcons.load_paper_fleet(plane="horizontal")
    traj = _pair_run(horizontal[:2], dt=0.005, t_final=0.1)
    assert _scene(traj, horizontal[:2]).manifest["auto_view"] == "top"
    assert (
        _scene(_pair_run(fleet[:2], dt=0.005, t_final=0.1), fleet[:2]).manifest["auto_view"]
        == "iso"
    )


def test_visible_track_keys_only_changes():
    """A visibility track has keys only where visibility changes, plus both ends."""
    track = playback._visible_track(np.array([1, 1, 0, 0, 0, 1, 1], dtype=bool))
    assert track["times"] == [0.0, 2.0, 5.0, 6.0]
    assert track["values"] == [True, False, True, True]


def test_page_is_self_contained(two_link_page):
    """The page loads no script or resource from the network."""
    text = two_link_page[0].read_text()
    assert "<script src" not in text and not re.search(r"src=[\"']https?:", text)
    assert "MeshCat.Viewer" in text


def _decode(geometry, matrix):
    """Vertices [m] (V, 3) and faces (F, 3) of an indexed, quantised BufferGeometry."""
    dtypes = {"Int16Array": "<i2", "Uint16Array": "<u2", "Uint32Array": "<u4"}
    pos, index = geometry["data"]["attributes"]["position"], geometry["data"]["index"]
    raw = np.frombuffer(pos["array"].data, dtype=dtypes[pos["type"]]).reshape(-1, 3)
    faces = np.frombuffer(index["array"].data, dtype=dtypes[index["type"]]).reshape(-1, 3)
    return raw @ matrix[:3, :3].T + matrix[:3, 3], faces


def test_indexed_geometry_keeps_shape_and_hard_edges():
    """Quantised vertices lie within half a step of the mesh; creases split, smooth parts don't."""
    import trimesh

    box = trimesh.creation.box(extents=[0.3, 0.2, 0.1])
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    for mesh, n_vertices in ((box, 24), (sphere, len(sphere.vertices))):  # box: 4 per side
        geometry, matrix = playback._indexed_geometry(mesh)
        assert "normal" not in geometry["data"]["attributes"]  # the viewer computes them
        v, f = _decode(geometry, matrix)
        assert len(v) == n_vertices and len(f) == len(mesh.faces)
        step = matrix[0, 0]
        dist = np.linalg.norm(v[:, None] - mesh.vertices[None], axis=2).min(axis=1)
        assert dist.max() <= 0.87 * step  # half a step along each axis
        np.testing.assert_allclose(trimesh.Trimesh(v, f).area, mesh.area, rtol=1e-3)


def test_meshes_are_sent_once_per_file(ur5):
    """Two UR5 copies send each of UR5's 7 visual meshes once, referenced twice."""
    robots = [ur5, ur5.with_parameters_scaled(seed=1)]
    scene = _scene(_pair_run(robots, dt=0.001, t_final=0.1), robots)
    _, unique, refs = playback._encode_payload(scene)
    assert (unique, refs) == (7, 14)


def test_own_materials_split_meshes_per_colour(ur5):
    """colors='materials' keeps the DAE colours: more, differently coloured parts."""
    one = playback._geometry_parts(ur5, playback._MeshCache(), own_materials=False)
    own = playback._geometry_parts(ur5, playback._MeshCache(), own_materials=True)
    assert len(one) == 7 and len(own) > len(one)
    assert len({p.colour for p in own}) >= 2


def test_robot_without_meshes_gets_primitives(ur5_without_meshes):
    """A robot whose meshes are missing is drawn with a sphere per joint and link cylinders."""
    model = ur5_without_meshes.model
    parts = playback._geometry_parts(ur5_without_meshes, playback._MeshCache(), False)
    kinds = [p.geometry["type"] for p in parts]
    assert kinds.count("SphereGeometry") == model.njoints - 1
    assert kinds.count("CylinderGeometry") >= 4  # UR5 has 4 joints with an offset from the last
    assert {p.joint for p in parts} <= set(range(model.njoints))  # 0: the base post


def test_continuous_joints_are_posed_like_pinocchio(tmp_path):
    """For kinova (continuous joints, nq = 9 != nv = 6) the animated poses equal Pinocchio's FK."""
    kinova = lagcons.Robot.from_example_robot_data("kinova")
    assert kinova.continuous_joints and kinova.model.nq != kinova.dof
    robots = [kinova, kinova.with_parameters_scaled(seed=1)]
    traj = _pair_run(robots, dt=1e-5, t_final=0.04, K=5.0)
    scene = _scene(traj, robots)
    anim = next(c for c in scene.commands if c["type"] == "set_animation")["animations"]
    path = f"/lagcons/robots/1_kinova/j{kinova.model.njoints - 1}"
    tracks = {t["name"]: t for t in next(a for a in anim if a["path"] == path)["clip"]["tracks"]}
    pos = np.frombuffer(tracks[".position"]["values"].data, dtype="<f4").reshape(-1, 3)
    quat = np.frombuffer(tracks[".quaternion"]["values"].data, dtype="<f4").reshape(-1, 4)
    data = kinova.model.createData()
    for f, s in enumerate(playback.frame_samples(traj.t, 50.0)):
        pin.forwardKinematics(kinova.model, data, kinova.to_pinocchio_q(traj.q[s, 1]))
        placement = data.oMi[kinova.model.njoints - 1]
        np.testing.assert_allclose(pos[f], placement.translation, atol=1e-6)
        rotation = Rotation.from_quat(quat[f].astype(float)).as_matrix()  # x, y, z, w
        np.testing.assert_allclose(rotation, placement.rotation, atol=1e-5)


def test_page_from_a_loaded_trajectory_is_identical(tmp_path, fleet, paper_run):
    """Trajectory.save then Trajectory.load gives the same page, byte for byte."""
    loaded = lagcons.Trajectory.load(paper_run.save(tmp_path / "run.npz"))
    a = playback.export_html(paper_run, fleet, tmp_path / "a.html")
    b = playback.export_html(loaded, fleet, tmp_path / "b.html")
    assert a.read_bytes() == b.read_bytes()


def test_default_layout_is_a_circle_around_the_origin(fleet):
    """Default bases lie on a circle centred at the origin, equally spaced."""
    bases = playback.default_base_placements(fleet)
    pos = bases[:, :2, 3]
    np.testing.assert_allclose(pos.mean(axis=0), 0.0, atol=1e-12)
    radii = np.linalg.norm(pos, axis=1)
    np.testing.assert_allclose(radii, radii[0])
    gaps = np.linalg.norm(pos - np.roll(pos, 1, axis=0), axis=1)
    np.testing.assert_allclose(gaps, gaps[0])


def test_export_is_atomic(tmp_path, fleet, paper_run):
    """The page is written whole and no temporary file remains."""
    out = playback.export_html(paper_run, fleet, tmp_path / "a.html", fps=5.0)
    assert out.read_text().rstrip().endswith("</html>")
    assert os.listdir(tmp_path) == ["a.html"]


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"fps": 0.0}, lagcons.InvalidArgumentError),
        ({"base_placements": np.zeros((3, 3))}, lagcons.ShapeError),
        ({"edge_anchor": "tip"}, lagcons.InvalidArgumentError),
        ({"colors": ["#ff0000"] * 5 + ["blue!"]}, lagcons.InvalidArgumentError),
        ({"colors": ["#ff0000"] * 2}, lagcons.ShapeError),
        ({"colors": "rainbow"}, lagcons.InvalidArgumentError),
    ],
)
def test_bad_arguments_raise(tmp_path, fleet, paper_run, kwargs, error):
    """Bad fps, placements, anchors and colours raise a LagconsError naming the value."""
    with pytest.raises(error) as info:
        playback.export_html(paper_run, fleet, tmp_path / "x.html", **kwargs)
    assert info.value.valid is not None


def test_dof_mismatch_raises(tmp_path, paper_run, ur5):
    """A 2-joint trajectory shown on 6-joint robots raises DofMismatchError."""
    with pytest.raises(lagcons.DofMismatchError):
        playback.export_html(paper_run, [ur5] * 6, tmp_path / "x.html")


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp*) listening on ``port``."""
    found = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(name) as fh:
            for line in fh.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, p = local.split(":")
                if int(p, 16) == port and state == "0A":
                    found.add(addr)
    return found


def _group_members(pgid: int) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                pids.append(int(entry))
    return pids


def _server_scene(live) -> list[dict]:
    """The commands the MeshCat server replays to a new browser (its ``get_scene`` answer)."""
    live._socket.send_multipart([live._key, b"get_scene"])
    html = live._socket.recv().decode()
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]*)"', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_live_viewer_is_loopback_only_and_closes_cleanly(fleet, paper_run):
    """play() of a real run serves HTTP on 127.0.0.1 only and takes commands on a Unix socket
    in a private folder; close() leaves no process and no folder behind."""
    expected = _scene(paper_run, fleet)
    with playback.play(paper_run, fleet) as live:
        port = int(live.web_url.rsplit(":", 1)[1].split("/")[0])
        assert _listening_addresses(port) == {"0100007F"}
        socket_file = Path(live.zmq_url.removeprefix("ipc://"))
        assert live.zmq_url.startswith("ipc://") and socket_file.exists()
        private = socket_file.parent.stat()
        assert private.st_uid == os.getuid() and private.st_mode & 0o077 == 0
        with urllib.request.urlopen(live.web_url, timeout=10) as resp:
            assert b"MeshCat.Viewer" in resp.read()
        held = _server_scene(live)
        objects = sorted(c["path"] for c in held if c["type"] == "set_object")
        assert objects == sorted(c["path"] for c in expected.commands if c["type"] == "set_object")
        (anim,) = [c for c in held if c["type"] == "set_animation"]
        assert len(anim["animations"]) == len(expected.commands[-1]["animations"])
        pid = live.pid
        assert _group_members(pid)
    assert not live.running
    assert _group_members(pid) == []
    assert _listening_addresses(port) == set()
    assert not socket_file.parent.exists()


# ---------------------------------------------------------------------------- in Chromium


def _changed_fraction(a: np.ndarray, b: np.ndarray, box: list[int]) -> float:
    """Fraction of pixels inside ``box`` (x0, y0, x1, y1) that differ between two images."""
    h, w = a.shape[:2]
    x0, y0, x1, y1 = box
    x0, x1 = max(0, x0), min(w, x1 + 1)
    y0, y1 = max(0, y0), min(h, y1 + 1)
    assert x1 > x0 and y1 > y0, f"robot box {box} is off screen"
    diff = np.abs(a[y0:y1, x0:x1].astype(int) - b[y0:y1, x0:x1].astype(int)).sum(axis=2)
    return float((diff > 40).mean())


def _png(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _check_page(page, traj, robots, tmp_path, times):
    """Every robot drawn in full, edges as the topology at each time, robots visible on screen."""
    for time in times:
        state = browser.page_state(page, time=time, size=SIZE)
        assert state["size"] == list(SIZE)
        assert [r["name"] for r in state["robots"]] == [r.name for r in robots]
        for r in state["robots"]:
            assert r["meshes"] > 0 and r["visible_meshes"] == r["meshes"], r
        assert {tuple(e) for e in state["edges"]} == active_edges(traj, time), time
    last = times[-1]
    shot = _png(browser.render_screenshot(page, tmp_path / "fleet.png", time=last, size=SIZE))
    empty = _png(
        browser.render_screenshot(
            page, tmp_path / "empty.png", time=last, size=SIZE, hide="robots,edges"
        )
    )
    assert shot.shape == empty.shape == (SIZE[1], SIZE[0], 3)
    for r in state["robots"]:  # state at the last time: same camera and time as the shots
        assert _changed_fraction(shot, empty, r["screen_box"]) > 0.05, r


@pytest.mark.browser
@pytest.mark.slow
def test_two_link_fleet_in_chromium(two_link_page, tmp_path):
    """The paper's six 2-link arms are all drawn; the edges match the switching graph."""
    page, traj, robots = two_link_page
    assert active_edges(traj, 0.5) != active_edges(traj, 1.5)
    _check_page(page, traj, robots, tmp_path, (0.5, 1.5))


@pytest.mark.browser
@pytest.mark.slow
def test_ur_fleet_in_chromium(ur_page, tmp_path):
    """A UR5 with meshes and one without (primitives) are drawn; edges follow the switch."""
    page, traj, robots = ur_page
    assert active_edges(traj, 0.1) != active_edges(traj, 0.5)
    _check_page(page, traj, robots, tmp_path, (0.1, 0.5))


@pytest.mark.browser
@pytest.mark.slow
def test_panda_fleet_in_chromium(panda_page, tmp_path):
    """Two pandas with locked fingers are drawn with all their meshes."""
    page, traj, robots = panda_page
    assert all(r.dof == 7 for r in robots)
    _check_page(page, traj, robots, tmp_path, (0.2,))


def test_browser_helpers_are_not_in_the_top_level_namespace():
    """render_screenshot and page_state are test helpers: in lagcons.viz.browser only."""
    for name in ("render_screenshot", "page_state"):
        assert not hasattr(lagcons, name) and name not in lagcons.__all__
        assert callable(getattr(browser, name))


# ---------------------------------------------------------------------------- issue 14: reading


def test_page_manifest_holds_graphs_colours_and_options(tmp_path, fleet, paper_run):
    """The page carries each graph's edges, robot colours, delays and the loop/autoplay options."""
    import json

    page = playback.export_html(
        paper_run, fleet, tmp_path / "p.html", loop=True, autoplay=False, view="top"
    )
    assert '"orthographic": false' in page.read_text()
    text = page.read_text()
    raw = re.search(r'id="lagcons-manifest">(.*?)</script>', text, re.S).group(1)
    manifest = json.loads(raw.replace("<\\/", "</"))
    expected = [
        sorted([int(i), int(j)] for i, j in zip(*np.nonzero(a > 0), strict=True) if i != j)
        for a in paper_run.graph_adjacency
    ]
    assert [sorted(g) for g in manifest["graph_edges"]] == expected
    assert [r["colour"] for r in manifest["robots"]][:2] == ["#0072b2", "#e69f00"]  # Okabe-Ito
    assert (manifest["loop"], manifest["autoplay"], manifest["view"]) == (True, False, "top")
    assert manifest["delays"] is None
    assert 'id="lagcons-time"' in text and 'id="lagcons-legend"' in text
    for bad, error in (
        ({"loop": 1}, "loop = 1 is not a bool"),
        ({"autoplay": "yes"}, "autoplay = 'yes'"),
        ({"view": "below"}, "view = 'below' is not a preset view"),
        ({"orthographic": 0}, "orthographic = 0 is not a bool"),
    ):
        with pytest.raises(lagcons.InvalidArgumentError, match=error):
            playback.export_html(paper_run, fleet, tmp_path / "bad.html", **bad)
    assert not (tmp_path / "bad.html").exists()


@pytest.fixture(scope="module")
def delayed_page(tmp_path_factory):
    """Three horizontal paper arms, 0.2 s delays, the graph switching at 0.3 s and 0.6 s."""
    robots = lagcons.load_paper_fleet(plane="horizontal")[:3]
    graphs = [_edges(3, [(1, 0), (2, 1)]), _edges(3, [(0, 2)]), _edges(3, [(0, 1), (2, 0)])]
    topo = lagcons.SwitchingTopology(graphs, [0.3, 0.6], [0, 1, 2])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    traj = lagcons.simulate(
        robots, ctrl, topo, Q0[:3], t_final=0.9, dt=0.005, delays=0.2, progress=False
    )
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("delayed") / "p.html")
    return path, traj, robots


def _check_switches(page, traj, times) -> dict:
    """At each time the page's graph, overlay and arrows are the topology's; the last state."""
    for time in times:
        state = browser.page_state(page, time=time, size=SIZE)
        k = int(np.searchsorted(traj.t, time + 1e-9, side="right") - 1)
        g = int(traj.graph_index[k])
        assert state["graph"] == g and state["graph_name"] == f"G{g + 1}"
        assert {tuple(e) for e in state["edges"]} == active_edges(traj, time), time
        assert f"graph G{g + 1}" in state["overlay"]
        assert f"t = {time:.2f} s" in state["overlay"]
    return state


@pytest.mark.browser
@pytest.mark.slow
def test_arrows_follow_the_graph_at_switch_instants(two_link_page, delayed_page):
    """At exact switch times and just after, the arrows in the scene are the new graph's edges."""
    _check_switches(two_link_page[0], two_link_page[1], (1.0, 1.02, 2.0))
    state = _check_switches(delayed_page[0], delayed_page[1], (0.3, 0.6, 0.62))
    assert "delays Tij = 0.2 s" in state["overlay"]  # the delayed page says so


def _overlaps(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _check_framing(state, size, robots):
    """Each robot's box lies in the canvas (and off MeshCat's panel when it is shown); each has
    its label, on screen, and no two labels overlap."""
    w, h = size
    assert state["size"] == [w, h] and state["panel_open"] is False
    panel = state["panel"]
    if state["panel_shown"]:
        assert panel[2] - panel[0] > 50 and panel[3] - panel[1] > 5  # the collapsed panel
    else:
        assert state["axes_shown"] is False  # MeshCat's panel and axes: hidden unless asked
    for i, r in enumerate(state["robots"]):
        x0, y0, x1, y1 = r["screen_box"]
        assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h, (size, r)
        if state["panel_shown"]:
            assert not _overlaps(r["screen_box"], panel), (size, r, panel)
        label = r["label"]
        assert label["text"] == f"{i} {robots[i].name}"
        lx0, ly0, lx1, ly1 = label["box"]
        assert 0 <= lx0 < lx1 <= w and 0 <= ly0 < ly1 <= h, (size, label)
    boxes = [r["label"]["box"] for r in state["robots"]]
    clash = [(i, j) for i in range(len(boxes)) for j in range(i) if _overlaps(boxes[i], boxes[j])]
    assert not clash, (size, clash)


SIZES = [(800, 500), (1280, 800), (600, 900)]


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("size", SIZES)
def test_every_robot_and_label_on_screen_clear_of_the_panel(two_link_page, size):
    """Each robot's box lies in the canvas and off the (collapsed) panel; each has its label."""
    page, traj, robots = two_link_page
    state = browser.page_state(page, time=0.0, size=size)
    assert state["camera"] == "PerspectiveCamera" and state["source"] == "embedded"
    _check_framing(state, size, robots)


# ---------------------------------------------------------------------------- issue 14: live


@pytest.fixture(scope="module")
def live_delayed(delayed_page):
    """The delayed three-arm run in the live viewer (the page served at web_url)."""
    _, traj, robots = delayed_page
    with playback.play(traj, robots, title="live: 3 arms") as live:
        yield live, traj, robots


@pytest.fixture(scope="module")
def live_two_link(paper_run, fleet):
    """The paper fleet's run in the live viewer, opening orthographic from the top."""
    with playback.play(paper_run, fleet, view="top", orthographic=True) as live:
        yield live, paper_run, fleet


def _get(url: str) -> str:
    with urllib.request.urlopen(url, timeout=10) as resp:
        return resp.read().decode()


def _keyed(live, path: str = "", scheme: str = "http") -> str:
    """The viewer's ``path`` with the session key (what a page's cookie carries)."""
    base, key = live.web_url.split("?key=")
    return f"{base.replace('http', scheme, 1)}{path}?key={key}"


def test_live_viewer_serves_the_playback_page(live_delayed):
    """web_url serves the playback page (websocket mode, bar, legend, the run's manifest)."""
    import json

    live, traj, robots = live_delayed
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/\?key=[\w-]{40,}", live.web_url), live.web_url
    text = _get(live.web_url)
    assert 'id="lagcons-time"' in text and 'id="lagcons-legend"' in text
    assert 'src="/static/main.min.js"' in text and "<title>live: 3 arms</title>" in text
    raw = re.search(r'id="lagcons-manifest">(.*?)</script>', text, re.S).group(1)
    manifest = json.loads(raw.replace("<\\/", "</"))
    assert manifest["source"] == "websocket"
    assert [r["name"] for r in manifest["robots"]] == [r.name for r in robots]
    times = np.asarray(manifest["frame_times"]) + traj.t[0]
    samples = playback.frame_samples(traj.t, 50, times)
    assert manifest["frame_graph"] == traj.graph_index[samples].tolist()
    assert "0.2 s" in manifest["delays"]
    assert _get(_keyed(live, "static/main.min.js")) == playback.page._viewer_js()


def _websocket_frames(url: str, seconds: float = 1.5) -> list:
    """The messages a websocket client at ``url`` receives within ``seconds``."""
    import asyncio

    from tornado.websocket import websocket_connect

    async def collect() -> list:
        conn = await websocket_connect(url)
        frames = []
        loop = asyncio.get_running_loop()
        deadline = loop.time() + seconds
        while loop.time() < deadline:
            try:
                msg = await asyncio.wait_for(conn.read_message(), deadline - loop.time())
            except asyncio.TimeoutError:
                break
            if msg is None:
                break
            frames.append(msg)
        conn.close()
        return frames

    return asyncio.run(collect())


def test_live_viewer_text_messages_go_to_lagcons_pages_only(live_delayed):
    """The stock MeshCat viewer (websocket at /) gets binary scene messages only; a lagcons
    page (/?lagcons=1) gets the same, then the text message that the scene is complete."""
    live = live_delayed[0]
    ws = _keyed(live, scheme="ws")
    stock = _websocket_frames(ws)
    page = _websocket_frames(ws + "&lagcons=1")
    assert stock and all(isinstance(f, bytes) for f in stock)
    assert [f for f in page if isinstance(f, bytes)] == stock
    assert page[-1] == '{"type": "lagcons_scene_end"}'


def test_live_viewer_shows_a_placeholder_until_its_page_and_replaces_a_scene(fleet, paper_run):
    """Before play() sends the page, web_url says it waits; a second play() replaces the scene."""
    with playback.LiveViewer() as live:
        assert "the scene is being sent" in _get(live.web_url)
        playback.play(paper_run, fleet, viewer=live)
        assert "lagcons-manifest" in _get(live.web_url)
        robots = fleet[:2]
        traj = _pair_run(robots, dt=0.005, t_final=0.2)
        playback.play(traj, robots, viewer=live)
        held = sorted(c["path"] for c in _server_scene(live) if c["type"] == "set_object")
        expected = _scene(traj, robots).commands
        assert held == sorted(c["path"] for c in expected if c["type"] == "set_object")
        assert '"name": "arm2"' not in _get(live.web_url)  # the page is the new run's


def test_live_viewer_refuses_bad_page_options(fleet, paper_run):
    """play() with a bad view, flag or title raises a LagconsError naming it."""
    for bad, error in (
        ({"view": "below"}, "view = 'below' is not a preset view"),
        ({"orthographic": "yes"}, "orthographic = 'yes' is not a bool"),
        ({"title": 3}, "title = 3 is not a str"),
    ):
        with pytest.raises(lagcons.InvalidArgumentError, match=error) as info:
            playback.play(paper_run, fleet, **bad)
        assert info.value.valid is not None


@pytest.mark.browser
@pytest.mark.slow
def test_live_viewer_arrows_and_overlay_at_switch_instants(live_delayed):
    """The live page: at switch times and just after, arrows = topology edges; overlay, labels."""
    live, traj, robots = live_delayed
    state = _check_switches(live.web_url, traj, (0.3, 0.6, 0.62))
    assert state["source"] == "websocket"
    assert "delays Tij = 0.2 s" in state["overlay"] and "live: 3 arms" in state["overlay"]
    assert [r["label"]["text"] for r in state["robots"]] == [
        f"{i} {r.name}" for i, r in enumerate(robots)
    ]
    for r in state["robots"]:
        assert r["meshes"] > 0 and r["visible_meshes"] == r["meshes"], r


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("size", SIZES)
def test_live_viewer_frames_every_robot_and_label(live_delayed, size):
    """The live page frames its camera as the offline page: robots, labels on screen, off panel."""
    live, traj, robots = live_delayed
    state = browser.page_state(live.web_url, time=0.45, size=size, view="iso", orthographic=False)
    assert state["camera"] == "PerspectiveCamera" and state["view"] == "iso"
    _check_framing(state, size, robots)


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("size", SIZES)
def test_orthographic_camera_frames_every_robot(live_two_link, size):
    """An orthographic camera (the live page opened with one) frames the six arms at each size."""
    live, traj, robots = live_two_link
    state = browser.page_state(live.web_url, time=1.0, size=size)
    assert state["camera"] == "OrthographicCamera" and state["view"] == "top"
    _check_framing(state, size, robots)


@pytest.mark.browser
@pytest.mark.slow
def test_offline_page_switches_to_orthographic(two_link_page, tmp_path, fleet, paper_run):
    """export_html(orthographic=True) opens orthographic; #ortho=0 / 1 switch either page."""
    page = playback.export_html(paper_run, fleet, tmp_path / "o.html", orthographic=True)
    state = browser.page_state(page, time=2.0, size=(600, 900), view="front")
    assert state["camera"] == "OrthographicCamera" and state["view"] == "front"
    _check_framing(state, (600, 900), fleet)
    assert browser.page_state(page, time=2.0, size=SIZE, orthographic=False)["camera"] == (
        "PerspectiveCamera"
    )
    state = browser.page_state(two_link_page[0], time=2.0, size=SIZE, orthographic=True)
    assert state["camera"] == "OrthographicCamera"


def test_browser_helpers_name_bad_urls_and_views(tmp_path):
    """page_state / render_screenshot refuse a missing page, a bad view or ortho flag."""
    with pytest.raises(lagcons.InvalidArgumentError, match="does not exist"):
        browser.page_state(tmp_path / "none.html", time=0.0)
    page = tmp_path / "p.html"
    page.write_text("<html></html>")
    with pytest.raises(lagcons.InvalidArgumentError, match="view = 'below'") as info:
        browser.render_screenshot(page, tmp_path / "x.png", view="below")
    assert "top" in info.value.valid
    with pytest.raises(lagcons.InvalidArgumentError, match="orthographic = 1"):
        browser.page_state("http://127.0.0.1:1/", time=0.0, orthographic=1)
    assert not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------------- issue 22: pages


@pytest.fixture(scope="module")
def between_frames_page(tmp_path_factory):
    """Six horizontal paper arms; the graph switches every 50 ms among the paper's graphs (at
    odd multiples of 50 ms, e.g. 0.45 s, between the 50 fps frames)."""
    robots = lagcons.load_paper_fleet(plane="horizontal")
    switches = [0.05 * k for k in range(1, 20)]
    topo = lagcons.SwitchingTopology(
        lagcons.paper_graphs(), switches, [k % 3 for k in range(len(switches) + 1)]
    )
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    traj = lagcons.simulate(robots, ctrl, topo, Q0, t_final=1.0, dt=0.005, progress=False)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("between") / "p.html")
    return path, traj, robots


@pytest.mark.browser
@pytest.mark.slow
def test_a_switch_between_frames_shows_the_new_graph(between_frames_page):
    """#t=0.45 (a switch between the 50 fps frames 0.44 and 0.46) shows the new graph, its
    arrows and t = 0.45 s; just before it, the old one. The page opens top-down (planar arms)
    and lifts the arrows above the arms."""
    page, traj, robots = between_frames_page
    state = _check_switches(page, traj, (0.15, 0.45))
    assert state["view"] == "top" and state["edge_lift"] > 0
    before = browser.page_state(page, time=0.449, size=SIZE)
    assert before["graph"] != state["graph"]  # the frame before the switch: the old graph
    assert {tuple(e) for e in before["edges"]} == active_edges(traj, 0.449)


@pytest.fixture(scope="module")
def thirty_page(tmp_path_factory):
    """Thirty horizontal paper arms on a ring graph (the default circle layout)."""
    base = lagcons.load_paper_fleet(plane="horizontal")
    robots = [base[i % 6] for i in range(30)]
    ring = _edges(30, [((i + 1) % 30, i) for i in range(30)])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    q0 = np.random.default_rng(0).uniform(-1.5, 1.5, (30, 2))
    traj = lagcons.simulate(robots, ctrl, ring, q0, t_final=0.2, dt=0.005, progress=False)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("thirty") / "p.html")
    return path, traj, robots


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("view", ["iso", "top", "front"])
def test_labels_of_thirty_robots_do_not_overlap(thirty_page, view):
    """On a 30-robot fleet every label is on screen and no two labels overlap, in each view."""
    page, _, robots = thirty_page
    state = browser.page_state(page, time=0.1, size=(1200, 800), view=view)
    _check_framing(state, (1200, 800), robots)


class _SilentViewer:
    """A server of a live-mode playback page whose websocket accepts and never sends a scene:
    the page waits for it (as a live page does before its scene arrives)."""

    def __init__(self, html: str) -> None:
        import asyncio
        import threading

        import tornado.web
        import tornado.websocket

        page, viewer_js = html, playback.page._viewer_js()

        class Page(tornado.web.RequestHandler):
            def get(self) -> None:
                self.write(page)

        class Script(tornado.web.RequestHandler):
            def get(self) -> None:
                self.set_header("Content-Type", "application/javascript")
                self.write(viewer_js)

        class Silent(tornado.websocket.WebSocketHandler):
            def on_message(self, message: object) -> None:  # pragma: no cover - none come
                pass

        self.ready = threading.Event()

        def serve() -> None:
            async def main() -> None:
                app = tornado.web.Application(
                    [(r"/", Silent), (r"/page.html", Page), (r"/static/main.min.js", Script)]
                )
                server = app.listen(0, address="127.0.0.1")
                self.port = next(iter(server._sockets.values())).getsockname()[1]
                self.stop = asyncio.Event()
                self.loop = asyncio.get_running_loop()
                self.ready.set()
                await self.stop.wait()
                server.stop()

            asyncio.run(main())

        self.thread = threading.Thread(target=serve, daemon=True)
        self.thread.start()
        self.ready.wait(10)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.stop.set)
        self.thread.join(10)


@pytest.mark.browser
def test_a_page_says_it_is_loading_before_its_scene(tmp_path, fleet, paper_run):
    """Until its scene has arrived the page says "loading" and its control bar is inert (a live
    page whose websocket stays silent); an offline page, once loaded, says nothing."""
    scene = _scene(paper_run, fleet)
    options = playback.page._page_options(False, True, "auto", False)
    server = _SilentViewer(playback.page._page(scene, "waiting", options=options, live=True))
    try:
        url = f"http://127.0.0.1:{server.port}/page.html"
        dom = browser._run(["--dump-dom", url], SIZE, 3000, 120)
        png = browser.render_screenshot(url, tmp_path / "loading.png", size=SIZE, budget_ms=3000)
    finally:
        server.close()
    status = re.search(r'<div id="lagcons-status"([^>]*)>(.*?)</div>', dom, re.S)
    assert status is not None and "hidden" not in status.group(1)
    assert "loading the scene" in status.group(2)
    assert re.search(r'<body class="lagcons-loading"', dom)
    css = re.search(r"body\.lagcons-loading #lagcons-bar \{([^}]*)\}", dom).group(1)
    assert "pointer-events: none" in css
    import matplotlib.image as mpimg

    rgb = mpimg.imread(png)[..., :3]
    h, w = rgb.shape[:2]
    middle = rgb[int(0.3 * h) : int(0.55 * h), int(0.25 * w) : int(0.75 * w)]
    assert (middle.min(axis=-1) > 0.85).mean() > 0.15  # the message's light box ...
    assert (middle.max(axis=-1) < 0.3).sum() > 50  # ... and its dark text
    assert browser.page_state(_page_file(tmp_path, scene), time=0.0, size=SIZE)["status"] == ""


def _page_file(tmp_path, scene):
    """The offline page of ``scene``, written to tmp_path/offline.html."""
    options = playback.page._page_options(False, True, "auto", False)
    path = tmp_path / "offline.html"
    path.write_text(playback.page._page(scene, "offline", options=options))
    return path


@pytest.mark.browser
def test_a_damaged_page_shows_its_error(two_link_page, tmp_path):
    """A page whose embedded scene cannot be decoded says so on screen (in red), not an empty
    grid; page_state reports the failure."""
    text = two_link_page[0].read_text()
    start = text.index('id="lagcons-data">') + len('id="lagcons-data">')
    damaged = tmp_path / "damaged.html"
    damaged.write_text(text[: start + 200] + "!!!!" + text[start + 204 :])  # not base64
    url = browser._url(damaged, None, SIZE)
    dom = browser._run(["--dump-dom", url], SIZE, 15000, 120)
    status = re.search(r'<div id="lagcons-status"([^>]*)>(.*?)</div>', dom, re.S)
    assert "lagcons-error" in status.group(1) and "hidden" not in status.group(1)
    assert "The scene could not be shown" in status.group(2)
    with pytest.raises(lagcons.PlaybackError, match="the page failed"):
        browser.page_state(damaged, time=0.0, size=SIZE)
    png = browser.render_screenshot(damaged, tmp_path / "damaged.png", size=SIZE)
    import matplotlib.image as mpimg

    rgb = mpimg.imread(png)[..., :3]
    red = (rgb[..., 0] > 0.55) & (rgb[..., 1] < 0.25) & (rgb[..., 2] < 0.25)
    assert red.sum() > 100  # the message's red text and border


@pytest.mark.browser
@pytest.mark.slow
def test_meshcat_controls_only_when_asked(tmp_path, fleet, paper_run):
    """MeshCat's axes and panel are hidden by default; controls=True (or #controls=1) shows them."""
    page = playback.export_html(paper_run, fleet, tmp_path / "c.html", controls=True)
    state = browser.page_state(page, time=1.0, size=(800, 500))
    assert state["panel_shown"] and state["axes_shown"]
    _check_framing(state, (800, 500), fleet)


def test_inline_page_embeds_the_page_in_an_iframe(two_link_page, tmp_path):
    """inline(page) shows the page in a notebook cell: an iframe whose srcdoc is the page."""
    import html

    shown = playback.inline(two_link_page[0], height=300)._repr_html_()
    doc = re.match(r'<iframe srcdoc="(.*?)" style="width: 100%; height: 300px', shown, re.S)
    assert doc is not None and html.unescape(doc.group(1)) == two_link_page[0].read_text()
    (tmp_path / "other.html").write_text("<html></html>")
    with pytest.raises(lagcons.InvalidArgumentError, match="not a lagcons playback page"):
        playback.inline(tmp_path / "other.html")
    with pytest.raises(lagcons.InvalidArgumentError, match="cannot read the page"):
        playback.inline(tmp_path / "missing.html")
    with pytest.raises(lagcons.InvalidArgumentError, match="height = 5"):
        playback.inline(two_link_page[0], height=5)


@pytest.mark.browser
def test_inline_page_draws_in_its_iframe(two_link_page, tmp_path):
    """The iframe of inline(page), in a page of its own (as in a notebook), draws the robots."""
    import matplotlib.image as mpimg

    cell = tmp_path / "cell.html"
    cell.write_text(
        "<html><body style='margin:0'>"
        + playback.inline(two_link_page[0], height=400)._repr_html_()
        + "</body></html>"
    )
    png = browser.render_screenshot(cell, tmp_path / "cell.png", size=(800, 440))
    rgb = (mpimg.imread(png)[..., :3] * 255).round()
    blue = np.all(np.abs(rgb - [0x00, 0x72, 0xB2]) < 40, axis=-1)  # robot 0's colour
    assert blue.sum() > 30
