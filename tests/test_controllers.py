"""The baseline controllers (static feedback, PD) and user controllers through the protocol
(issue 11), run through the per-robot reference and through lagcons.simulate."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons.testing.reference import simulate_reference

Q0 = lagcons.paper_initial_positions()[:3]
#: robot 1 receives from 0, robot 2 from 1: a directed spanning tree rooted at robot 0
CHAIN = lagcons.Digraph.from_edges(3, [(1, 0), (2, 1)])
#: the same path, both ways
PATH = lagcons.Digraph.from_edges(3, [(0, 1), (1, 0), (1, 2), (2, 1)])


@pytest.fixture(scope="module")
def fleet():
    return lagcons.load_paper_fleet()[:3]


def consensus_error(q: np.ndarray) -> np.ndarray:
    """max_{i, joint} |q_i - mean_j q_j| at each time [rad], q (N, n, m)."""
    return np.abs(q - q.mean(axis=1, keepdims=True)).max(axis=(1, 2))


class UserPD(lagcons.Controller):
    """PD consensus with exact gravity, written against the protocol only."""

    def __init__(self, kp, kd, robots):
        self.kp, self.kd, self.robots = kp, kd, robots

    def signal_size(self, robot):
        return robot.dof

    def state_size(self, robot):
        return 0

    def initial_state(self, i, robot, q0, v0):
        return np.zeros(0)

    def signal(self, i, robot, q, v, x):
        return q.copy()

    def control(self, i, robot, t, q, v, x, e):
        return self.robots[i].gravity_torque(q) - self.kd * v - self.kp * e, np.zeros(0)


# -- behaviour through the reference ------------------------------------------------------
def test_static_feedback_reaches_consensus_on_a_directed_tree(fleet):
    """Slotine-Li static feedback on a fixed directed chain reaches consensus (< 1e-3 rad)."""
    ctrl = lagcons.StaticFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    run = simulate_reference(fleet, ctrl, CHAIN, Q0, t_final=4.0, dt=0.005)
    err = consensus_error(run["q"])
    assert err[0] > 1.0 and err[-1] < 1e-3, err[-1]  # measured 4.4e-5 rad
    np.testing.assert_allclose(run["y"][..., :2], run["q"], atol=0)  # y = (q, v)
    assert run["state"]["theta_hat"][0].shape == (run["t"].size, fleet[0].n_parameters)


def test_pd_with_exact_gravity_reaches_consensus(fleet):
    """PD with the plant's own gravity compensation on an undirected path reaches consensus."""
    ctrl = lagcons.PDConsensus(Kp=50.0, Kd=20.0, gravity_model=fleet)
    run = simulate_reference(fleet, ctrl, PATH, Q0, t_final=6.0, dt=0.005)
    err = consensus_error(run["q"])
    assert err[-1] < 1e-3, err[-1]  # measured 3.8e-4 rad (1.1e-6 at 10 s)


def test_pd_without_gravity_compensation_keeps_an_error(fleet):
    """PD without compensation does not reach consensus: at rest Kp e_i = -g_i(q_i), and the
    arms hang at different angles (their g_i vanish at different q), so e_i cannot be zero."""
    ctrl = lagcons.PDConsensus(Kp=50.0, Kd=20.0)
    run = simulate_reference(fleet, ctrl, PATH, Q0, t_final=8.0, dt=0.005)
    err = consensus_error(run["q"])
    half = np.searchsorted(run["t"], 4.0)
    # measured 1.0e-2 rad at 8 s, 25x the exact-gravity run's error at 6 s, and not falling
    assert err[-1] > 5e-3 and err[-1] > 0.5 * err[half], (err[half], err[-1])


def test_user_controller_reproduces_pd_consensus(fleet):
    """A 15-line user Controller equals PDConsensus(gravity_model=robots) to 1e-9."""
    topo = lagcons.SwitchingTopology([PATH, CHAIN], [0.1], [0, 1])
    kw = dict(t_final=0.3, dt=0.005, delays=0.02)
    ours = simulate_reference(fleet, lagcons.PDConsensus(40.0, 15.0, fleet), topo, Q0, **kw)
    theirs = simulate_reference(fleet, UserPD(40.0, 15.0, fleet), topo, Q0, **kw)
    for name in ("q", "v", "tau", "y"):
        np.testing.assert_allclose(theirs[name], ours[name], rtol=0, atol=1e-9)
    assert np.abs(ours["q"][-1] - Q0).max() > 1e-2  # the arms did move


