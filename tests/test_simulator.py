"""The controller and the RK4 network simulator (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons.reference import simulate_reference

PAPER_Q0 = np.array(
    [
        [np.pi / 6, np.pi / 3],
        [-np.pi / 6, np.pi / 6],
        [-np.pi / 2, np.pi / 2],
        [np.pi / 3, -np.pi / 6],
        [-2 * np.pi / 3, -2 * np.pi / 3],
        [np.pi / 2, -np.pi / 2],
    ]
)
PAPER_GAINS = dict(alpha=3.0, K=30.0, Gamma=6.0)


@pytest.fixture(scope="module")
def fleet():
    return lagcons.load_paper_fleet()


@pytest.fixture(scope="module")
def paper_topology():
    return lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)


def ring(n):
    return lagcons.Digraph.from_edges(n, [(i, (i + 1) % n) for i in range(n)])


def _simpson(y, dt):
    """Composite Simpson on a uniform grid with an even number of intervals."""
    assert (y.shape[0] - 1) % 2 == 0
    return dt / 3 * (y[0] + 4 * y[1:-1:2].sum(0) + 2 * y[2:-1:2].sum(0) + y[-1])


def _check_lyapunov_identity(traj, K):
    """V_i non-increasing and V_i(T) - V_i(0) = -int s^T K s dt."""
    V = traj.lyapunov()
    dt = traj.t[1] - traj.t[0]
    assert np.all(np.diff(V, axis=0) <= 1e-9 * V[0]), "V_i increased"
    sKs = np.einsum("tim,tim->ti", traj.s, K * traj.s)
    drop = V[0] - V[-1]
    integral = _simpson(sKs, dt)
    np.testing.assert_allclose(drop, integral, rtol=2e-3)
    assert np.all(drop > 0.1 * V[0])  # the identity is tested on a real decrease


def test_lyapunov_identity_two_link_fleet_switching(fleet, paper_topology):
    """Along a switching run of the 2-link fleet, dV_i/dt = -s_i^T K s_i."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=2.0, dt=0.001)
    _check_lyapunov_identity(traj, 30.0)


def test_lyapunov_identity_six_dof_arm():
    """The same identity for three 6-DOF UR5 arms on a ring."""
    ur5 = lagcons.Robot.from_example_robot_data("ur5")
    robots = [ur5, ur5.with_parameters_scaled(seed=1), ur5.with_parameters_scaled(seed=2)]
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-1, 1, (3, 6))
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=20.0, Gamma=2.0)
    topo = lagcons.SwitchingTopology(
        [ring(3), lagcons.Digraph.from_edges(3, [(0, 2)])], [0.2, 0.35], [0, 1, 0]
    )
    traj = lagcons.simulate(robots, ctrl, topo, q0, t_final=0.5, dt=0.0005)
    _check_lyapunov_identity(traj, 20.0)


@pytest.fixture(scope="module")
def paper_run(fleet, paper_topology):
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    return lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=40.0, dt=0.005)


def test_paper_setting_reaches_consensus(paper_run):
    """The paper's setting: consensus error and velocities fall below 1e-3 within the run."""
    err = paper_run.consensus_error()
    vel = paper_run.velocity_norm()
    assert err[0] > 1.0
    assert err[-1] < 1e-3
    assert vel[-1] < 1e-3
    assert paper_run.time_to_consensus(1e-3) is not None


def test_gravity_in_plane_consensus_is_not_the_origin(paper_run):
    """With gravity in the plane of motion the common position is not the origin."""
    value = paper_run.consensus_value()
    assert np.linalg.norm(value) > 0.05
    assert np.all(np.abs(paper_run.q[-1] - value) < 1e-3)


def test_no_spanning_tree_groups_settle_apart(fleet):
    """Two groups that never hear each other reach two different agreements."""
    a = [(0, 1), (1, 2), (2, 0)]
    b = [(3, 4), (4, 5), (5, 3)]
    graph = lagcons.Digraph.from_edges(6, a + b)
    assert not graph.has_spanning_tree()
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, t_final=25.0, dt=0.005)
    q = traj.q[-1]
    spread_a = np.abs(q[:3] - q[:3].mean(0)).max()
    spread_b = np.abs(q[3:] - q[3:].mean(0)).max()
    gap = np.abs(q[:3].mean(0) - q[3:].mean(0)).max()
    assert spread_a < 1e-2 and spread_b < 1e-2
    assert gap > 0.1


