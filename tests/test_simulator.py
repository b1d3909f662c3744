"""The controller and the RK4 network simulator (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from lagcons.loops.coupling import Coupling
from lagcons.loops.history import SignalHistory
from lagcons.testing import closed_loop
from lagcons.testing.reference import simulate_reference

PAPER_Q0 = lagcons.paper_initial_positions()
PAPER_GAINS = dict(alpha=3.0, K=30.0, Gamma=6.0)
#: the comparisons with the reference run on both kernels of the paper's controller
BACKENDS = [
    "numpy",
    pytest.param(
        "compiled",
        marks=pytest.mark.skipif(not kernel.available(), reason=kernel.missing() or "built"),
    ),
]


def reference(robots, ctrl, topology, q0, theta_hat0=None, **kw):
    """The per-robot reference with the paper's law; z (N, n, m) and theta_hat stacked out."""
    per_robot = lagcons.DynamicFeedbackConsensus(ctrl.alpha, ctrl.K, ctrl.Gamma, theta_hat0)
    run = simulate_reference(robots, per_robot, topology, q0, **kw)
    return {**run, "z": np.stack(run["state"]["z"], axis=1), "theta_hat": run["state"]["theta_hat"]}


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
    # dt = 4 ms is still pre-asymptotic for the vertical fleet (ratio ~11): start at 2 ms
    fine = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, dt=0.000125, **kw)
    errs = []
    for dt in (0.002, 0.001, 0.0005):
        run = lagcons.simulate(fleet, ctrl, graph, PAPER_Q0, dt=dt, **kw)
        errs.append(max(np.abs(run.q[-1] - fine.q[-1]).max(), np.abs(run.v[-1] - fine.v[-1]).max()))
    return np.array(errs)


@pytest.mark.parametrize("delays", [None, 0.2], ids=["no-delay", "delay-0.2s"])
def test_fourth_order(fleet, delays):
    """Halving dt divides the error by about 16, with and without delays."""
    errs = _order_errors(fleet, delays)
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios > 12) and np.all(ratios < 21), (errs, ratios)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("delays", [None, 0.1, "matrix"], ids=["none", "uniform", "matrix"])
def test_batched_agrees_with_reference(fleet, delays, backend):
    """The batched simulator agrees with the per-robot reference to 1e-9."""
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.03, seed=4)
    if delays == "matrix":
        delays = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(6, 6))
    ctrl = lagcons.DynamicFeedbackConsensus(
        alpha=3.0, K=[30.0, 25.0, np.diag([30.0, 20.0]), 30.0, 30.0, 28.0], Gamma=6.0
    )
    kw = dict(t_final=0.4, dt=0.007, delays=delays)
    fast = lagcons.simulate(fleet, ctrl, topo, PAPER_Q0, backend=backend, **kw)
    assert fast.settings["backend"] == backend
    ref = reference(fleet, ctrl, topo, PAPER_Q0, **kw)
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


@pytest.mark.parametrize("backend", BACKENDS)
def test_step_split_at_switch_inside_a_step(fleet, backend):
    """A switch instant inside a step is honoured: same result as a grid aligned on it."""
    g = lagcons.paper_graphs()
    topo = lagcons.SwitchingTopology(list(g), [0.0123], [0, 1])
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(fleet, ctrl, topo, PAPER_Q0, t_final=0.05, dt=0.005, backend=backend)
    ref = reference(fleet, ctrl, topo, PAPER_Q0, t_final=0.05, dt=0.005)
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


def _modified_arm(k, name, damping=0.0, friction=0.0, continuous=False, **kw):
    """Paper arm k from its URDF text with joint dynamics or continuous joints added."""
    xml = lagcons.paper_arm_paths()[k].read_text()
    if damping or friction:
        xml = xml.replace(
            "  </joint>", f'    <dynamics damping="{damping}" friction="{friction}" />\n  </joint>'
        )
    if continuous:
        xml = xml.replace('type="revolute"', 'type="continuous"')
    return lagcons.Robot.from_urdf(xml, name=name, load_geometry=False, **kw)


