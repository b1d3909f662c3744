"""Figures of a run (issue 5): files, panels and what they show."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons.viz import plots


@pytest.fixture(scope="module")
def traj(fleet):
    fleet = fleet[:3]
    graphs = [lagcons.Digraph.from_edges(3, [(1, 0)]), lagcons.Digraph.from_edges(3, [(2, 1)])]
    topo = lagcons.RandomSwitching(graphs, period=0.05, seed=0)
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    q0 = [[0.5, -0.5], [-0.5, 0.5], [0.0, 1.0]]
    return lagcons.simulate(fleet, ctrl, topo, q0, t_final=0.5, dt=0.005, progress=False)


def test_save_run_figures_writes_readable_pngs(traj, tmp_path):
    """save_run_figures writes the four PNGs, each a real image of sensible size."""
    import matplotlib.image as mpimg

    paths = plots.save_run_figures(traj, tmp_path, title="t")
    assert [p.name for p in paths] == list(plots.RUN_FIGURES)
    for p in paths:
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05  # not a blank page


def test_graph_figure_draws_one_arrow_per_edge(traj):
    """The graph panels have one arrow per edge, the union panel the union's edges."""
    from matplotlib.patches import FancyArrowPatch

    fig = plots.plot_graphs(traj)
    counts = [sum(isinstance(a, FancyArrowPatch) for a in ax.patches) for ax in fig.axes]
    assert counts == [1, 1, 2]
    assert "receives from" in fig._suptitle.get_text()


def test_graph_nodes_stand_where_the_robots_stand(fleet):
    """Nodes sit at the bases seen from above: the 3D page's default circle (robot 0 on +x,
    counter-clockwise) or the given placements; nodes shrink as the fleet grows."""
    from matplotlib.patches import Circle

    from lagcons.models.placement import default_base_placements

    page = default_base_placements(fleet)[:, :2, 3]
    xy = plots.node_positions(6)
    np.testing.assert_allclose(xy, page / np.linalg.norm(page, axis=1).max(), atol=1e-12)
    assert xy[0, 0] == pytest.approx(1.0) and xy[1, 1] > 0  # robot 1 counter-clockwise of 0
    line = np.zeros((3, 3))
    line[:, 0] = [0.0, 2.0, 5.0]
    np.testing.assert_allclose(
        plots.node_positions(3, line)[:, 0], [-7 / 8, -1 / 8, 1.0]
    )  # centred
    with pytest.raises(lagcons.InvalidArgumentError, match="base_placements has shape"):
        plots.node_positions(3, np.zeros((2, 3)))

    def radius(n):
        adj = np.zeros((1, n, n))
        fake = type("T", (), {"graph_adjacency": adj})()
        fig = plots.plot_graphs(fake)
        return next(p for p in fig.axes[0].patches if isinstance(p, Circle)).get_radius()

    assert radius(6) == pytest.approx(0.16) and radius(30) < 0.5 * radius(6)


def _cvd_min_distance(colours, kind):
    """Smallest CIELAB distance between colours seen with a colour-vision deficiency
    (Machado, Oliveira and Fernandes 2009, severity 1)."""
    machado = {
        "deutan": [
            [0.367322, 0.860646, -0.227968],
            [0.280085, 0.672501, 0.047413],
            [-0.011820, 0.042940, 0.968881],
        ],
        "protan": [
            [0.152286, 1.052583, -0.204868],
            [0.114503, 0.786281, 0.099216],
            [-0.003882, -0.048116, 1.051998],
        ],
    }
    rgb = np.array(
        [[(c >> 16 & 255) / 255, (c >> 8 & 255) / 255, (c & 255) / 255] for c in colours]
    )
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    lin = np.clip(lin @ np.array(machado[kind]).T, 0, 1)
    xyz = (
        lin
        @ np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]).T
        / [0.95047, 1.0, 1.08883]
    )
    f = np.where(xyz > 216 / 24389, np.cbrt(xyz), (24389 / 27 * xyz + 16) / 116)
    lab = np.stack([116 * f[:, 1] - 16, 500 * (f[:, 0] - f[:, 1]), 200 * (f[:, 1] - f[:, 2])], 1)
    d = np.linalg.norm(lab[:, None] - lab[None], axis=-1)
    return d[~np.eye(len(colours), dtype=bool)].min()