def test_zero_delays_equal_undelayed(fleet, paper_topology):
    """A zero delay matrix goes through the delay machinery and gives the undelayed run."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=1.0, dt=0.005)
    plain = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)
    zero = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, delays=np.zeros((6, 6)), **kw)
    np.testing.assert_allclose(zero.q, plain.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(zero.tau, plain.tau, rtol=0, atol=1e-10)


def test_one_second_delays_still_reach_consensus(fleet, paper_topology):
    """Theorem 3: switching plus 1 s delays on every edge still gives consensus."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(
        fleet,
        ctrl,
        paper_topology,
        PAPER_Q0,
        t_final=60.0,
        dt=0.005,
        delays=1.0,
        record_every=10,
    )
    err = traj.consensus_error()
    assert err[-1] < 1e-2 * err[0]
    assert err[-1] < 1e-2
    assert traj.velocity_norm()[-1] < 1e-2


def _order_errors(fleet, delays):
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    graph = ring(6)
    kw = dict(t_final=0.6, delays=delays, progress=False)
    fine = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, dt=0.00025, **kw)
    errs = []
    for dt in (0.004, 0.002, 0.001):
        run = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, dt=dt, **kw)
        errs.append(max(np.abs(run.q[-1] - fine.q[-1]).max(), np.abs(run.v[-1] - fine.v[-1]).max()))
    return np.array(errs)


@pytest.mark.parametrize("delays", [None, 0.2], ids=["no-delay", "delay-0.2s"])
def test_fourth_order(fleet, delays):
    """Halving dt divides the error by about 16, with and without delays."""
    errs = _order_errors(fleet, delays)
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios > 12) and np.all(ratios < 21), (errs, ratios)


@pytest.mark.parametrize("delays", [None, 0.1, "matrix"], ids=["none", "uniform", "matrix"])
def test_batched_agrees_with_reference(fleet, delays):
    """The batched simulator agrees with the per-robot reference to 1e-9."""
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.03, seed=4)
    if delays == "matrix":
        delays = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(6, 6))
    ctrl = lagcons.DynamicFeedbackConsensus(
        alpha=3.0, K=[30.0, 25.0, np.diag([30.0, 20.0]), 30.0, 30.0, 28.0], Gamma=6.0
    )
    kw = dict(t_final=0.4, dt=0.007, delays=delays)
    fast = lagcons.simulate(fleet, ctrl, topo, PAPER_Q0, **kw)
    ref = simulate_reference(fleet, ctrl, topo, PAPER_Q0, **kw)
    np.testing.assert_allclose(fast.t, ref["t"], atol=1e-12)
    for name in ("q", "v", "z", "tau"):
        np.testing.assert_allclose(getattr(fast, name), ref[name], rtol=0, atol=1e-9)
    for i in range(6):
        np.testing.assert_allclose(fast.theta_hat_of(i), ref["theta_hat"][i], atol=1e-9)


def test_trajectory_save_load_roundtrip(fleet, paper_topology, tmp_path):
    """save/load restores every array and setting; record_every decimates."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(
        fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.5, dt=0.005, record_every=10
    )
    assert traj.t.shape == (11,) and traj.q.shape == (11, 6, 2)
    path = traj.save(tmp_path / "run.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]
    back = lagcons.Trajectory.load(path)
    for name in ("t", "q", "v", "z", "s", "tau", "graph_index", "s_energy"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    np.testing.assert_array_equal(back.theta_hat, traj.theta_hat)
    np.testing.assert_allclose(back.lyapunov(), traj.lyapunov())
    assert back.settings["dt"] == 0.005
    assert back.settings["topology"] == traj.settings["topology"]


def test_graph_index_follows_topology(fleet, paper_topology):
    """The recorded graph index is the topology's graph at each recorded time."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=1.0, dt=0.005)
    # the graph on [t_k, t_k + dt): sampled just after t_k (k * dt may fall a rounding short of
    # a switch instant that is meant to be on the grid)
    expected = [paper_topology.index_at(t + 1e-9) for t in traj.t]
    np.testing.assert_array_equal(traj.graph_index, expected)


def test_step_split_at_switch_inside_a_step(fleet):
    """A switch instant inside a step is honoured: same result as a grid aligned on it."""
    g = lagcons.paper_graphs()
    topo = lagcons.SwitchingTopology(list(g), [0.0123], [0, 1])
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(fleet, ctrl, topo, PAPER_Q0, t_final=0.05, dt=0.005)
    ref = simulate_reference(fleet, ctrl, topo, PAPER_Q0, t_final=0.05, dt=0.005)
    np.testing.assert_allclose(traj.q, ref["q"], atol=1e-12)


