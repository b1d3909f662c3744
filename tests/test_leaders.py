"""Leaders (issue 21): prescribed motions, the leader vertex of the network, its checks, and
what the shipped joint-space laws do with a leader (at rest, constant velocity, a sine)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from lagcons.motions import (
    Circle,
    ConstantVelocity,
    FunctionMotion,
    Hold,
    Sine,
    SmoothStep,
    Spline,
    motion_from_dict,
)
from law_scenarios import assert_runs_equal

needs_kernel = pytest.mark.skipif(not kernel.available(), reason=kernel.missing() or "built")

MOTIONS = [
    Hold([0.3, -0.2]),
    ConstantVelocity([0.3, -0.2], [0.1, 0.05]),
    Sine([0.0, 1.0], [0.5, 0.2], 2.0, phase=[0.0, 1.0]),
    SmoothStep([0.0, 0.0], [1.0, -2.0], t0=0.5, duration=2.0),
    Circle([0.1, 0.0, 1.0], 0.2, 3.0, normal=[0.0, 1.0, 1.0], phase=0.4),
    Spline([0.0, 1.0, 2.5, 4.0], [[0.0, 0.0], [1.0, 2.0], [0.5, -1.0], [0.0, 0.0]]),
]


@pytest.mark.parametrize("motion", MOTIONS, ids=lambda m: m.kind)
def test_a_motion_returns_its_own_derivatives(motion):
    """x' and x'' of every shipped motion are the central differences of x and x' (to
    1e-8), and the declared acceleration bound is the largest |x''| on a fine grid."""
    h = 1e-5
    for t in (0.05, 0.31, 1.1, 2.7, 3.7, 5.0):
        x, v, a = motion.at(t)
        xp, vp, _ = motion.at(t + h)
        xm, vm, _ = motion.at(t - h)
        np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=2e-8)
    grid = np.linspace(0.0, 8.0, 40001)
    peak = np.abs([motion.at(t)[2] for t in grid]).max(axis=0)
    bound = motion.acceleration_bound()
    assert np.all(bound >= peak - 1e-12) and np.allclose(bound, peak, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(motion.sample(grid[::4000]), [motion.at(t)[0] for t in grid[::4000]])
    assert motion_from_dict(motion.to_dict()).to_dict() == motion.to_dict()


def test_the_spline_passes_through_its_samples_and_rests_at_both_ends():
    """Spline: x(t_k) equals the samples, and x' = x'' = 0 at (and outside) both ends."""
    times, xs = [0.0, 1.0, 2.5, 4.0], np.array([[0.0, 1.0], [1.0, 2.0], [0.5, -1.0], [2.0, 0.0]])
    s = Spline(times, xs)
    np.testing.assert_allclose([s.at(t)[0] for t in times], xs, atol=1e-12)
    for t in (-1.0, 0.0, 4.0, 9.0):
        _, v, a = s.at(t)
        assert np.abs(v).max() < 1e-12 and np.abs(a).max() < 1e-12


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (
            lambda: SmoothStep([0.0], [1.0], duration=0.0),
            "duration = 0.0 is not a finite number > 0",
        ),
        (
            lambda: Sine([0.0, 1.0], [1.0, 2.0, 3.0], 1.0),
            "center has 2 coordinates, amplitude has 3",
        ),
        (lambda: Spline([0.0, 1.0, 1.0], [0.0, 1.0, 2.0]), r"times\[1\] = 1 s, times\[2\] = 1 s"),
        (lambda: Spline([0.0, 1.0], [[0.0], [1.0], [2.0]]), r"positions has shape \(3, 1\)"),
        (lambda: Circle([0.0, 0.0, 0.0], 0.1, 1.0, normal=[0, 0, 0]), "normal = \\(0, 0, 0\\)"),
        (lambda: lagcons.Leader([0.0, 1.0]), "motion is a list, not a lagcons.motions.Motion"),
    ],
)
def test_a_bad_motion_is_one_line_naming_the_value(make, message):
    """Bad motion arguments raise InvalidArgumentError with one line naming the value."""
    with pytest.raises(lagcons.InvalidArgumentError, match=message) as info:
        make()
    assert "\n" not in str(info.value)


# -- the network ------------------------------------------------------------------------


def chain(n):
    """Robot 0 hears the leader (vertex n); robot i hears robot i - 1."""
    return lagcons.Digraph.from_edges(n + 1, [(0, n)] + [(i, i - 1) for i in range(1, n)])