@pytest.fixture(scope="module")
def mixed_fleet(fleet):
    """Six 2-DOF arms that differ in URDF, parameter count, joint terms and coordinates."""
    return [
        fleet[0],
        _modified_arm(1, "damped", damping=0.3, friction=0.2),
        lagcons.Robot.from_urdf(lagcons.paper_arm_paths()[2], parameterization="full"),
        _modified_arm(3, "continuous", continuous=True),
        _modified_arm(4, "armature", armature=0.05),
        fleet[5],
    ]


def _mixed_gains(fleet):
    rng = np.random.default_rng(5)
    p = [r.n_parameters for r in fleet]
    a = rng.standard_normal((p[2], p[2]))
    gamma_full = a @ a.T / p[2] + np.eye(p[2])
    return lagcons.DynamicFeedbackConsensus(
        alpha=3.0,
        K=[30.0, np.array([[30.0, 5.0], [5.0, 20.0]]), 25.0, np.diag([30.0, 20.0]), 30.0, 28.0],
        Gamma=[6.0, np.diag(np.linspace(2, 6, p[1])), gamma_full, 4.0, 6.0, 6.0],
    )


def test_mixed_fleet_is_heterogeneous(mixed_fleet):
    """The mixed fleet has distinct parameter counts, joint terms and a continuous-joint arm."""
    assert len({r.n_parameters for r in mixed_fleet}) >= 3
    assert mixed_fleet[1]._has_friction and mixed_fleet[3]._has_continuous
    assert np.any(mixed_fleet[4].armature > 0)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("delays", [None, "matrix", "per-edge"])
def test_heterogeneous_fleet_agrees_with_reference(mixed_fleet, delays, backend, monkeypatch):
    """Different URDFs, parameter counts, matrix gains and delays: fast path = reference."""
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.03, seed=2)
    if delays == "per-edge":
        # every edge its own delay, interpolated edge by edge
        monkeypatch.setattr(Coupling, "MAX_DELAY_GROUPS", 0)
        delays = np.random.default_rng(1).uniform(0.01, 0.06, size=(6, 6))
    elif delays == "matrix":
        delays = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(6, 6))
    ctrl = _mixed_gains(mixed_fleet)
    theta0 = [np.array(r.nominal_parameters) * 0.5 for r in mixed_fleet]
    v0 = np.random.default_rng(3).uniform(-0.5, 0.5, (6, 2))
    kw = dict(t_final=0.25, dt=0.004, delays=delays, theta_hat0=theta0, v0=v0)
    fast = lagcons.simulate(mixed_fleet, ctrl, topo, PAPER_Q0, backend=backend, **kw)
    ref = reference(mixed_fleet, ctrl, topo, PAPER_Q0, **kw)
    for name in ("q", "v", "z", "tau"):
        np.testing.assert_allclose(getattr(fast, name), ref[name], rtol=0, atol=1e-9)
    for i in range(6):
        np.testing.assert_allclose(fast.theta_hat_of(i), ref["theta_hat"][i], atol=1e-9)
    assert np.abs(fast.q[-1] - fast.q[0]).max() > 1e-3  # the robots did move