def test_reference_reproduces_simulate_for_dynamic_feedback(fleet):
    """The generalised reference with the paper's law equals lagcons.simulate (switching,
    delays, three arms) to 1e-9."""
    topo = lagcons.RandomSwitching([PATH, CHAIN], period=0.03, seed=5)
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=[30.0, 25.0, 28.0], Gamma=6.0)
    delays = np.array([[0.0, 0.02, 0.0], [0.05, 0.0, 0.02], [0.0, 0.01, 0.0]])
    kw = dict(t_final=0.4, dt=0.005, delays=delays)
    fast = lagcons.simulate(fleet, ctrl, topo, Q0, **kw)
    ref = simulate_reference(fleet, ctrl, topo, Q0, **kw)
    np.testing.assert_allclose(fast.t, ref["t"], atol=1e-12)
    for name in ("q", "v", "tau"):
        np.testing.assert_allclose(getattr(fast, name), ref[name], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.z, np.stack(ref["state"]["z"], axis=1), atol=1e-9)
    for i in range(3):
        np.testing.assert_allclose(fast.theta_hat_of(i), ref["state"]["theta_hat"][i], atol=1e-9)
    np.testing.assert_allclose(ref["y"], fast.v + 3.0 * fast.q, atol=1e-9)


# -- the same through lagcons.simulate -----------------------------------------------------
def test_simulate_static_feedback_matches_reference(fleet):
    """lagcons.simulate with StaticFeedbackConsensus equals the reference (delays, switching)."""
    topo = lagcons.SwitchingTopology([PATH, CHAIN], [0.1], [0, 1])
    ctrl = lagcons.StaticFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0, theta_hat0="nominal")
    kw = dict(t_final=0.3, dt=0.005, delays=0.02)
    traj = lagcons.simulate(fleet, ctrl, topo, Q0, **kw)
    ref = simulate_reference(fleet, ctrl, topo, Q0, **kw)
    for name in ("q", "v", "tau"):
        np.testing.assert_allclose(getattr(traj, name), ref[name], rtol=0, atol=1e-9)


def test_simulate_pd_matches_reference(fleet):
    """lagcons.simulate with PDConsensus (exact gravity) equals the reference."""
    ctrl = lagcons.PDConsensus(Kp=50.0, Kd=20.0, gravity_model=fleet)
    kw = dict(t_final=0.3, dt=0.005, delays=0.02)
    traj = lagcons.simulate(fleet, ctrl, PATH, Q0, **kw)
    ref = simulate_reference(fleet, ctrl, PATH, Q0, **kw)
    for name in ("q", "v", "tau"):
        np.testing.assert_allclose(getattr(traj, name), ref[name], rtol=0, atol=1e-9)


# -- the protocol ---------------------------------------------------------------------------
def _controllers(fleet):
    return [
        lagcons.StaticFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0, theta_hat0="nominal"),
        lagcons.PDConsensus(Kp=50.0, Kd=20.0, gravity_model=fleet),
        lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0),
    ]


@pytest.mark.parametrize("which", [0, 1, 2], ids=["static_feedback", "pd", "dynamic_feedback"])
def test_default_signal_rate_matches_the_exact_one(fleet, which):
    """The protocol's finite-difference signal_rate equals each controller's exact one
    to 1e-7 relative."""
    ctrl = _controllers(fleet)[which]
    ctrl.bind(fleet)
    rng = np.random.default_rng(which)
    for i, robot in enumerate(fleet):
        r = ctrl.state_size(robot)
        q, v, a = rng.uniform(-2, 2, (3, robot.dof))
        x, x_dot = rng.uniform(-2, 2, (2, r))
        exact = ctrl.signal_rate(i, robot, q, v, x, a, x_dot)
        default = lagcons.Controller.signal_rate(ctrl, i, robot, q, v, x, a, x_dot)
        assert exact.shape == (ctrl.signal_size(robot),)
        np.testing.assert_allclose(default, exact, rtol=1e-7, atol=1e-7 * np.abs(exact).max())


