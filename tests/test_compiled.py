"""The compiled kernel (issues 13, 19): built in CI, equal to numpy stage by stage, the
kernel's threads, divergence and signals, and a missing build said clearly."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from lagcons.sim.integrator import rk4_step
from lagcons.testing import closed_loop
from law_scenarios import (
    PAPER_GAINS,
    PAPER_Q0,
    RECORDED,
    _spatial_arm,
    assert_relative,
    scenario,
)

needs_kernel = pytest.mark.skipif(not kernel.available(), reason=kernel.missing() or "built")


def test_ci_builds_the_kernel():
    """In CI (CI set) the install built the kernel: the comparisons below cannot be skipped."""
    if not os.environ.get("CI"):
        pytest.skip("only checked in CI (CI=true)")
    assert kernel.available(), kernel.missing()


def test_bad_backend_is_named(fleet, paper_topology):
    """An unknown backend is refused, naming the four valid ones."""
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    with pytest.raises(
        lagcons.InvalidArgumentError, match="'auto', 'compiled', 'numpy', 'per_robot'"
    ):
        lagcons.simulate(
            fleet, ctrl, paper_topology, PAPER_Q0, t_final=0.02, dt=0.005, backend="cuda"
        )


def test_missing_kernel_warns_once_and_runs_numpy(fleet, paper_topology, monkeypatch):
    """Without the extension 'auto' warns once (naming it) and runs numpy, on numpy
    physics; 'compiled' is an error naming the missing piece."""
    monkeypatch.setattr(kernel, "_module", None)
    monkeypatch.setattr(kernel, "_import_error", "ImportError: test")
    monkeypatch.setattr(kernel, "_warned", False)
    ctrl = lagcons.DynamicFeedbackConsensus(**PAPER_GAINS)
    kw = dict(t_final=0.02, dt=0.005, progress=False)
    with pytest.warns(kernel.CompiledKernelUnavailable, match="lagcons._kernel"):
        traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)
    assert traj.settings["backend"] == "numpy"
    assert lagcons.Fleet(fleet).physics == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)  # said once only
    with pytest.raises(lagcons.InvalidArgumentError, match="_kernel is not built"):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, backend="compiled", **kw)
    with pytest.raises(lagcons.InvalidArgumentError, match="physics='compiled'.*not built"):
        lagcons.Fleet(fleet, physics="compiled")


@needs_kernel
@pytest.mark.parametrize("law", ["dynamic", "static", "pd-gravity"])
@pytest.mark.parametrize("fleet_name", ["mixed", "ur5", "panda", "spatial"])
def test_compiled_stage_and_step_equal_numpy(fleet, fleet_name, law):
    """One derivative (x', tau, y, the outputs) and one public rk4_step of the compiled loop
    equal the numpy loop's on Pinocchio's Python bindings, at random states (z, z' and
    theta_hat unrelated to q, v: the kernel's O(n) pass against Y formed by Pinocchio's
    regressor), on planar and spatial arms, for three laws."""
    if fleet_name == "mixed":
        robots, ctrl, _, _, _ = scenario("mixed", fleet, law)
        graphs = list(lagcons.paper_graphs())
    else:
        if fleet_name == "spatial":
            robots = [_spatial_arm(k) for k in range(3)]
        else:
            one = lagcons.Robot.from_example_robot_data(fleet_name, load_geometry=False)
            robots = [one] * 3
        base = lagcons.DynamicFeedbackConsensus(alpha=2.0, K=20.0, Gamma=2.0)
        ctrl = {
            "dynamic": base,
            "static": lagcons.StaticFeedbackConsensus(alpha=2.0, K=20.0, Gamma=2.0),
            "pd-gravity": lagcons.PDConsensus(40.0, 20.0, gravity_model=robots),
        }[law]
        graphs = [lagcons.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 0)])]
    fast = closed_loop(robots, ctrl, graphs, backend="compiled")
    ref = closed_loop(robots, ctrl, graphs, backend="numpy", physics="numpy")
    assert fast.layout == ref.layout
    x = np.random.default_rng(7).standard_normal(ref.layout.size) * 0.5
    for g in range(len(graphs)):
        assert_relative(fast.derivative(0.1, x, g), ref.derivative(0.1, x, g), what="x'")
        for name in ("tau", "y"):
            assert_relative(getattr(fast, name), getattr(ref, name), what=name)
        for name, value in ref.outputs(x).items():
            assert_relative(fast.outputs(x)[name], value, what=name)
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
    robots, ctrl, topo, q0, kw = scenario("sparse-50", fleet)
    runs = [
        lagcons.simulate(robots, ctrl, topo, q0, threads=k, progress=False, **kw) for k in (1, 2)
    ]
    assert [r.settings["threads"] for r in runs] == [1, 2]
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name), name)
    for name in runs[0].outputs:
        np.testing.assert_array_equal(runs[0].outputs[name], runs[1].outputs[name], name)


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