def test_with_leader_appends_the_leader_vertex_to_every_graph(paper_topology):
    """with_leader keeps the topology's kind and schedule, adds vertex n, and the edges
    (i, n) of its receivers in the graphs chosen."""
    topo = lagcons.with_leader(paper_topology, receivers=[2], graphs=[1])
    assert topo.n == 7 and type(topo) is type(paper_topology)
    assert [topo.index_at(t) for t in (0.0, 0.3, 1.7)] == [
        paper_topology.index_at(t) for t in (0.0, 0.3, 1.7)
    ]
    assert [g.adjacency[2, 6] for g in topo.graphs] == [0.0, 1.0, 0.0]
    np.testing.assert_array_equal(
        topo.graphs[0].adjacency[:6, :6], paper_topology.graphs[0].adjacency
    )


def test_joint_connectivity_with_a_leader_asks_for_a_tree_rooted_at_it(paper_topology):
    """check_joint_connectivity(leaders=1): holds when the leader reaches every robot
    through the union; fails, naming the deaf group, when a robot's group never hears it."""
    ok = lagcons.check_joint_connectivity(lagcons.with_leader(paper_topology, [0]), 5.0, leaders=1)
    assert ok.ok and "rooted at the leader" in str(ok)
    # robots 0 and 1 listen only to each other: the leader (heard by 2) never reaches them
    g = lagcons.Digraph.from_edges(4, [(0, 1), (1, 0), (2, 3)])
    bad = lagcons.check_joint_connectivity(lagcons.FixedTopology(g), 5.0, leaders=1)
    assert not bad.ok and bad.failing_groups == ((0, 1),) and "never hear the leader" in str(bad)
    # without leaders the same graph has no spanning tree either; with one it is {3}'s
    assert lagcons.check_joint_connectivity(lagcons.FixedTopology(chain(3)), 1.0, leaders=1).ok


@pytest.fixture(scope="module")
def arms():
    """Three of the paper's horizontal arms (no gravity in their plane)."""
    return lagcons.load_paper_fleet(plane="horizontal")[:3]


KW = dict(dt=0.005, progress=False)
Q0 = np.array([[0.5, -0.5], [-0.5, 0.5], [0.0, 1.0]])


@pytest.mark.parametrize(
    ("topology", "message"),
    [
        (
            lagcons.Digraph.from_edges(3, [(1, 0), (2, 1)]),
            "the topology has 3 vertices but the fleet has 3 robots and 1 leader: it needs 4",
        ),
        (
            lagcons.Digraph.from_edges(4, [(0, 3), (1, 0), (2, 1), (3, 0)]),
            r"graph 0 has the edge \(3, 0\): leader vertex 3 would listen",
        ),
        (
            lagcons.Digraph.from_edges(4, [(0, 3), (1, 2), (2, 1)]),
            "robots 1, 2 never hear the leader",
        ),
    ],
)
def test_a_network_that_cannot_carry_the_leader_is_refused(arms, topology, message):
    """simulate refuses, in one line naming the value: a topology without the leader's
    vertex, a leader that listens, robots that never hear the leader."""
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    leader = lagcons.Leader(Hold([0.0, 0.0]))
    with pytest.raises(lagcons.TopologyError, match=message) as info:
        lagcons.simulate(arms, ctrl, topology, Q0, t_final=0.01, leader=leader, **KW)
    assert "\n" not in str(info.value)


def test_a_leader_the_law_cannot_read_is_refused(arms):
    """A leader of the wrong size, or not smooth enough for the law, is refused in one
    line naming the leader, the law and both values."""
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    run = dict(t_final=0.01, **KW)
    with pytest.raises(
        lagcons.ControllerError, match="moves 3 coordinates but DynamicFeedbackConsensus reads 2"
    ):
        lagcons.simulate(arms, ctrl, chain(3), Q0, leader=lagcons.Leader(Hold([0, 0, 0])), **run)
    rough = FunctionMotion(
        lambda t: ([abs(t - 1), 0.0], [np.sign(t - 1), 0], [0, 0]),
        2,
        continuous_derivatives=0,
        name="kink",
    )
    with pytest.raises(
        lagcons.ControllerError,
        match="has 0 continuous derivatives; DynamicFeedbackConsensus needs 2",
    ):
        lagcons.simulate(arms, ctrl, chain(3), Q0, leader=lagcons.Leader(rough), **run)


