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
    np.testing.assert_array_equal(fig.axes[1].lines[0].get_ydata(), traj.tau[:, 0, 1])


def test_convergence_figure_is_log_scale_with_switching(traj):
    """The error and V_i panels are logarithmic; the middle one is the graph index."""
    fig = plots.plot_convergence(traj)
    err_ax, sw_ax, v_ax = fig.axes[:3]
    assert err_ax.get_yscale() == "log" and v_ax.get_yscale() == "log"
    np.testing.assert_array_equal(sw_ax.lines[0].get_ydata(), traj.graph_index + 1)
    assert len(v_ax.lines) == 3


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
