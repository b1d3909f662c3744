"""The simulator's test scenarios, for every shipped law: what test_laws.py and
test_compiled.py run on each backend (switching inside a step, delays of every kind, an
initial history, an external torque, mixed fleets, matrix gains, 50 robots, spatial arms)."""

from __future__ import annotations

import numpy as np

import lagcons

PAPER_Q0 = lagcons.paper_initial_positions()
PAPER_GAINS = dict(alpha=3.0, K=30.0, Gamma=6.0)
RECORDED = ("t", "q", "v", "tau", "y", "x", "graph_index")
#: the laws of the comparisons: the paper's, the static design, PD with and without gravity
LAWS = ("dynamic", "static", "pd", "pd-gravity")


def assert_relative(a, b, rtol=1e-12, what="", scale=None):
    """max |a - b| <= rtol * max |b| (the issue's '1e-12 relative'), or rtol * scale."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    if scale is None:
        scale = max(float(np.abs(b).max()), 1e-300) if b.size else 1.0
    err = float(np.abs(a - b).max()) if b.size else 0.0
    assert err <= rtol * scale, f"{what}: max |diff| = {err:.3g}, {err / scale:.3g} relative"


def assert_runs_equal(fast, ref, rtol=1e-12):
    """Every recorded array (and output) of two runs agrees to ``rtol`` relative."""
    v_max = float(np.abs(ref.v).max())
    for name in RECORDED:
        assert_relative(getattr(fast, name), getattr(ref, name), rtol=rtol, what=name)
    assert sorted(fast.outputs) == sorted(ref.outputs)
    for name, value in ref.outputs.items():
        # s = v - z can vanish (Gamma = 0 from the true parameters): s relative to v's
        # size, its energy to v^2's (arms of inertia ~1 kg m^2)
        scale = {"s": v_max, "s_energy": max(v_max**2, float(np.max(value)))}.get(name)
        assert_relative(fast.outputs[name], value, rtol=rtol, what=name, scale=scale)
    assert fast.state_layout == ref.state_layout


def _scaled(gain, factor):
    """A gain form (scalar, matrix, or one per robot) times a factor."""
    if isinstance(gain, list):
        return [_scaled(g, factor) for g in gain]
    return gain * factor


def scenario(name, fleet, law="dynamic"):
    """(robots, controller, topology, q0, simulate keywords) of scenario ``name`` for one
    law of :data:`LAWS`: the paper's law as the scenario gives it, the static design with
    its gains (Gamma 6 where it is 0; dt at most 2 ms), PD with Kp = alpha K and Kd = K
    (no gravity model, or the plant's own)."""
    robots, ctrl, topo, q0, kw = dynamic_scenario(name, fleet)
    if law == "dynamic":
        return robots, ctrl, topo, q0, kw
    if law == "static":
        gamma = 6.0 if isinstance(ctrl.Gamma, float) and ctrl.Gamma == 0.0 else ctrl.Gamma
        theta0 = (
            ctrl.theta_hat0 if not isinstance(ctrl.theta_hat0, tuple) else list(ctrl.theta_hat0)
        )
        law_ctrl = lagcons.StaticFeedbackConsensus(ctrl.alpha, ctrl.K, gamma, theta_hat0=theta0)
        # its q_r'' feeds the neighbours' accelerations back: RK4 needs a shorter step than
        # the bound of stability_step_limit (StaticFeedbackConsensus.stiffness)
        kw = {**kw, "dt": min(kw["dt"], 0.002)}
        if "control_period" in kw:  # held torques destabilize the design sooner still
            kw["dt"] = kw["control_period"] = 0.001
        if "initial_history" in kw:  # the static design sends (q, v): twice the columns
            phi = kw["initial_history"]
            kw["initial_history"] = lambda t: np.concatenate([phi(t), phi(t)], axis=1)
        return robots, law_ctrl, topo, q0, kw
    gravity = list(robots) if law == "pd-gravity" else None
    pd = lagcons.PDConsensus(_scaled(ctrl.K, ctrl.alpha), ctrl.K, gravity_model=gravity)
    kw = {k: v for k, v in kw.items() if k not in ("theta_hat0", "z0")}
    return robots, pd, topo, q0, kw


def _mixed(fleet):
    """The heterogeneous fleet of test_simulator (friction, full parameters, continuous
    joint, armature) with matrix K and Gamma gains, nominal/2 estimates and a start velocity."""
    from test_simulator import _mixed_gains, _modified_arm  # noqa: PLC0415

    robots = [
        fleet[0],
        _modified_arm(1, "damped", damping=0.3, friction=0.2),
        lagcons.Robot.from_urdf(lagcons.paper_arm_paths()[2], parameterization="full"),
        _modified_arm(3, "continuous", continuous=True),
        _modified_arm(4, "armature", armature=0.05),
        fleet[5],
    ]
    theta0 = [np.array(r.nominal_parameters) * 0.5 for r in robots]
    v0 = np.random.default_rng(3).uniform(-0.5, 0.5, (6, 2))
    return robots, _mixed_gains(robots), dict(theta_hat0=theta0, v0=v0)


def dynamic_scenario(name, fleet):
    """(robots, controller, topology, q0, simulate keywords) of the simulator test scenarios,
    and the delayed and pushed runs."""
    g = lagcons.paper_graphs()
    if name == "paper":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=1.0, dt=0.005)
    if name == "matrix-K":
        topo = lagcons.RandomSwitching(g, period=0.03, seed=4)
        K = [30.0, 25.0, np.diag([30.0, 20.0]), 30.0, 30.0, 28.0]
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=K, Gamma=6.0)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.4, dt=0.007)
    if name == "mixed":
        robots, ctrl, kw = _mixed(fleet)
        topo = lagcons.RandomSwitching(g, period=0.03, seed=2)
        return robots, ctrl, topo, PAPER_Q0, dict(t_final=0.25, dt=0.004, **kw)
    if name == "switch-inside-step":
        topo = lagcons.SwitchingTopology(list(g), [0.0123], [0, 1])
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.05, dt=0.005)
    if name == "record-every-7":
        # runs of steps in one kernel call, cut at switches and samples
        topo = lagcons.RandomSwitching(g, period=0.0317, seed=1)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.8, dt=0.003, record_every=7)
    if name == "sparse-50":
        n = 50
        robots = [fleet[i % 6] for i in range(n)]
        edges = {(i, (i + 1) % n) for i in range(n)} | {(i, (i + 7) % n) for i in range(0, n, 3)}
        ring = lagcons.Digraph.from_edges(n, [(i, (i + 1) % n) for i in range(n)])
        graphs = [lagcons.Digraph.from_edges(n, sorted(edges)), ring]
        topo = lagcons.SwitchingTopology(graphs, [0.02], [0, 1])
        q0 = np.random.default_rng(4).uniform(-1, 1, (n, 2))
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return robots, ctrl, topo, q0, dict(t_final=0.04, dt=0.005, record_every=3)
    if name == "gamma-zero":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 0.0, theta_hat0="nominal")
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.3, dt=0.005)
    if name == "zero-delays":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.3, dt=0.005, delays=0.0)
    if name == "delays-uniform":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.6, dt=0.005, delays=0.1)
    if name == "delays-matrix":
        # delays of several sizes and zero, a switch inside a step, runs cut by recording
        topo = lagcons.SwitchingTopology(list(g), [0.0123, 0.2, 0.31], [0, 1, 2, 0])
        d = np.random.default_rng(0).choice([0.0, 0.02, 0.05], size=(6, 6))
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.4, dt=0.003, delays=d, record_every=7)
    if name == "delays-mixed-per-edge":
        # every edge its own delay (the numpy kernel interpolates edge by edge)
        robots, ctrl, kw = _mixed(fleet)
        topo = lagcons.RandomSwitching(g, period=0.03, seed=2)
        d = np.random.default_rng(1).uniform(0.01, 0.06, size=(6, 6))
        return robots, ctrl, topo, PAPER_Q0, dict(t_final=0.25, dt=0.004, delays=d, **kw)
    if name == "initial-history":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=3)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        phase = np.arange(12.0).reshape(6, 2)

        def phi(t):
            return 0.3 * np.sin(4 * t + phase)

        kw = dict(t_final=0.3, dt=0.005, delays=0.15, initial_history=phi)
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "external-torque":
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)

        def push(t, i, q, v):
            return np.array([2.0 * np.sin(9 * t + i), -0.5 * q[1] - 0.2 * v[0]])

        kw = dict(t_final=0.4, dt=0.005, delays=0.05, external_torque=push, record_every=3)
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "delays-sinusoidal":
        from lagcons.network.delay_models import SinusoidalDelay

        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        kw = dict(t_final=0.5, dt=0.005, delays=SinusoidalDelay(0.1, 0.04, 0.3, phase=0.5))
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "delays-random-function":
        # every edge its own random path, two edges a user's function, one undelayed
        from lagcons.network.delay_models import FunctionDelay, RandomDelay

        topo = lagcons.SwitchingTopology(list(g), [0.0123, 0.2], [0, 1, 2])
        union = np.argwhere(lagcons.union(g).adjacency > 0)
        f = FunctionDelay(lambda t: 0.03 + 0.01 * np.cos(7 * t), upper=0.04, rate=0.07, lower=0.02)
        d = {tuple(int(a) for a in e): RandomDelay(0.05, 0.03, 0.1, seed=5) for e in union}
        d[tuple(int(a) for a in union[0])] = f
        d[tuple(int(a) for a in union[1])] = f
        d[tuple(int(a) for a in union[2])] = 0.0
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.3, dt=0.004, delays=d, record_every=3)
    if name == "sampled-lossy":
        # transmission with offsets and jitter off the step grid, a bursty channel, delays
        from lagcons.network.communication import Communication, GilbertElliott, Transmission

        topo = lagcons.RandomSwitching(g, period=0.03, seed=2)
        tx = [Transmission(0.011 + 0.002 * j, offset=0.0007 * j, jitter=0.003, seed=j)
              for j in range(6)]  # fmt: skip
        comm = Communication(tx, loss=GilbertElliott(0.2, 0.4, 0.05, 0.7, seed=1))
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        kw = dict(t_final=0.4, dt=0.004, delays=0.013, communication=comm)
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "sampled-varying-delays":
        from lagcons.network.communication import BernoulliLoss, Communication, Transmission
        from lagcons.network.delay_models import SinusoidalDelay

        topo = lagcons.RandomSwitching(g, period=0.05, seed=1)
        comm = Communication(Transmission(0.005), loss=BernoulliLoss(0.3, seed=4))
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        kw = dict(
            t_final=0.4, dt=0.005, delays=SinusoidalDelay(0.02, 0.015, 0.2), communication=comm
        )
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "sampled-data":
        # the controller at 7.5 ms on a 2.5 ms step: tau held over three steps
        topo = lagcons.RandomSwitching(g, period=0.05, seed=0)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        return fleet, ctrl, topo, PAPER_Q0, dict(t_final=0.3, dt=0.0025, control_period=0.0075)
    if name == "sampled-data-delays":
        topo = lagcons.RandomSwitching(g, period=0.0317, seed=1)
        ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
        kw = dict(t_final=0.3, dt=0.002, control_period=0.0031, delays=0.05, record_every=2)
        return fleet, ctrl, topo, PAPER_Q0, kw
    if name == "ur5-delays":
        # spatial arms with gravity off their joint axes (the 2-link arms are planar)
        ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
        ring3 = lagcons.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 0)])
        topo = lagcons.SwitchingTopology([ring3, lagcons.Digraph.from_edges(3, [(1, 0), (2, 1)])],
                                         [0.05], [0, 1])  # fmt: skip
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=20.0, Gamma=2.0)
        q0 = np.random.default_rng(0).uniform(-1, 1, (3, 6))
        return [ur5] * 3, ctrl, topo, q0, dict(t_final=0.12, dt=0.001, delays=0.01)
    if name == "spatial-joints":
        # unaligned revolute and prismatic axes, a continuous joint, damping, in 3D
        robots = [_spatial_arm(k) for k in range(3)]
        ring3 = lagcons.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 0)])
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=10.0, Gamma=2.0)
        q0 = np.random.default_rng(1).uniform(-0.5, 0.5, (3, 4))
        v0 = np.random.default_rng(2).uniform(-0.5, 0.5, (3, 4))
        kw = dict(t_final=0.2, dt=0.002, v0=v0, theta_hat0="nominal")
        return robots, ctrl, lagcons.FixedTopology(ring3), q0, kw
    raise AssertionError(name)


