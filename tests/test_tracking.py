"""The distributed tracking law (Mei, Ren and Ma) and joint-space formations (issue 21):
zero steady error at constant velocity, an error of order epsilon for an accelerating
leader, its assumptions refused or warned, offsets that are a shift, and its paths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lagcons
from lagcons.motions import ConstantVelocity, FunctionMotion, Hold, Sine
from law_scenarios import assert_runs_equal


@pytest.fixture(scope="module")
def arms():
    """Three of the paper's horizontal arms (no gravity in their plane)."""
    return lagcons.load_paper_fleet(plane="horizontal")[:3]


Q0 = np.array([[0.5, -0.5], [-0.5, 0.5], [0.0, 1.0]])
#: an undirected path 0 - 1 - 2 among the robots, every robot hearing the leader (vertex 3)
PATH = lagcons.Digraph.from_edges(4, [(0, 3), (1, 3), (2, 3), (0, 1), (1, 0), (1, 2), (2, 1)])


def known_model(arms, **kw):
    """The tracking law with the true parameters and no adaptation (s decays exponentially)."""
    theta = [np.array(r.parameters) for r in arms]
    return lagcons.DistributedTracking(3.0, 30.0, 0.0, theta_hat0=theta, **kw)


def test_a_leader_at_constant_velocity_is_tracked_with_zero_steady_error(arms):
    """At constant velocity the tracking law's error decays to zero (the paper's law, in the
    same network, settles at a lag of -(H^-1 1) v_0, here -v_0 on every robot)."""
    v0 = np.array([0.1, -0.05])
    leader = lagcons.Leader(ConstantVelocity([0.2, 0.1], v0))
    kw = dict(t_final=12.0, dt=0.002, leader=leader, record_every=50, progress=False)
    traj = lagcons.simulate(arms, known_model(arms, beta=1.0, boundary_layer=0.01), PATH, Q0, **kw)
    err = np.abs(traj.q - traj.outputs["leader"]).max(axis=(1, 2))
    assert err[-1] < 1e-8 and err[-1] < 1e-3 * err[np.searchsorted(traj.t, 4.0)]
    np.testing.assert_allclose(traj.state("v_hat")[-1], np.tile(v0, (3, 1)), atol=1e-9)
    theta = [np.array(r.parameters) for r in arms]
    paper = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 0.0, theta_hat0=theta)
    lag = lagcons.simulate(arms, paper, PATH, Q0, **kw)
    H = np.asarray(PATH.laplacian)[:3, :3]
    expected = -np.linalg.solve(H, np.ones(3))[:, None] * v0
    np.testing.assert_allclose(lag.q[-1] - lag.outputs["leader"][-1], expected, atol=2e-5)


@pytest.mark.slow
def test_an_accelerating_leader_is_tracked_to_an_error_of_order_epsilon(arms):
    """With a sine leader the steady error of the boundary-layer law is proportional to
    epsilon: halving epsilon halves it (to 15 %), and it stays below 2 epsilon / beta."""
    leader = lagcons.Leader(Sine([0.1, -0.1], [0.3, 0.2], 4.0))
    errs = []
    for eps in (0.01, 0.005):
        kw = dict(t_final=16.0, dt=0.001, leader=leader, record_every=10, progress=False)
        traj = lagcons.simulate(
            arms, known_model(arms, beta=1.0, boundary_layer=eps), PATH, Q0, **kw
        )
        late = traj.t > 12.0
        errs.append(np.abs(traj.q[late] - traj.outputs["leader"][late]).max())
    assert 1.7 < errs[0] / errs[1] < 2.3
    assert errs[0] < 2 * 0.01 / 1.0


def test_the_tracking_laws_assumptions_are_refused_or_warned(arms):
    """No leader, or beta at or below the leader's acceleration bound: refused in one line
    naming the value; a directed or switching graph, delays, an undeclared bound or the
    bare sign function: an AssumptionWarning saying what the guarantee needs."""
    law = lagcons.DistributedTracking(3.0, 30.0, 6.0, beta=1.0, boundary_layer=0.01)
    run = dict(t_final=0.01, dt=0.002, progress=False)
    with pytest.raises(lagcons.ControllerError, match="tracks a leader: give simulate"):
        lagcons.simulate(arms, law, lagcons.Digraph(PATH.adjacency[:3, :3]), Q0, **run)
    fast = lagcons.Leader(Sine([0.0, 0.0], [0.3, 0.2], 1.0))  # |q0''| up to 0.3 (2 pi)^2
    with pytest.raises(
        lagcons.ControllerError, match=r"beta = 1 rad/s\^2 does not exceed .* 11\.84"
    ) as info:
        lagcons.simulate(arms, law, PATH, Q0, leader=fast, **run)
    assert "\n" not in str(info.value)
    slow = lagcons.Leader(Hold([0.0, 0.0]))
    directed = lagcons.Digraph.from_edges(4, [(0, 3), (1, 0), (2, 1)])
    for topo, extra, why in [
        (directed, {}, "the robots' graph 0 is directed"),
        (lagcons.SwitchingTopology([PATH, directed], [0.005], [0, 1]), {}, "the graph switches"),
        (PATH, {"delays": 0.004}, "messages are delayed"),
    ]:
        with pytest.warns(lagcons.AssumptionWarning, match=why):
            lagcons.simulate(arms, law, topo, Q0, leader=slow, **run, **extra)
    unknown = FunctionMotion(lambda t: ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 2, name="still")
    with pytest.warns(lagcons.AssumptionWarning, match="declares no acceleration bound"):
        lagcons.simulate(arms, law, PATH, Q0, leader=lagcons.Leader(unknown), **run)
    bare = lagcons.DistributedTracking(3.0, 30.0, 6.0, beta=1.0)
    with pytest.warns(lagcons.AssumptionWarning, match="boundary_layer=0"):
        lagcons.simulate(arms, bare, PATH, Q0, leader=slow, **run)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lagcons.simulate(arms, law, PATH, Q0, leader=slow, **run)