def test_external_torque_is_followed_and_gamma_average_is_conserved(fleet):
    """A push on one arm moves the others; on a fixed graph sum_i gamma_i (z_i + alpha q_i) is
    conserved (gamma^T L = 0), so the fleet settles where that invariant says, push or not."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    graph = lagcons.union(lagcons.paper_graphs())
    gamma = graph.left_eigenvector()

    def push(t, i, q, v):
        return np.array([40.0, 0.0]) if (i == 0 and 0.5 <= t < 1.5) else np.zeros(2)

    kw = dict(t_final=20.0, dt=0.005, record_every=10)
    traj = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, external_torque=push, **kw)
    still = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, **kw)
    invariant = np.einsum("i,tim->tm", gamma, traj.z + 3.0 * traj.q)
    np.testing.assert_allclose(invariant, np.broadcast_to(invariant[0], invariant.shape), atol=1e-9)
    # during the push robot 0 is displaced and the others move with it (the adaptive law then
    # compensates the push within a fraction of a second)
    window = (traj.t >= 0.5) & (traj.t <= 1.5)
    shift = traj.q[window, :, 0] - still.q[window, :, 0]
    assert shift[:, 0].max() > 0.02
    assert np.all(shift[:, 1:].max(axis=0) > 1e-3)
    assert traj.consensus_error()[-1] < 1e-3
    np.testing.assert_allclose(traj.consensus_value(), gamma @ PAPER_Q0, atol=1e-3)


def test_divergence_raises_with_time_and_robot(fleet, paper_topology):
    """A run that blows up raises SimulationDiverged naming the time and robot, no NaNs."""
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=3000.0, Gamma=6.0)
    with pytest.raises(lagcons.SimulationDiverged) as info:
        lagcons.simulate(
            fleet, ctrl, paper_topology, PAPER_Q0, t_final=2.0, dt=0.01, step_check="off"
        )
    assert info.value.time > 0 and info.value.robot in range(6)
    assert "robot" in str(info.value)


def test_step_above_limit_is_refused(fleet, paper_topology):
    """dt above the RK4 stability estimate: StepSizeError suggesting a step."""
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=3000.0, Gamma=6.0)
    with pytest.raises(lagcons.StepSizeError, match="Choose dt <="):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=1.0, dt=0.01)
    with pytest.warns(RuntimeWarning, match="stability limit"):
        with pytest.raises(lagcons.SimulationDiverged):
            lagcons.simulate(
                fleet, ctrl, paper_topology, PAPER_Q0, t_final=1.0, dt=0.01, step_check="warn"
            )


def test_bad_inputs(fleet, paper_topology):
    """Mismatched dofs, wrong q0 shape, bad delays and gains give clear errors."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    ur5 = lagcons.Robot.from_example_robot_data("ur5")
    with pytest.raises(lagcons.DofMismatchError, match=r"\(6\)"):
        lagcons.simulate([*fleet[:5], ur5], ctrl, paper_topology, PAPER_Q0, t_final=1, dt=0.005)
    with pytest.raises(lagcons.ShapeError, match=r"\(6, 2\)"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0[:5], t_final=1, dt=0.005)
    with pytest.raises(lagcons.DelayError):
        lagcons.simulate(
            fleet, ctrl, paper_topology, PAPER_Q0, t_final=1, dt=0.005, delays=np.zeros((5, 5))
        )
    with pytest.raises(lagcons.DelayError, match="shorter than dt"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=1, dt=0.005, delays=0.001)
    with pytest.raises(lagcons.InvalidArgumentError, match="dt"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=1, dt=-0.005)
    with pytest.raises(lagcons.TopologyError, match="7 vertices"):
        lagcons.simulate(fleet, ctrl, ring(7), PAPER_Q0, t_final=1, dt=0.005)
    bad_q0 = PAPER_Q0.copy()
    bad_q0[2, 1] = np.nan
    with pytest.raises(lagcons.InvalidArgumentError, match=r"q0\[2, 1\]"):
        lagcons.simulate(fleet, ctrl, paper_topology, bad_q0, t_final=1, dt=0.005)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=0.0, K=30.0, Gamma=6.0), "alpha"),
        (dict(alpha=3.0, K=-1.0, Gamma=6.0), "K must be positive"),
        (dict(alpha=3.0, K=np.array([[1.0, 2.0], [0.0, 1.0]]), Gamma=6.0), "symmetric"),
        (dict(alpha=3.0, K=np.array([[1.0, 2.0], [2.0, 1.0]]), Gamma=6.0), "positive definite"),
        (dict(alpha=3.0, K=np.array([1.0, 2.0]), Gamma=6.0), "ambiguous"),
    ],
)
def test_controller_gain_validation(kwargs, match):
    """Gains that are not positive / symmetric positive definite are refused."""
    with pytest.raises(lagcons.ControllerError, match=match):
        lagcons.DynamicFeedbackConsensus(**kwargs)


def test_controller_gain_size_checked_against_fleet(fleet, paper_topology):
    """A K of the wrong size for the robots' dof names the expected size."""
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=np.eye(3), Gamma=6.0)
    with pytest.raises(lagcons.ControllerError, match=r"dof m is 2"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=1, dt=0.005)