def test_palette_is_colour_blind_safe_and_never_repeats():
    """Up to 8 robots stay apart for deutan and protan viewers (tab10's green/red do not);
    beyond, colours never repeat; figures and the 3D page use the same ones."""
    from lagcons.viz._plot_common import fleet_colours
    from lagcons.viz.palette import robot_colours
    from lagcons.viz.playback.scene import _robot_colours

    tab10 = [0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B]  # the old palette
    for kind in ("deutan", "protan"):
        assert _cvd_min_distance(robot_colours(8), kind) > 15
        assert _cvd_min_distance(tab10, kind) < 10  # its robots 2 and 3 (green, red) merge
    for n in (9, 30, 100):
        assert len(set(robot_colours(n))) == n
    assert _robot_colours(None, 30)[0] == robot_colours(30)
    assert fleet_colours(30) == [f"#{c:06x}" for c in robot_colours(30)]


def test_position_and_torque_figures_plot_every_robot_and_joint(traj):
    """One panel per joint, one line per robot, data equal to the trajectory's."""
    fig = plots.plot_positions(traj)
    assert len(fig.axes) == 2
    for c, ax in enumerate(fig.axes):
        assert len(ax.lines) == 3
        np.testing.assert_array_equal(ax.lines[2].get_ydata(), traj.q[:, 2, c])
    fig = plots.plot_torques(traj)
    for i in range(3):
        main = _axes(fig, f"robot {i}")
        for c in range(2):
            np.testing.assert_array_equal(main.lines[c].get_ydata(), traj.tau[:, i, c])


def _axes(fig, label):
    return next(ax for ax in fig.axes if ax.get_label() == label)


def test_torque_figure_is_small_multiples_with_every_early_switch(traj):
    """One row per robot with shared axes; each zoom draws one line per switch in its span."""
    switches = plots.switch_instants(traj)
    g = traj.graph_index
    np.testing.assert_array_equal(switches, traj.t[1:][g[1:] != g[:-1]])
    assert switches.size > 3
    fig = plots.plot_torques(traj)
    mains = [_axes(fig, f"robot {i}") for i in range(3)]
    zooms = [_axes(fig, f"zoom robot {i}") for i in range(3)]
    assert len({ax.get_ylim() for ax in mains + zooms}) == 1  # one torque axis for all
    top = np.abs(traj.tau).max()
    assert mains[0].get_ylim()[1] >= top
    early = switches[switches <= plots.ZOOM]
    for zoom in zooms:
        assert zoom.get_xlim() == (0.0, min(plots.ZOOM, traj.t[-1]))
        vertical = [ln for ln in zoom.lines if np.ptp(ln.get_xdata()) == 0 and len(ln.get_xdata())]
        np.testing.assert_allclose(sorted(ln.get_xdata()[0] for ln in vertical), early)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["joint 1: $\\tau_{i,1}$", "joint 2: $\\tau_{i,2}$", "a graph switch"]
    assert "jump" in fig._suptitle.get_text()


def test_large_fleets_get_a_colour_bar_and_blocks(fleet):
    """30 robots: no 30-entry legend but a colour bar of the index; torques in 3 blocks of 10."""
    n = 30
    robots = [fleet[i % 6] for i in range(n)]
    ring = lagcons.Digraph.from_edges(n, [((i + 1) % n, i) for i in range(n)])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    q0 = np.random.default_rng(0).uniform(-1, 1, (n, 2))
    big = lagcons.simulate(robots, ctrl, ring, q0, t_final=0.1, dt=0.01, progress=False)
    fig = plots.plot_positions(big)
    assert all(ax.get_legend() is None for ax in fig.axes)
    inner = [child for ax in fig.axes for child in ax.child_axes]  # inset colour bars
    bars = [ax for ax in fig.axes + inner if "robot $i$ (0-29" in ax.get_ylabel()]
    assert len(bars) == 1
    fig = plots.plot_torques(big)
    assert sum(ax.get_label().startswith("graphs block") for ax in fig.axes) == 3
    assert len([ax for ax in fig.axes if ax.get_label().startswith("zoom robot")]) == n
    conv = plots.plot_convergence(big)
    assert conv.axes[2].get_legend() is None


