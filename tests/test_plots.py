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


def test_position_and_torque_figures_plot_every_robot_and_joint(traj):
    """One panel per joint, one line per robot, data equal to the trajectory's."""
    fig = plots.plot_positions(traj)
    assert len(fig.axes) == 2
    for c, ax in enumerate(fig.axes):
        assert len(ax.lines) == 3
        np.testing.assert_array_equal(ax.lines[2].get_ydata(), traj.q[:, 2, c])
    fig = plots.plot_torques(traj)
    joint2 = next(ax for ax in fig.axes if ax.get_label() == "joint 2")
    np.testing.assert_array_equal(joint2.lines[0].get_ydata(), traj.tau[:, 0, 1])


def _axes(fig, label):
    return next(ax for ax in fig.axes if ax.get_label() == label)


def test_torque_figure_marks_every_switch_and_zooms_on_the_start(traj):
    """Ticks mark each switch on the main panels; the zoom panels draw one line per early switch."""
    switches = plots.switch_instants(traj)
    g = traj.graph_index
    np.testing.assert_array_equal(switches, traj.t[1:][g[1:] != g[:-1]])
    assert switches.size > 3
    fig = plots.plot_torques(traj)
    for c in (1, 2):
        main, zoom = _axes(fig, f"joint {c}"), _axes(fig, f"zoom joint {c}")
        rug = next(line for line in main.lines if line.get_label() == "_switches")
        np.testing.assert_array_equal(rug.get_xdata(), switches)
        assert zoom.get_xlim() == (0.0, min(plots.ZOOM, traj.t[-1]))
        vertical = [ln for ln in zoom.lines if np.ptp(ln.get_xdata()) == 0 and len(ln.get_xdata())]
        early = switches[switches <= plots.ZOOM]
        np.testing.assert_allclose(sorted(ln.get_xdata()[0] for ln in vertical), early)
        assert len(zoom.lines) == 3 + early.size  # one curve per robot, one line per switch
    assert "jump at each graph switch" in fig.axes[0].get_title()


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
    for make in (plots.plot_positions, plots.plot_torques):
        fig = make(long)
        ax = _axes(fig, "joint 1")
        assert ax.get_xlim()[1] == plots.PAPER_HORIZON
        assert ax.lines[0].get_xdata()[-1] == plots.PAPER_HORIZON
        assert "first 20 s of a 21 s run" in fig.axes[0].get_title()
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