def test_kinds_sizes_and_settings(fleet):
    """kind, state parts, stiffness and to_dict of both baselines."""
    static, pd, _ = _controllers(fleet)
    for ctrl in (static, pd):
        ctrl.bind(fleet)
    p = fleet[0].n_parameters
    assert static.kind == "static_feedback" and pd.kind == "pd"
    assert static.signal_size(fleet[0]) == 4 and pd.signal_size(fleet[0]) == 2
    assert list(static.state_parts(fleet[0])) == [("theta_hat", p)]
    assert pd.state_size(fleet[0]) == 0 and list(pd.state_parts(fleet[0])) == []
    np.testing.assert_array_equal(
        static.initial_state(0, fleet[0], Q0[0], np.zeros(2)), fleet[0].nominal_parameters
    )
    assert static.stiffness(0, fleet[0]) == 30.0 and pd.stiffness(0, fleet[0]) == 20.0
    assert static.to_dict() == {
        "kind": "static_feedback",
        "alpha": 3.0,
        "K": 30.0,
        "Gamma": 6.0,
        "theta_hat0": "nominal",
    }
    assert pd.to_dict() == {
        "kind": "pd",
        "Kp": 50.0,
        "Kd": 20.0,
        "gravity_model": [r.name for r in fleet],
    }
    assert "StaticFeedbackConsensus(alpha=3.0" in repr(static) and "PDConsensus(" in repr(pd)


# -- bad inputs -----------------------------------------------------------------------------
def _one_dof_arm():
    return lagcons.Robot.from_urdf(
        lagcons.paper_arm_paths()[0], locked_joints=["joint2"], load_geometry=False
    )


BAD = {
    "static K of the wrong size": (
        lambda f: lagcons.StaticFeedbackConsensus(3.0, np.eye(3), 6.0),
        "K",
        "shape (3, 3)",
    ),
    "static Gamma of the wrong size": (
        lambda f: lagcons.StaticFeedbackConsensus(3.0, 30.0, np.eye(2)),
        "Gamma",
        "parameter count",
    ),
    "static negative alpha": (
        lambda f: lagcons.StaticFeedbackConsensus(-1.0, 30.0, 6.0),
        "alpha",
        "-1.0",
    ),
    "static negative K": (lambda f: lagcons.StaticFeedbackConsensus(3.0, -30.0, 6.0), "K", "-30"),
    "static theta_hat0 of the wrong size": (
        lambda f: lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0, [np.zeros(1)] * 3),
        "theta_hat0",
        "theta_hat0[0]",
    ),
    "static theta_hat0 unknown": (
        lambda f: lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0, "zero"),
        "theta_hat0",
        "'zero'",
    ),
    "pd Kp of the wrong size": (lambda f: lagcons.PDConsensus(np.eye(3), 5.0), "Kp", "(3, 3)"),
    "pd negative Kd": (lambda f: lagcons.PDConsensus(10.0, -5.0), "Kd", "-5"),
    "pd per-robot Kd list too short": (
        lambda f: lagcons.PDConsensus(10.0, [5.0, 5.0]),
        "Kd",
        "2 gains",
    ),
    "pd gravity_model too short": (
        lambda f: lagcons.PDConsensus(10.0, 5.0, f[:2]),
        "gravity_model",
        "2 robots",
    ),
    "pd gravity_model of another dof": (
        lambda f: lagcons.PDConsensus(10.0, 5.0, [f[0], f[1], _one_dof_arm()]),
        "gravity_model",
        "gravity_model[2]",
    ),
    "pd gravity_model not robots": (
        lambda f: lagcons.PDConsensus(10.0, 5.0, ["arm0"] * 3),
        "gravity_model",
        "gravity_model[0]",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_a_controller_error_naming_it(fleet, case):
    """Every bad gain, theta_hat0 or gravity model is a ControllerError naming the argument."""
    make, argument, shown = BAD[case]
    with pytest.raises(lagcons.ControllerError) as info:
        make(fleet).bind(fleet)
    assert info.value.argument == argument
    assert argument in str(info.value) and shown in str(info.value), str(info.value)


def test_per_robot_methods_before_bind_say_so(fleet):
    """control() before bind() is a ControllerError that says to call bind."""
    ctrl = lagcons.PDConsensus(10.0, 5.0)
    with pytest.raises(lagcons.ControllerError, match="bind"):
        ctrl.control(0, fleet[0], 0.0, Q0[0], np.zeros(2), np.zeros(0), np.zeros(2))


def test_user_controller_runs_in_simulate_unchanged(fleet):
    """A user's Controller subclass (UserPD above, protocol methods only) runs through
    lagcons.simulate with switching and delays and equals PDConsensus to 1e-9."""
    topo = lagcons.RandomSwitching([PATH, CHAIN], period=0.03, seed=1)
    kw = dict(t_final=0.3, dt=0.005, delays=0.02)
    ours = lagcons.simulate(fleet, UserPD(50.0, 20.0, fleet), topo, Q0, **kw)
    theirs = lagcons.simulate(fleet, lagcons.PDConsensus(50.0, 20.0, fleet), topo, Q0, **kw)
    for name in ("q", "v", "tau", "y"):
        np.testing.assert_allclose(getattr(ours, name), getattr(theirs, name), atol=1e-9)
    assert ours.settings["path"] == "per_robot" and ours.settings["controller"]["kind"] == "custom"


def test_static_feedback_lyapunov_decreases_on_a_fixed_graph(fleet):
    """On a fixed graph (no switch, no dropped term) the static design's V_i obeys
    dV_i/dt = -s_i^T K s_i: V_i never increases and falls by the integral of s^T K s."""
    ctrl = lagcons.StaticFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    traj = lagcons.simulate(fleet, ctrl, CHAIN, Q0, t_final=1.0, dt=0.002)
    V = traj.lyapunov()
    assert np.all(np.diff(V, axis=0) <= 1e-9 * V[0].max())
    sKs = 30.0 * np.einsum("tim,tim->ti", traj.s, traj.s)
    integral = 0.002 / 3 * (sKs[0] + 4 * sKs[1:-1:2].sum(0) + 2 * sKs[2:-1:2].sum(0) + sKs[-1])
    np.testing.assert_allclose(V[0] - V[-1], integral, rtol=2e-3)


def test_static_feedback_s_jumps_at_switches(fleet):
    """Under switching the static design's s_i jumps at the switch instants (the dropped
    impulsive term of q_r''), while the paper's s_i is continuous there."""
    topo = lagcons.SwitchingTopology([PATH, CHAIN], [0.2], [0, 1])
    kw = dict(t_final=0.4, dt=0.002)
    static = lagcons.simulate(
        fleet, lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0), topo, Q0, **kw
    )
    dynamic = lagcons.simulate(
        fleet, lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0), topo, Q0, **kw
    )

    def jump(traj):
        ds = np.abs(np.diff(traj.s, axis=0)).max(axis=(1, 2))
        k = int(np.argmin(np.abs(traj.t - 0.2)))
        return ds[k - 1 : k + 1].max() / np.median(ds)

    assert jump(static) > 20 and jump(dynamic) < 5


