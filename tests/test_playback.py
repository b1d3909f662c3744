"""3D playback: the offline page (checked in headless Chromium) and the live viewer."""

from __future__ import annotations

import os
import re
import urllib.request

import numpy as np
import pytest

import _playback_fixtures as fx
import lagcons
from lagcons import browser, playback

CHROMIUM = browser.find_chromium()
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium found (install Debian's chromium or set LAGCONS_CHROMIUM)"
)
SIZE = (480, 320)  # small windows keep each browser run at a few seconds
T_GRAPH0, T_GRAPH1 = 1.0, 3.0  # the fixture's graph switches every 2 s


@pytest.fixture(scope="module")
def two_link_page(tmp_path_factory):
    robots = [fx.two_link(f"arm{i}") for i in range(6)]
    traj = fx.trajectory(6, 2)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("two") / "p.html")
    return path, traj, robots


@pytest.fixture(scope="module")
def ur_page(tmp_path_factory):
    robots = [fx.ur("ur5", "left"), fx.ur("ur5", "right")]
    traj = fx.trajectory(2, 6)
    path = playback.export_html(traj, robots, tmp_path_factory.mktemp("ur") / "p.html")
    return path, traj, robots


# ---------------------------------------------------------------------------- no browser


def test_frames_show_the_sample_at_or_before():
    """Frame k shows the last sample at or before t[0] + k / fps."""
    t = np.array([0.0, 0.013, 0.02, 0.05, 0.1])
    assert playback.frame_samples(t, 50.0).tolist() == [0, 2, 2, 3, 3, 4]
    assert playback.frame_samples(np.arange(0, 1.0001, 0.001), 50.0).tolist() == list(
        range(0, 1001, 20)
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


def test_meshes_are_sent_once_per_file():
    """Two UR5 copies send each of UR5's 7 visual meshes once, referenced twice."""
    robots = [fx.ur("ur5"), fx.ur("ur5", "b")]
    scene = playback._build_scene(
        fx.trajectory(2, 6, duration=0.2),
        robots,
        fps=50.0,
        base_placements=None,
        edge_anchor="base",
        colors=None,
        edge_height=None,
    )
    _, unique, refs = playback._encode_payload(scene)
    assert (unique, refs) == (7, 14)


def test_own_materials_split_meshes_per_colour():
    """colors='materials' keeps the DAE colours: more, differently coloured parts."""
    robot = fx.ur("ur5")
    one = playback._geometry_parts(robot, playback._MeshCache(), own_materials=False)
    own = playback._geometry_parts(robot, playback._MeshCache(), own_materials=True)
    assert len(one) == 7 and len(own) > len(one)
    assert len({p.colour for p in own}) >= 2


def test_robot_without_geometry_gets_primitives():
    """A robot with no visual or collision model is drawn with spheres and cylinders."""
    parts = playback._geometry_parts(fx.two_link(geometry=False), playback._MeshCache(), False)
    kinds = sorted(p.geometry["type"] for p in parts)
    assert (
        kinds.count("SphereGeometry") == 2 and kinds.count("CylinderGeometry") == 3
    )  # base post, 2 links


def test_default_layout_is_a_circle_around_the_origin():
    """Default bases lie on a circle centred at the origin, equally spaced."""
    bases = playback.default_base_placements([fx.two_link() for _ in range(6)])
    pos = bases[:, :2, 3]
    np.testing.assert_allclose(pos.mean(axis=0), 0.0, atol=1e-12)
    radii = np.linalg.norm(pos, axis=1)
    np.testing.assert_allclose(radii, radii[0])
    gaps = np.linalg.norm(pos - np.roll(pos, 1, axis=0), axis=1)
    np.testing.assert_allclose(gaps, gaps[0])


def test_export_is_atomic(tmp_path):
    """The page is written whole and no temporary file remains."""
    out = playback.export_html(
        fx.trajectory(1, 2, duration=0.1), [fx.two_link()], tmp_path / "a.html"
    )
    assert out.read_text().rstrip().endswith("</html>")
    assert os.listdir(tmp_path) == ["a.html"]


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"fps": 0.0}, lagcons.InvalidArgumentError),
        ({"base_placements": np.zeros((3, 3))}, lagcons.ShapeError),
        ({"edge_anchor": "tip"}, lagcons.InvalidArgumentError),
        ({"colors": ["#ff0000", "blue!"]}, lagcons.InvalidArgumentError),
        ({"colors": "rainbow"}, lagcons.InvalidArgumentError),
    ],
)
def test_bad_arguments_raise(tmp_path, kwargs, error):
    """Bad fps, placements, anchors and colours raise a LagconsError naming the value."""
    with pytest.raises(error) as info:
        playback.export_html(
            fx.trajectory(2, 2, duration=0.1),
            [fx.two_link(), fx.two_link()],
            tmp_path / "x.html",
            **kwargs,
        )
    assert info.value.valid is not None