def test_the_estimator_enters_the_step_size_check(arms):
    """Inside the boundary layer the estimator's rate (beta / epsilon) rho(H) bounds the
    RK4 step: a thin layer with dt above that limit is refused, naming the limit."""
    law = lagcons.DistributedTracking(3.0, 30.0, 6.0, beta=1.0, boundary_layer=0.0005)
    with pytest.raises(lagcons.StepSizeError, match="above the estimated explicit RK4 stability"):
        lagcons.simulate(
            arms,
            law,
            PATH,
            Q0,
            t_final=0.01,
            dt=0.002,
            progress=False,
            leader=lagcons.Leader(Hold([0.0, 0.0])),
        )


def test_offsets_that_are_a_shift_of_the_base_joint_give_the_shifted_run(arms):
    """Horizontal arms cannot tell their base joint's angle: with offsets b_i = (c_i, 0)
    the formation run from q0 equals the plain run from q0 - b, plus b (1e-12 relative)."""
    b = np.array([[0.4, 0.0], [-0.7, 0.0], [1.1, 0.0]])
    leader = lagcons.Leader(Sine([0.1, -0.1], [0.3, 0.2], 4.0))
    kw = dict(t_final=1.0, dt=0.002, leader=leader, progress=False)
    law = dict(beta=1.0, boundary_layer=0.01)
    formation = lagcons.simulate(
        arms, lagcons.DistributedTracking(3.0, 30.0, 6.0, offsets=b, **law), PATH, Q0, **kw
    )
    plain = lagcons.simulate(
        arms, lagcons.DistributedTracking(3.0, 30.0, 6.0, **law), PATH, Q0 - b, **kw
    )
    scale = np.abs(formation.q).max()
    assert np.abs(formation.q - (plain.q + b)).max() < 1e-12 * scale
    for name in ("v", "tau", "x"):
        np.testing.assert_allclose(
            getattr(formation, name), getattr(plain, name), rtol=0, atol=1e-11
        )
    np.testing.assert_allclose(formation.outputs["offset"][-1], b)


def test_offsets_of_the_wrong_shape_are_one_line():
    """Offsets that do not fit the fleet (rows per robot, columns per joint) are refused
    in one line naming both shapes."""
    arms = lagcons.load_paper_fleet(plane="horizontal")[:3]
    law = lagcons.DistributedTracking(
        3.0, 30.0, 6.0, beta=1.0, boundary_layer=0.01, offsets=np.zeros((2, 2))
    )
    with pytest.raises(
        lagcons.ControllerError, match=r"offsets has shape \(2, 2\); expected \(3, 2\)"
    ) as info:
        lagcons.simulate(
            arms,
            law,
            PATH,
            Q0,
            t_final=0.01,
            dt=0.002,
            progress=False,
            leader=lagcons.Leader(Hold([0.0, 0.0])),
        )
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("delays", [None, 0.01])
def test_the_tracking_law_agrees_on_its_paths(fleet, paper_topology, delays):
    """With moving offsets, switching graphs and delays the fleet form equals the
    per-robot definition to 1e-12 relative; 'compiled' is one line naming the law."""
    topo = lagcons.with_leader(paper_topology, receivers=[0, 3])
    offsets = [Sine([0.1 * i, 0.0], [0.05, 0.02], 2.0 + i) for i in range(6)]
    law = lagcons.DistributedTracking(
        3.0, 30.0, 6.0, beta=2.0, boundary_layer=0.05, offsets=offsets
    )
    kw = dict(
        t_final=0.3,
        dt=0.002,
        delays=delays,
        progress=False,
        leader=lagcons.Leader(Sine([0.2, -0.1], [0.3, 0.2], 4.0)),
    )
    q0 = lagcons.paper_initial_positions()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lagcons.AssumptionWarning)
        fast = lagcons.simulate(fleet, law, topo, q0, **kw)
        ref = lagcons.simulate(fleet, law, topo, q0, backend="per_robot", **kw)
        assert fast.settings["backend"] == "numpy"
        assert_runs_equal(fast, ref)
        with pytest.raises(
            lagcons.InvalidArgumentError, match="no C.. form of DistributedTracking yet"
        ) as info:
            lagcons.simulate(fleet, law, topo, q0, backend="compiled", **kw)
    assert "\n" not in str(info.value)
