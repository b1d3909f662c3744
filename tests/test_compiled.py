"""The compiled fleet kernel (issue 13): equal to the numpy kernel, chosen and refused clearly."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

import lagcons
from lagcons.sim import compiled
from lagcons.sim.simulator import NetworkDynamics, rk4_step

PAPER_Q0 = lagcons.paper_initial_positions()
PAPER_GAINS = dict(alpha=3.0, K=30.0, Gamma=6.0)
RECORDED = ("t", "q", "v", "tau", "y", "x", "s", "s_energy", "graph_index")

needs_kernel = pytest.mark.skipif(
    not compiled.compiled_available(), reason=compiled.compiled_missing() or "built"
)


def assert_relative(a, b, rtol=1e-12, what="", scale=None):
    """max |a - b| <= rtol * max |b| (the issue's '1e-12 relative'), or rtol * scale."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    if scale is None:
        scale = max(float(np.abs(b).max()), 1e-300) if b.size else 1.0
    err = float(np.abs(a - b).max()) if b.size else 0.0
    assert err <= rtol * scale, f"{what}: max |diff| = {err:.3g}, {err / scale:.3g} relative"


def assert_runs_equal(fast, ref):
    """Every recorded array of two runs agrees to 1e-12 relative."""
    for name in RECORDED:
        # s = v - z can vanish (Gamma = 0 from the true parameters): s relative to v's
        # size, its energy to v^2's (arms of inertia ~1 kg m^2)
        v_max = float(np.abs(ref.v).max())
        scale = {"s": v_max, "s_energy": max(v_max**2, float(ref.s_energy.max()))}.get(name)
        assert_relative(getattr(fast, name), getattr(ref, name), what=name, scale=scale)
    assert fast.state_layout == ref.state_layout


def test_ci_builds_the_kernel():
    """In CI (CI set) the install built the kernel: the comparisons below cannot be skipped."""
    if not os.environ.get("CI"):
        pytest.skip("only checked in CI (CI=true)")
    assert compiled.compiled_available(), compiled.compiled_missing()


def _mixed(fleet):
    """The heterogeneous fleet of test_simulator (friction, full parameters, continuous
    joint, armature) with matrix K and Gamma gains, nominal/2 estimates and a start velocity."""
    from test_simulator import _mixed_gains, _modified_arm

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


def _scenario(name, fleet):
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
]


@needs_kernel
@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_equals_numpy_on_the_simulator_scenarios(fleet, name):
    """backend='compiled' and backend='numpy' record the same run to 1e-12 relative."""
    robots, ctrl, topo, q0, kw = _scenario(name, fleet)
    fast = lagcons.simulate(robots, ctrl, topo, q0, backend="compiled", progress=False, **kw)
    ref = lagcons.simulate(robots, ctrl, topo, q0, backend="numpy", progress=False, **kw)
    assert (fast.settings["backend"], ref.settings["backend"]) == ("compiled", "numpy")
    assert_runs_equal(fast, ref)
    assert np.abs(fast.q[-1] - fast.q[0]).max() > 1e-3  # the robots did move


@needs_kernel
def test_auto_picks_compiled_for_the_paper_controller_only(fleet, paper_topology):
    """'auto' records 'compiled' for the paper's law (with delays or a push too), 'numpy'
    for PD or the per-robot loop."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=0.02, dt=0.005, progress=False)

    def backend(**extra):
        c = extra.pop("controller", ctrl)
        return lagcons.simulate(fleet, c, paper_topology, PAPER_Q0, **kw, **extra).settings[
            "backend"
        ]

    assert backend() == "compiled"
    assert backend(delays=0.01) == "compiled"
    assert backend(external_torque=lambda t, i, q, v: np.zeros(2)) == "compiled"
    assert backend(controller=lagcons.PDConsensus(90.0, 30.0, gravity_model=None)) == "numpy"
    assert backend(batched=False) == "numpy"


@needs_kernel
def test_compiled_refuses_what_it_cannot_run(fleet, paper_topology):
    """backend='compiled' with another controller or the per-robot loop is an error naming it."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=0.02, dt=0.005, backend="compiled")
    with pytest.raises(lagcons.InvalidArgumentError, match="per-robot protocol loop"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, batched=False, **kw)
    pd = lagcons.PDConsensus(90.0, 30.0, gravity_model=None)
    with pytest.raises(lagcons.InvalidArgumentError, match="PDConsensus"):
        lagcons.simulate(fleet, pd, paper_topology, PAPER_Q0, **kw)