def test_derivative_with_external_torque_matches_per_robot_formula(mixed_fleet):
    """x' of a mixed fleet with an external torque equals the paper's equations robot by robot."""
    ctrl = _mixed_gains(mixed_fleet)
    gains = ctrl.bind(mixed_fleet)
    graph = lagcons.paper_graphs()[1]

    def push(t, i, q, v):
        return np.array([np.sin(t + i), 0.5 * q[1] - v[0]])

    loop = closed_loop(mixed_fleet, ctrl, [graph], external_torque=push)
    lay = loop.layout
    rng = np.random.default_rng(8)
    x = rng.standard_normal(lay.size)
    dx = loop.derivative(0.7, x, 0)
    q, v, z, theta = lay.q(x), lay.v(x), lay.part(x, "z"), lay.part(x, "theta_hat")
    dq, dv, dz, dtheta = lay.q(dx), lay.v(dx), lay.part(dx, "z"), lay.part(dx, "theta_hat")
    off = lay.offsets["theta_hat"]
    W = np.asarray(graph.adjacency)
    xi = v + 3.0 * q
    for i, r in enumerate(mixed_fleet):
        th = theta[off[i] : off[i + 1]]
        zdot = -3.0 * v[i] - sum(W[i, j] * (xi[i] - xi[j]) for j in range(6))
        s = v[i] - z[i]
        Y = r.regressor(q[i], v[i], z[i], zdot)
        tau = -gains.K[i] @ s + Y @ th
        np.testing.assert_allclose(dz[i], zdot, atol=1e-12)
        np.testing.assert_allclose(loop.tau[i], tau, atol=1e-10)
        np.testing.assert_allclose(
            dtheta[off[i] : off[i + 1]], -gains.Gamma[i] @ (Y.T @ s), atol=1e-10
        )
        expected = r.forward_dynamics(q[i], v[i], tau + push(0.7, i, q[i], v[i]))
        np.testing.assert_allclose(dv[i], expected, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(dq, v)


def test_recorded_energy_is_half_s_M_s(mixed_fleet):
    """The recorded s_energy is 0.5 s^T M(q) s per robot (batched crba, continuous joints too)."""
    ctrl = _mixed_gains(mixed_fleet)
    traj = lagcons.simulate(mixed_fleet, ctrl, ring(6), PAPER_Q0, t_final=0.04, dt=0.004)
    for k in (0, -1):
        for i, r in enumerate(mixed_fleet):
            s = traj.s[k, i]
            expected = 0.5 * s @ r.mass_matrix(traj.q[k, i]) @ s
            np.testing.assert_allclose(traj.s_energy[k, i], expected, rtol=1e-12, atol=1e-15)


def test_step_limit_includes_damping_and_coulomb_slope(fleet):
    """The RK4 limit uses lambda_max(K + D + F_c / v_f): joint damping shortens it."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    damped = _modified_arm(0, "damped", damping=4.0, friction=0.1)
    gains = ctrl.bind([2, 2], [fleet[0].n_parameters, damped.n_parameters])
    plain_limit, damped_limit = lagcons.stability_step_limit([fleet[0], damped], gains)
    lam_m = damped.mass_matrix_min_eigenvalue()
    slope = 4.0 + 0.1 / damped.friction_velocity  # 14 N m s/rad on each joint
    assert damped_limit == pytest.approx(2.785 * lam_m / (30.0 + slope), rel=1e-12)
    assert plain_limit == pytest.approx(2.785 * fleet[0].mass_matrix_min_eigenvalue() / 30.0)
    assert damped_limit < 0.75 * plain_limit


def test_history_memory_is_bounded_by_the_delay():
    """A 10x longer delayed run holds the same history buffer: memory is bounded by the delay."""
    sizes = []
    for t_final in (1.0, 10.0):
        hist = SignalHistory(6, 2, max_delay=0.1)
        hist.start(np.zeros((6, 2)))
        for k in range(int(t_final / 0.005)):
            hist.push(k * 0.005, np.full((6, 2), k), np.zeros((6, 2)), np.zeros((6, 2)))
        sizes.append(hist.nbytes)
        out = np.empty(12)
        hist.interpolate_into(t_final - 0.005 - 0.1, out)  # 20 steps back, still held
        np.testing.assert_allclose(out, k - 20, atol=1e-9)
    assert sizes[1] == sizes[0]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("delays", [None, 0.01])
def test_large_fleet_sparse_coupling_agrees_with_reference(fleet, delays, backend):
    """Above 48 robots the coupling is a sparse product; it agrees with the reference too."""
    n = 50
    robots = [fleet[i % 6] for i in range(n)]
    rng = np.random.default_rng(4)
    edges = {(i, (i + 1) % n) for i in range(n)} | {
        (int(i), int((i + 7) % n)) for i in range(0, n, 3)
    }
    graphs = [lagcons.Digraph.from_edges(n, sorted(edges)), ring(n)]
    topo = lagcons.SwitchingTopology(graphs, [0.02], [0, 1])
    q0 = rng.uniform(-1, 1, (n, 2))
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=0.04, dt=0.005, delays=delays)
    fast = lagcons.simulate(robots, ctrl, topo, q0, backend=backend, **kw)
    assert not Coupling(n, 2, graphs, None)._graphs[0]["dense"]
    ref = reference(robots, ctrl, topo, q0, **kw)
    for name in ("q", "v", "z", "tau"):
        np.testing.assert_allclose(getattr(fast, name), ref[name], rtol=0, atol=1e-9)


@pytest.mark.parametrize("parallel", [True, False], ids=["abaInParallel", "per-robot aba"])
def test_same_model_fleet_agrees_with_reference(fleet, parallel, monkeypatch):
    """One model shared by every robot (one abaInParallel call per stage in the numpy
    physics), with friction and an external torque; and the per-robot aba: both equal the
    per-robot formulas."""
    from lagcons.fleet.numpy_physics import NumpyPhysics

    monkeypatch.setattr(NumpyPhysics, "USE_ABA_IN_PARALLEL", parallel)
    arm = _modified_arm(0, "damped", damping=0.3, friction=0.2)
    robots = lagcons.Fleet([arm] * 6, physics="numpy")
    assert (robots._physics.pool is not None) == parallel
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.03, seed=3)
    kw = dict(t_final=0.2, dt=0.004, delays=0.02)
    fast = lagcons.simulate(robots, ctrl, topo, PAPER_Q0, backend="numpy", **kw)
    ref = reference([arm] * 6, ctrl, topo, PAPER_Q0, **kw)
    for name in ("q", "v", "z", "tau"):
        np.testing.assert_allclose(getattr(fast, name), ref[name], rtol=0, atol=1e-9)

    def push(t, i, q, v):
        return np.array([0.5 * i, -v[1]])

    loop = closed_loop(robots, ctrl, [ring(6)], external_torque=push)
    x = np.random.default_rng(2).standard_normal(loop.layout.size)
    dv = loop.layout.v(loop.derivative(0.1, x, 0))
    q, v = loop.layout.q(x), loop.layout.v(x)
    for i in range(6):
        expected = arm.forward_dynamics(q[i], v[i], loop.tau[i] + push(0.1, i, q[i], v[i]))
        np.testing.assert_allclose(dv[i], expected, rtol=1e-10, atol=1e-10)


# ---------------------------------------------------------------- absurd inputs (issue 10)
def _run(fleet, topology=None, q0=PAPER_Q0, **kwargs):
    """simulate the paper fleet with the paper's gains (1 s at 5 ms unless overridden)."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    if topology is None:
        topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    options = dict(t_final=1.0, dt=0.005, progress=False)
    options.update(kwargs)
    return lagcons.simulate(fleet, ctrl, topology, q0, **options)


@pytest.mark.parametrize(
    ("argument", "value", "match"),
    [
        ("q0", PAPER_Q0 + 0.5j, r"q0 cannot be read as real numbers: it is complex"),
        ("q0", PAPER_Q0 > 0, r"it is boolean \(dtype bool\)"),
        ("q0", PAPER_Q0.astype(str), r"q0\[0, 0\] = '0.5235987755982988' is not a number"),
        ("q0", [[0.0, None]] * 6, r"q0\[0, 1\] = None is not a number \(dtype object\)"),
        ("q0", [[0.0, 1.0]] * 5 + [[0.0]], "not a rectangular array"),
        ("v0", np.zeros((6, 2), complex), r"v0 cannot be read.*complex"),
        ("z0", np.full((6, 2), np.inf), r"z0\[0, 0\] is inf"),
        ("t_final", 1 + 0j, r"t_final = \(1\+0j\) \(complex\) is not a real number"),
        ("dt", True, r"dt = True \(bool\) is not a real number"),
        ("dt", "0.005", r"dt = '0.005' \(str\)"),
        ("record_every", True, "record_every must be a positive integer, got True"),
        ("theta_hat0", 3.0, r"theta_hat0 = 3.0 \(float\) is not understood"),
    ],
)
def test_non_real_arguments_are_refused_naming_them(fleet, argument, value, match):
    """Complex, boolean, string, object and ragged inputs raise InvalidArgumentError, no warning."""
    kwargs = {argument: value}
    with pytest.raises(lagcons.InvalidArgumentError, match=match):
        _run(fleet, **kwargs)


def test_theta_hat0_per_robot_checks(fleet):
    """theta_hat0 entries are checked like q0: count, shape and dtype, naming the robot."""
    p = fleet[0].n_parameters
    with pytest.raises(lagcons.ShapeError, match="5 estimates for 6 robots"):
        _run(fleet, theta_hat0=[np.zeros(p)] * 5)
    with pytest.raises(lagcons.ShapeError, match=rf"theta_hat0\[0\].*robot 0 .*{p} parameters"):
        _run(fleet, theta_hat0=[np.zeros(p + 1)] + [np.zeros(p)] * 5)
    with pytest.raises(lagcons.InvalidArgumentError, match=r"theta_hat0\[2\].*complex"):
        _run(fleet, theta_hat0=[np.zeros(p)] * 2 + [np.zeros(p, complex)] + [np.zeros(p)] * 3)


def test_bad_callback_outputs_are_named(fleet):
    """A complex external torque or a mis-shaped initial history names the callback and time."""
    with pytest.raises(lagcons.InvalidArgumentError, match=r"external_torque\(t=0, i=0.*complex"):
        _run(fleet, t_final=0.01, external_torque=lambda t, i, q, v: np.zeros(2, complex))
    with pytest.raises(lagcons.ShapeError, match=r"initial_history\(t=-1\).*expected \(n, k\)"):
        _run(fleet, t_final=0.01, delays=1.0, initial_history=lambda t: np.zeros(2))


def test_too_many_steps_refused_before_anything(fleet):
    """t_final = 1e9 s at dt = 5 ms (2e11 steps) is refused at once with the numbers."""
    with pytest.raises(lagcons.InvalidArgumentError, match=r"2e\+11 RK4 steps.*MAX_STEPS") as info:
        _run(fleet, t_final=1e9)
    assert "days" in str(info.value) and "t_final <= 5e+07 s" in str(info.value)


def test_record_too_big_is_refused_with_a_record_every_that_fits(fleet, monkeypatch):
    """Above the memory limit the error gives the estimate and a record_every that fits."""
    monkeypatch.setattr(lagcons.sim.budget, "MAX_RECORD_BYTES", 1_000_000)
    with pytest.raises(lagcons.InvalidArgumentError, match="would record about 3.7") as info:
        _run(fleet, t_final=20.0)
    message = str(info.value)
    assert "MB" in message and "limit of 1 MB" in message and "MAX_RECORD_BYTES" in message
    every = int(message.split("record_every = ")[1].split()[0])
    traj = _run(fleet, t_final=20.0, dt=0.005, record_every=every)  # the suggestion fits
    assert _record_nbytes(traj) < 1_000_000
    with pytest.raises(lagcons.InvalidArgumentError, match="of delay history"):
        _run(fleet, t_final=20.0, delays=1.0)


def test_a_delay_longer_than_the_run_needs_no_history_beyond_the_run(fleet):
    """T = 1e5 s over a 0.2 s run: every delayed signal is the initial history (xi(0)), the
    history held is bounded by the run, not the delay (it was refused as 57.6 GB)."""
    late = _run(fleet, t_final=0.2, delays=1e5)
    frozen = _run(fleet, t_final=0.2, delays=0.2)  # also reaches only xi(0) before t_final
    np.testing.assert_allclose(late.q, frozen.q, rtol=0, atol=1e-12)


def _record_nbytes(traj):
    """Bytes of a Trajectory's per-sample arrays: t, q, v, tau, y, x, g and the outputs."""
    arrays = [traj.t, traj.q, traj.v, traj.tau, traj.y, traj.x, traj.graph_index]
    return sum(a.nbytes for a in [*arrays, *traj.outputs.values()])


def test_record_estimate_matches_the_trajectory(fleet):
    """The per-sample estimate is what a Trajectory holds (t, q, v, tau, y, x = (z, theta),
    g, and the outputs s and s_energy)."""
    traj = _run(fleet, t_final=0.1, record_every=3)
    p_total = sum(r.n_parameters for r in fleet)
    samples = lagcons.sim.budget.record_count(20, 3)
    assert samples == traj.t.size
    n_outputs = 6 * 2 + 6  # s (n, m) and s_energy (n,)
    per_sample = lagcons.sim.budget.sample_bytes(6, 2, 2, 6 * 2 + p_total, n_outputs)
    assert _record_nbytes(traj) == samples * per_sample


def test_memory_limit_follows_available_memory(fleet, monkeypatch):
    """With MemAvailable known, the limit is MEMORY_FRACTION of it when that is smaller."""
    monkeypatch.setattr(lagcons.sim.budget, "_available_memory", lambda: 2_000_000)
    with pytest.raises(lagcons.InvalidArgumentError, match=r"50% of the 2 MB of memory available"):
        _run(fleet, t_final=20.0)


def test_switching_faster_than_the_step_is_refused_quickly(fleet):
    """RandomSwitching(period=1e-9) at dt = 5 ms is refused before the run, with the numbers."""
    fast = lagcons.RandomSwitching(lagcons.paper_graphs(), period=1e-9)
    with pytest.raises(lagcons.TopologyError, match="1e-09 s apart") as info:
        _run(fleet, topology=fast, t_final=0.01)
    assert "10,000,000 switches" in str(info.value) and "5e-06 s" in str(info.value)
    schedule = lagcons.SwitchingTopology(lagcons.paper_graphs(), [0.5, 0.5 + 1e-9], [0, 1, 2])
    with pytest.raises(lagcons.TopologyError, match="1e-09 s apart"):
        _run(fleet, topology=schedule)
    many = lagcons.RandomSwitching(lagcons.paper_graphs(), period=1e-5)
    with pytest.raises(lagcons.TopologyError, match="MAX_SWITCHES"):
        _run(fleet, topology=many, t_final=200.0)


def test_per_robot_law_equals_the_batched_stage(mixed_fleet):
    """DynamicFeedbackConsensus's per-robot protocol methods (the paper's equations, tagged
    in control/dynamic_feedback.py) give its fleet form's torques and rates, robot by
    robot, on a mixed fleet with matrix gains and delayed neighbours."""
    ctrl = _mixed_gains(mixed_fleet)
    assert isinstance(ctrl, lagcons.Controller) and ctrl.kind == "dynamic_feedback"
    graph = lagcons.paper_graphs()[2]
    loop = closed_loop(mixed_fleet, ctrl, [graph], delays=0.05)
    lay = loop.layout
    rng = np.random.default_rng(11)
    x = rng.standard_normal(lay.size)
    q, v, z, theta = lay.q(x), lay.v(x), lay.part(x, "z"), lay.part(x, "theta_hat")
    off = lay.offsets["theta_hat"]
    # a history of xi: constant old values, so xi_j(t - T) is known exactly
    xi_old = rng.standard_normal((6, 2))
    loop.history.start(xi_old)
    dx = loop.derivative(0.01, x, 0)  # t - T < 0: the delayed xi_j are xi_old
    dv, dz, dtheta = lay.v(dx), lay.part(dx, "z"), lay.part(dx, "theta_hat")
    W = np.asarray(graph.adjacency)
    for i, r in enumerate(mixed_fleet):
        th = theta[off[i] : off[i + 1]]
        x_i = np.concatenate([z[i], th])
        y_i = ctrl.signal(i, r, q[i], v[i], x_i)
        e_i = sum(W[i, j] * (y_i - xi_old[j]) for j in range(6))
        tau, x_dot = ctrl.control(i, r, 0.01, q[i], v[i], x_i, e_i)
        np.testing.assert_allclose(tau, loop.tau[i], rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(x_dot[:2], dz[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_dot[2:], dtheta[off[i] : off[i + 1]], atol=1e-10)
        np.testing.assert_allclose(r.forward_dynamics(q[i], v[i], tau), dv[i], atol=1e-9)
        assert ctrl.state_size(r) == 2 + r.n_parameters
        assert [name for name, _ in ctrl.state_parts(r)] == ["z", "theta_hat"]
        rate = ctrl.signal_rate(i, r, q[i], v[i], x_i, dv[i], x_dot)
        default = lagcons.Controller.signal_rate(ctrl, i, r, q[i], v[i], x_i, dv[i], x_dot)
        np.testing.assert_allclose(rate, default, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("delays", [None, "matrix", "per-edge"])
def test_batched_kernel_equals_the_per_robot_protocol(mixed_fleet, delays, monkeypatch):
    """The law's fleet form (backend 'numpy') and its per-robot methods (backend
    'per_robot') agree to 1e-9 on the mixed fleet: matrix gains, friction, armature, a
    continuous joint, switching, delays and an external torque."""
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.03, seed=4)
    if delays == "per-edge":
        monkeypatch.setattr(Coupling, "MAX_DELAY_GROUPS", 0)
        delays = np.random.default_rng(1).uniform(0.01, 0.06, size=(6, 6))
    elif delays == "matrix":
        delays = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(6, 6))

    def push(t, i, q, v):
        return np.array([0.3 * np.sin(5 * t + i), -0.2 * v[1]])

    ctrl = _mixed_gains(mixed_fleet)
    v0 = np.random.default_rng(3).uniform(-0.5, 0.5, (6, 2))
    kw = dict(t_final=0.2, dt=0.004, delays=delays, v0=v0, external_torque=push)
    fast = lagcons.simulate(mixed_fleet, ctrl, topo, PAPER_Q0, backend="numpy", **kw)
    slow = lagcons.simulate(mixed_fleet, ctrl, topo, PAPER_Q0, backend="per_robot", **kw)
    assert (fast.settings["path"], slow.settings["path"]) == ("batched", "per_robot")
    for name in ("q", "v", "tau", "y", "x", "s", "s_energy"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-9)
    assert fast.state_layout == slow.state_layout
    np.testing.assert_allclose(fast.lyapunov(), slow.lyapunov(), rtol=1e-9)


def test_gamma_zero_freezes_the_estimates(fleet, paper_topology):
    """Gamma = 0 (an ablation) keeps theta_hat at theta_hat0 for the whole run, on every
    path; such a run has no Lyapunov function and says so."""
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 0.0, theta_hat0="nominal")
    for backend in ("auto", "numpy", "per_robot"):
        traj = lagcons.simulate(
            fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.3, dt=0.005, backend=backend
        )
        for i, r in enumerate(fleet):
            np.testing.assert_array_equal(
                traj.theta_hat_of(i), np.tile(r.nominal_parameters, (61, 1))
            )
        assert not traj.has_lyapunov
    with pytest.raises(lagcons.InvalidArgumentError, match="lyapunov"):
        traj.lyapunov()
    with pytest.raises(lagcons.ControllerError, match="non-negative"):
        lagcons.DynamicFeedbackConsensus(3.0, 30.0, -1.0)
    with pytest.raises(lagcons.ControllerError, match="positive"):
        lagcons.DynamicFeedbackConsensus(3.0, 0.0, 6.0)  # K = 0 stays refused


def test_initial_estimates_from_the_controller_or_the_call(fleet, paper_topology):
    """theta_hat0 given to the controller is used; simulate(theta_hat0=...) overrides it."""
    theta0 = [np.full(r.n_parameters, 0.1 * (i + 1)) for i, r in enumerate(fleet)]
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0, theta_hat0=theta0)
    traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.01, dt=0.005)
    for i in range(6):
        np.testing.assert_array_equal(traj.theta_hat_of(i)[0], theta0[i])
    traj = lagcons.simulate(
        fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.01, dt=0.005, theta_hat0="nominal"
    )
    np.testing.assert_array_equal(traj.theta_hat_of(0)[0], fleet[0].nominal_parameters)
    bad = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0, theta_hat0=theta0[:2])
    with pytest.raises(lagcons.ControllerError, match="theta_hat0"):
        lagcons.simulate(fleet, bad, paper_topology, PAPER_Q0, t_final=0.01, dt=0.005)