def test_convergence_figure_is_log_scale_with_graph_shares(traj):
    """Error and V_i panels are logarithmic; the middle one stacks each graph's share per second."""
    fig = plots.plot_convergence(traj)
    err_ax, sw_ax, v_ax = fig.axes[:3]
    assert err_ax.get_yscale() == "log" and v_ax.get_yscale() == "log"
    edges, shares = plots.graph_shares(traj.t, traj.graph_index, 2)
    assert edges[0] == 0.0 and edges[-1] >= traj.t[-1]
    np.testing.assert_allclose(shares.sum(axis=0), 1.0)
    on0 = traj.graph_index[:-1] == 0
    np.testing.assert_allclose(shares[0, 0], np.diff(traj.t)[on0].sum() / traj.t[-1])
    assert [c.get_label() for c in sw_ax.containers] == ["$G_{1}$", "$G_{2}$"]
    heights = [[bar.get_height() for bar in c] for c in sw_ax.containers]
    np.testing.assert_allclose(heights, shares)
    assert len(v_ax.lines) == 3
    assert "Theorem 1" in v_ax.get_title()
    labels = [t.get_text() for t in err_ax.get_legend().get_texts()]
    assert labels[0] == "$10^{-3}$ rad"  # mathtext, not "1e-3"


def test_each_run_cites_its_theorem(fleet):
    """Theorem 1 without delay, Theorem 2 with delays on a fixed graph, Theorem 3 with both."""
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    q0 = [[0.5, -0.5], [-0.5, 0.5]]
    graphs = [lagcons.Digraph.from_edges(2, [(1, 0)]), lagcons.Digraph.from_edges(2, [(0, 1)])]
    kw = dict(t_final=0.3, dt=0.005, progress=False, delays=0.1)
    fixed = lagcons.simulate(fleet[:2], ctrl, graphs[0], q0, **kw)
    switching = lagcons.simulate(
        fleet[:2], ctrl, lagcons.RandomSwitching(graphs, period=0.05, seed=0), q0, **kw
    )
    assert plots.theorem(fixed) == "Theorem 2" and plots.theorem(switching) == "Theorem 3"
    assert "Theorem 3" in plots.plot_convergence(switching).axes[2].get_title()
    assert "$T_{ij}$ = 0.1 s" in plots.plot_positions(fixed).axes[0].get_title()


def test_paper_figures_span_the_paper_horizon_and_convergence_the_run(fleet):
    """A run past 20 s: positions and torques stop at 20 s, the convergence figure does not."""
    graph = lagcons.Digraph.from_edges(2, [(1, 0)])
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    long = lagcons.simulate(
        fleet[:2], ctrl, graph, [[0.5, -0.5], [-0.5, 0.5]], t_final=21.0, dt=0.01, progress=False
    )
    for make, label in ((plots.plot_positions, "joint 1"), (plots.plot_torques, "robot 0")):
        fig = make(long)
        ax = _axes(fig, label)
        assert ax.get_xlim()[1] == plots.PAPER_HORIZON
        assert ax.lines[0].get_xdata()[-1] == plots.PAPER_HORIZON
        title = fig._suptitle.get_text() if fig._suptitle else fig.axes[0].get_title()
        assert "first 20 s of a 21 s run" in title
    assert plots.plot_convergence(long).axes[0].get_xlim()[1] == 21.0


def test_output_folder_rules(traj, tmp_path):
    """A missing folder is made; a file, or a folder of someone else's files, is refused."""
    paths = plots.save_run_figures(traj, tmp_path / "absent" / "deeper")
    assert all(p.is_file() for p in paths)
    again = plots.save_run_figures(traj, tmp_path / "absent" / "deeper")  # lagcons's own files
    assert again == paths
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "graphs.png").write_bytes(b"a user's picture")
    with pytest.raises(lagcons.OutputError, match="did not write.*graphs.png"):
        plots.save_run_figures(traj, tmp_path / "theirs")
    assert (tmp_path / "theirs" / "graphs.png").read_bytes() == b"a user's picture"
    assert sorted(p.name for p in (tmp_path / "theirs").iterdir()) == ["graphs.png"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(lagcons.OutputError, match="is a file"):
        plots.save_run_figures(traj, tmp_path / "file")