# -- what the paper's law does with a leader --------------------------------------------


def exact(arms, alpha=3.0):
    """The paper's law with the true parameters and Gamma = 0: s = v - z stays 0, so the
    network is exactly the linear xi' = -H (xi - 1 xi_0) - 1 xi_0' (proof of Theorem 1)."""
    theta = [np.array(r.parameters) for r in arms]
    return lagcons.DynamicFeedbackConsensus(alpha, 30.0, 0.0, theta_hat0=theta)


def H_chain(n):
    """H = L_f + B of the chain: the followers' Laplacian plus the leader's weights."""
    return np.eye(n) - np.eye(n, k=-1)


def test_the_paper_law_takes_a_leader_at_rest_to_its_position(arms):
    """A leader at rest reduces the problem to consensus on its position: the adaptive
    law (Gamma 6, estimates from 0) brings every robot to q_0, not to the leaderless
    consensus value."""
    q_lead = np.array([0.4, -0.3])
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    traj = lagcons.simulate(
        arms,
        ctrl,
        chain(3),
        Q0,
        t_final=20.0,
        leader=lagcons.Leader(Hold(q_lead)),
        record_every=20,
        **KW,
    )
    assert np.abs(traj.q[-1] - q_lead).max() < 1e-4
    np.testing.assert_allclose(traj.outputs["leader"][-1], np.tile(q_lead, (3, 1)))
    free = lagcons.simulate(
        arms,
        ctrl,
        lagcons.Digraph(chain(3).adjacency[:3, :3]),
        Q0,
        t_final=20.0,
        record_every=20,
        **KW,
    )
    assert np.abs(free.q[-1] - q_lead).max() > 0.1  # without the leader: robot 0's start


def test_the_paper_law_lags_a_leader_at_constant_velocity_by_H_inverse(arms):
    """At constant velocity v_0 the paper's law settles at q_i - q_0 = -(H^-1 1)_i v_0: in
    the chain robot i lags (i + 1) v_0 x 1 s, exactly (the linear network of the proof)."""
    v0 = np.array([0.1, -0.05])
    leader = lagcons.Leader(ConstantVelocity([0.2, 0.1], v0))
    traj = lagcons.simulate(
        arms, exact(arms), chain(3), Q0, t_final=30.0, leader=leader, record_every=50, **KW
    )
    lag = -np.linalg.solve(H_chain(3), np.ones(3))[:, None] * v0
    np.testing.assert_allclose(traj.q[-1] - traj.outputs["leader"][-1], lag, atol=2e-8)
    assert np.abs(traj.s).max() < 1e-12  # s stayed 0: the linear network holds exactly


def test_the_paper_law_follows_a_sine_with_the_linear_network_gain(arms):
    """A sine leader of frequency w is followed with the error amplitude of the linear
    network, |w [(j w I + H)^-1 1]_i| A per joint (measured over the last period)."""
    A, period = np.array([0.3, 0.2]), 4.0
    w = 2 * math.pi / period
    leader = lagcons.Leader(Sine([0.1, -0.1], A, period))
    traj = lagcons.simulate(
        arms, exact(arms), chain(3), Q0, t_final=36.0, leader=leader, record_every=2, **KW
    )
    last = traj.t >= traj.t[-1] - period
    err = traj.q[last] - traj.outputs["leader"][last]
    amplitude = 0.5 * (err.max(axis=0) - err.min(axis=0))
    gain = np.abs(w * np.linalg.solve(1j * w * np.eye(3) + H_chain(3), np.ones(3)))
    np.testing.assert_allclose(amplitude, gain[:, None] * A, rtol=2e-4)


# -- every path, and the backend table ---------------------------------------------------