class Faulty(UserPD):
    """UserPD with one state part and one method gone wrong on one robot after t_bad."""

    def __init__(self, robots, method, robot, bad, t_bad=0.02):
        super().__init__(50.0, 20.0, robots)
        self.method, self.robot, self.bad, self.t_bad = method, robot, bad, t_bad

    def state_size(self, robot):
        return 1

    def initial_state(self, i, robot, q0, v0):
        return np.zeros(1)

    def _wrong(self, name, i, t, good):
        return self.bad if (name == self.method and i == self.robot and t >= self.t_bad) else good

    def signal_at(self, i, robot, t, q, v, x):
        return self._wrong("signal", i, t, q.copy())

    def signal_rate_at(self, i, robot, t, q, v, x, a, x_dot):
        return self._wrong("signal_rate", i, t, v.copy())

    def control(self, i, robot, t, q, v, x, e):
        tau, _ = super().control(i, robot, t, q, v, x, e)
        return self._wrong("control (tau)", i, t, tau), self._wrong("control (x')", i, t, -x)


@pytest.mark.parametrize("method", ["signal", "signal_rate", "control (tau)", "control (x')"])
@pytest.mark.parametrize("bad", ["nan", "inf", "shape", "text"])
def test_per_robot_form_names_the_method_and_robot_of_a_bad_value(fleet, method, bad):
    """The per-robot path checks every value a user's law returns (finiteness once for the
    fleet, then the robot found): a NaN, an inf, a wrong shape or text from robot 2, mid-run,
    is one line naming the method and robot 2, on both robots' sizes."""
    size = 1 if method == "control (x')" else 2
    value = {
        "nan": np.full(size, np.nan),
        "inf": np.full(size, np.inf),
        "shape": np.zeros(size + 1),
        "text": "oops",
    }[bad]
    law = Faulty(fleet, method, 2, value)
    with pytest.raises(lagcons.LagconsError) as info:
        lagcons.simulate(
            fleet,
            law,
            lagcons.FixedTopology(PATH),
            Q0,
            t_final=0.05,
            dt=0.005,
            delays=0.01,
            backend="per_robot",
            progress=False,
        )
    assert f"Faulty.{method}(robot 2) returned" in str(info.value), str(info.value)
    assert f"shape ({size},)" in str(info.value)