def _spatial_arm(k):
    """A 4-joint 3D arm: revolute z, prismatic and revolute on unaligned axes, continuous x."""

    def link(name, mass):
        return (
            f'<link name="{name}"><inertial><origin xyz="0.05 0.02 {0.1 + 0.01 * k}"/>'
            f'<mass value="{mass}"/><inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.025" '
            f'iyz="0.002" izz="0.015"/></inertial></link>'
        )

    def joint(name, kind, parent, child, axis, xyz):
        limit = '<limit lower="-2" upper="2" effort="100" velocity="5"/>'
        return (
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="0.1 0.2 0.3"/>'
            f'<axis xyz="{axis}"/>{"" if kind == "continuous" else limit}'
            '<dynamics damping="0.1"/></joint>'
        )

    xml = (
        '<robot name="spatial"><link name="base"/>'
        + link("l1", 2.0 + k) + link("l2", 1.5) + link("l3", 1.0) + link("l4", 0.5)
        + joint("j1", "revolute", "base", "l1", "0 0 1", "0 0 0.1")
        + joint("j2", "prismatic", "l1", "l2", "0.3 0.4 0.866", "0 0.1 0.3")
        + joint("j3", "revolute", "l2", "l3", "1 1 0", "0.2 0 0.2")
        + joint("j4", "continuous", "l3", "l4", "1 0 0", "0 0 0.25")
        + "</robot>"
    )  # fmt: skip
    return lagcons.Robot.from_urdf(xml, name=f"spatial{k}", load_geometry=False)


SCENARIOS = [
    "paper",
    "matrix-K",
    "mixed",
    "switch-inside-step",
    "record-every-7",
    "sparse-50",
    "gamma-zero",
    "zero-delays",
    "delays-uniform",
    "delays-matrix",
    "delays-mixed-per-edge",
    "initial-history",
    "external-torque",
    "ur5-delays",
    "spatial-joints",
    "delays-sinusoidal",
    "delays-random-function",
    "sampled-lossy",
    "sampled-varying-delays",
    "sampled-data",
    "sampled-data-delays",
]