LAWS = {
    "dynamic": lambda robots: lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0),
    "static": lambda robots: lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0),
    "pd-gravity": lambda robots: lagcons.PDConsensus(90.0, 30.0, gravity_model=robots),
}


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("delays", [None, "matrix"])
def test_every_law_with_a_leader_agrees_on_its_paths(fleet, paper_topology, law, delays):
    """With a sine leader on the paper's switching graphs (and delays of several sizes,
    the leader's edges delayed too), the fleet form and the per-robot definition record
    the same run to 1e-12 relative; auto runs it on numpy."""
    topo = lagcons.with_leader(paper_topology, receivers=[0, 4], graphs=[0, 2])
    d = None
    if delays:
        d = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(7, 7))
    leader = lagcons.Leader(Sine([0.2, -0.1], [0.3, 0.2], 1.5))
    kw = dict(
        t_final=0.4, dt=0.001 if law == "static" else 0.005, delays=d, leader=leader, progress=False
    )
    ctrl = LAWS[law](fleet)
    fast = lagcons.simulate(fleet, ctrl, topo, lagcons.paper_initial_positions(), **kw)
    ref = lagcons.simulate(
        fleet, ctrl, topo, lagcons.paper_initial_positions(), backend="per_robot", **kw
    )
    assert fast.settings["backend"] == "numpy" and fast.n_leaders == 1
    assert_runs_equal(fast, ref)
    assert fast.settings["leaders"][0]["motion"]["kind"] == "sine"


@needs_kernel
def test_the_compiled_kernel_refuses_a_leader_in_one_line(fleet, paper_topology):
    """backend='compiled' with a leader is one line saying the kernel has no leader
    vertices yet."""
    topo = lagcons.with_leader(paper_topology, receivers=[0])
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    with pytest.raises(
        lagcons.InvalidArgumentError, match="the compiled kernel has no leader vertices yet"
    ) as info:
        lagcons.simulate(
            fleet,
            ctrl,
            topo,
            lagcons.paper_initial_positions(),
            t_final=0.01,
            leader=lagcons.Leader(Hold([0, 0])),
            backend="compiled",
            **KW,
        )
    assert "\n" not in str(info.value)


class FleetPD(lagcons.FleetController):
    """y = q, exact gravity, no leader hooks: the defaults say what a leader sends."""

    def signal_size(self, fleet):
        return fleet.m

    def signal(self, fleet, t, q, v, x):
        return q

    def control(self, fleet, t, q, v, x, e):
        return fleet.gravity(q) - 30.0 * v - 90.0 * e, {}

    def stiffness(self, fleet):
        return np.full(fleet.n, 30.0)


def test_a_user_law_sends_what_a_robot_moving_as_the_leader_sends(fleet, paper_topology):
    """A user's law without leader hooks: the leader sends what a robot at the leader's
    motion would (its signal, and the signal's rate for the delay history), so it runs
    like PD with its explicit hooks to 1e-12."""
    topo = lagcons.with_leader(paper_topology, receivers=[1])
    kw = dict(
        t_final=0.3,
        dt=0.005,
        delays=0.05,
        progress=False,
        leader=lagcons.Leader(Sine([0.2, -0.1], [0.3, 0.2], 1.5)),
    )
    user = lagcons.simulate(fleet, FleetPD(), topo, lagcons.paper_initial_positions(), **kw)
    pd = lagcons.PDConsensus(90.0, 30.0, gravity_model=fleet)
    ref = lagcons.simulate(
        fleet, pd, topo, lagcons.paper_initial_positions(), backend="numpy", **kw
    )
    assert_runs_equal(user, ref, rtol=1e-9)


def test_a_leader_on_time_varying_delays_and_sampled_control_agrees_on_its_paths(
    fleet, paper_topology
):
    """A leader behind sinusoidal delays (its edges' too), and under a sampled-data
    controller: the fleet form equals the per-robot definition to 1e-12; a leader with
    sampled communication is refused in one line."""
    topo = lagcons.with_leader(paper_topology, receivers=[0, 4])
    leader = lagcons.Leader(Sine([0.2, -0.1], [0.3, 0.2], 1.5))
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    q0 = lagcons.paper_initial_positions()
    for extra in (
        {"delays": lagcons.SinusoidalDelay(0.04, 0.02, 0.3)},
        {"control_period": 0.005, "delays": 0.02},
    ):
        kw = dict(t_final=0.3, dt=0.005, leader=leader, progress=False, **extra)
        fast = lagcons.simulate(fleet, ctrl, topo, q0, **kw)
        ref = lagcons.simulate(fleet, ctrl, topo, q0, backend="per_robot", **kw)
        assert_runs_equal(fast, ref)
    sampled = lagcons.Communication(lagcons.Transmission(0.01))
    with pytest.raises(lagcons.LagconsError, match="sampled communication") as info:
        lagcons.simulate(
            fleet,
            ctrl,
            topo,
            q0,
            t_final=0.02,
            dt=0.005,
            leader=leader,
            communication=sampled,
            progress=False,
        )
    assert "\n" not in str(info.value)