def test_bad_backend_is_named(fleet, paper_topology):
    """An unknown backend is refused, naming the three valid ones."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    with pytest.raises(lagcons.InvalidArgumentError, match="'auto', 'compiled', 'numpy'"):
        lagcons.simulate(
            fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.02, dt=0.005, backend="cuda"
        )


def test_missing_kernel_warns_once_and_runs_numpy(fleet, paper_topology, monkeypatch):
    """Without the extension 'auto' warns once (naming it) and runs numpy; 'compiled' is an
    error naming the missing piece."""
    monkeypatch.setattr(compiled, "_kernel", None)
    monkeypatch.setattr(compiled, "_import_error", "ImportError: test")
    monkeypatch.setattr(compiled, "_warned", False)
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=0.02, dt=0.005, progress=False)
    with pytest.warns(compiled.CompiledKernelUnavailable, match="lagcons.sim._kernel"):
        traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)
    assert traj.settings["backend"] == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)  # said once only
    with pytest.raises(lagcons.InvalidArgumentError, match="_kernel is not built"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, backend="compiled", **kw)


@needs_kernel
@pytest.mark.parametrize("fleet_name", ["mixed", "ur5", "panda", "spatial"])
def test_compiled_stage_and_step_equal_numpy(fleet, fleet_name):
    """One derivative (x', tau, s, xi, s energy) and one public rk4_step equal numpy's, at
    random states (z, z' and theta_hat unrelated to q, v: the O(n) pass of the kernel
    against Y formed by Pinocchio's regressor), on planar and spatial arms."""
    if fleet_name == "mixed":
        robots, ctrl, _, _, _ = _scenario("mixed", fleet)
        graphs = list(lagcons.paper_graphs())
    else:
        if fleet_name == "spatial":
            robots = [_spatial_arm(k) for k in range(3)]
        else:
            one = lagcons.Robot.from_example_robot_data(fleet_name, load_geometry=False)
            robots = [one] * 3
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=20.0, Gamma=2.0)
        graphs = [lagcons.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 0)])]
    gains = ctrl.bind(robots)
    fast = compiled.CompiledNetworkDynamics(robots, gains, graphs)
    ref = NetworkDynamics(robots, gains, graphs)
    x = np.random.default_rng(7).standard_normal(ref.size) * 0.5
    for g in range(len(graphs)):
        assert_relative(fast.derivative(0.1, x, g), ref.derivative(0.1, x, g), what="x'")
        for name in ("tau", "s", "y"):
            assert_relative(getattr(fast, name), getattr(ref, name), what=name)
        assert_relative(fast.s_energy(x), ref.s_energy(x), what="s energy")
        assert_relative(rk4_step(fast, 0.1, x, 0.004, g), rk4_step(ref, 0.1, x, 0.004, g))


@needs_kernel
def test_compiled_divergence_names_time_and_robot(fleet, paper_topology):
    """A blow-up inside a run of compiled steps raises SimulationDiverged like numpy's."""
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=3000.0, Gamma=6.0)
    kw = dict(t_final=2.0, dt=0.01, step_check="off", record_every=50, progress=False)
    errors = []
    for backend in ("compiled", "numpy"):
        with pytest.raises(lagcons.SimulationDiverged) as info:
            lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, backend=backend, **kw)
        errors.append((info.value.time, info.value.robot))
    assert errors[0] == errors[1] and errors[0][0] < 2.0


@needs_kernel
def test_threads_give_bit_identical_runs(fleet):
    """Robots split across 2 threads record exactly the run of 1 thread."""
    robots, ctrl, topo, q0, kw = _scenario("sparse-50", fleet)
    runs = [
        lagcons.simulate(robots, ctrl, topo, q0, threads=k, progress=False, **kw) for k in (1, 2)
    ]
    assert [r.settings["threads"] for r in runs] == [1, 2]
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name), name)


def test_bad_thread_count_is_named(fleet, paper_topology):
    """threads must be a positive integer or None; 0 is refused naming the value."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    with pytest.raises(lagcons.InvalidArgumentError, match="threads must be a positive"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.02, dt=0.005, threads=0)


@needs_kernel
def test_small_fleets_stay_on_one_thread(fleet, paper_topology):
    """Six arms are too few to split: the run records one thread whatever was asked."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    traj = lagcons.simulate(
        fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.02, dt=0.005, threads=2, progress=False
    )
    assert traj.settings["threads"] == 1


@needs_kernel
def test_a_long_compiled_run_stops_promptly_on_ctrl_c(tmp_path):
    """A fixed-graph run is long stretches of compiled steps: Ctrl-C still stops it at once
    (the kernel checks for signals every 16 steps), with KeyboardInterrupt."""
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "long.py"
    script.write_text(
        "import sys, lagcons\n"
        "robots = lagcons.load_paper_fleet()\n"
        "topo = lagcons.FixedTopology(lagcons.paper_graphs()[0])\n"
        "ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)\n"
        "print('started', flush=True)\n"
        "try:\n"
        "    lagcons.simulate(robots, ctrl, topo, lagcons.paper_initial_positions(),\n"
        "                     t_final=3000.0, dt=0.001, record_every=100000, progress=False,\n"
        "                     backend='compiled')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
        "    sys.exit(3)\n"
    )
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "started"
    time.sleep(1.0)  # inside the run
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 3 and "interrupted" in out
    assert time.monotonic() - sent < 5.0