def test_dof_mismatch_raises(tmp_path):
    """A trajectory with the wrong number of joints raises DofMismatchError."""
    with pytest.raises(lagcons.DofMismatchError):
        playback.export_html(
            fx.trajectory(1, 3, duration=0.1), [fx.two_link()], tmp_path / "x.html"
        )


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


def test_live_viewer_is_loopback_only_and_closes_cleanly():
    """play() serves on 127.0.0.1 only and close() leaves no server process behind."""
    traj = fx.trajectory(2, 2, duration=0.2)
    with playback.play(traj, [fx.two_link(), fx.two_link()]) as live:
        port = int(live.web_url.rsplit(":", 1)[1].split("/")[0])
        assert _listening_addresses(port) == {"0100007F"}
        zport = int(live.zmq_url.rsplit(":", 1)[1])
        assert _listening_addresses(zport) == {"0100007F"}
        with urllib.request.urlopen(live.web_url, timeout=10) as resp:
            assert b"MeshCat.Viewer" in resp.read()
        pid = live.pid
        assert _group_members(pid)
    assert not live.running
    assert _group_members(pid) == []
    assert _listening_addresses(port) == set()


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


def _check_page(page, traj, robots, tmp_path):
    for time in (T_GRAPH0, T_GRAPH1):
        state = browser.page_state(page, time=time, size=SIZE)
        assert state["size"] == list(SIZE)
        assert [r["name"] for r in state["robots"]] == [r.name for r in robots]
        for r in state["robots"]:
            assert r["meshes"] > 0 and r["visible_meshes"] == r["meshes"], r
        assert {tuple(e) for e in state["edges"]} == fx.active_edges(traj, time), time
    shot = _png(browser.render_screenshot(page, tmp_path / "fleet.png", time=T_GRAPH1, size=SIZE))
    empty = _png(
        browser.render_screenshot(
            page, tmp_path / "empty.png", time=T_GRAPH1, size=SIZE, hide="robots,edges"
        )
    )
    assert shot.shape == empty.shape == (SIZE[1], SIZE[0], 3)
    for r in state["robots"]:  # state at T_GRAPH1: same camera and time as the shots
        assert _changed_fraction(shot, empty, r["screen_box"]) > 0.05, r


@needs_browser
def test_two_link_fleet_in_chromium(two_link_page, tmp_path):
    """Six 2-link arms are all drawn and the edges shown match the graph at two times."""
    page, traj, robots = two_link_page
    _check_page(page, traj, robots, tmp_path)


@needs_browser
def test_ur_fleet_in_chromium(ur_page, tmp_path):
    """Two UR5 with meshes are drawn and the edges shown match the graph at two times."""
    page, traj, robots = ur_page
    assert fx.active_edges(traj, T_GRAPH0) != fx.active_edges(traj, T_GRAPH1)
    _check_page(page, traj, robots, tmp_path)
