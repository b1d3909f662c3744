"""Every shipped law on every backend (issue 19): compiled = numpy (fleet form) = per-robot,
the backend table and its choices, and a user's law in both forms."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from law_scenarios import LAWS, PAPER_Q0, SCENARIOS, assert_runs_equal, scenario

needs_kernel = pytest.mark.skipif(not kernel.available(), reason=kernel.missing() or "built")

#: scenarios whose per-robot runs take seconds (many robots or many small steps)
SLOW_PER_ROBOT = {"sparse-50", "ur5-delays"}


def _run(robots, ctrl, topo, q0, kw, backend, physics="numpy"):
    fleet = lagcons.Fleet(robots, physics=physics)
    return lagcons.simulate(fleet, ctrl, topo, q0, backend=backend, progress=False, **kw)


@needs_kernel
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_equals_numpy_for_every_law(fleet, name, law):
    """backend='compiled' records the run of the law's fleet form in numpy (on Pinocchio's
    Python bindings) to 1e-12 relative, on every simulator scenario."""
    robots, ctrl, topo, q0, kw = scenario(name, fleet, law)
    fast = _run(robots, ctrl, topo, q0, kw, "compiled")
    ref = _run(robots, ctrl, topo, q0, kw, "numpy")
    assert (fast.settings["backend"], ref.settings["backend"]) == ("compiled", "numpy")
    assert_runs_equal(fast, ref)
    assert np.abs(fast.q[-1] - fast.q[0]).max() > 1e-3  # the robots did move


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize(
    "name",
    [pytest.param(s, marks=pytest.mark.slow) if s in SLOW_PER_ROBOT else s for s in SCENARIOS],
)
def test_fleet_form_equals_the_per_robot_definition(fleet, name, law):
    """The law's fleet form (backend='numpy') records the run of its per-robot methods
    (backend='per_robot', the definition) to 1e-12 relative, on every simulator scenario."""
    robots, ctrl, topo, q0, kw = scenario(name, fleet, law)
    fast = _run(robots, ctrl, topo, q0, kw, "numpy")
    ref = _run(robots, ctrl, topo, q0, kw, "per_robot")
    assert ref.settings["backend"] == "per_robot" and ref.settings["path"] == "per_robot"
    assert_runs_equal(fast, ref)


@needs_kernel
def test_auto_runs_every_shipped_law_compiled(fleet, paper_topology):
    """backend='auto' runs the paper's law, the static design and PD (with and without a
    gravity model) compiled, with delays and an external torque too."""
    kw = dict(t_final=0.02, dt=0.002, progress=False)
    laws = [
        lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0),
        lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0),
        lagcons.PDConsensus(90.0, 30.0),
        lagcons.PDConsensus(90.0, 30.0, gravity_model=fleet),
    ]
    for law in laws:
        for extra in ({}, {"delays": 0.01}, {"external_torque": lambda t, i, q, v: np.ones(2)}):
            traj = lagcons.simulate(fleet, law, paper_topology, PAPER_Q0, **kw, **extra)
            assert traj.settings["backend"] == "compiled", (law, extra)


class GravityPD(lagcons.Controller):
    """PD consensus with exact gravity, per robot: y_i = q_i."""

    kind = "gravity_pd"

    def signal_size(self, robot):
        return robot.dof

    def state_size(self, robot):
        return 1  # the integral of |e_i|^2, to carry a state

    def initial_state(self, i, robot, q0, v0):
        return np.zeros(1)

    def signal(self, i, robot, q, v, x):
        return q

    def control(self, i, robot, t, q, v, x, e):
        tau = robot.gravity_torque(q) - 30.0 * v - 90.0 * e
        return tau, np.array([e @ e])

    def signal_rate(self, i, robot, q, v, x, a, x_dot):
        return v

    def stiffness(self, i, robot):
        return 30.0


class FleetGravityPD(lagcons.FleetController):
    """The same law in fleet form."""

    kind = "gravity_pd"

    def signal_size(self, fleet):
        return fleet.m

    def state_parts(self, fleet):
        return [("x", 1)]

    def signal(self, fleet, t, q, v, x):
        return q

    def control(self, fleet, t, q, v, x, e):
        tau = fleet.gravity(q) - 30.0 * v - 90.0 * e
        return tau, {"x": np.einsum("ij,ij->i", e, e)[:, None]}

    def signal_rate(self, fleet, t, q, v, x, a, x_dot):
        return v

    def stiffness(self, fleet):
        return np.full(fleet.n, 30.0)


@pytest.mark.parametrize("physics", ["numpy", pytest.param("compiled", marks=needs_kernel)])
@pytest.mark.parametrize("delays", [None, 0.05])
def test_a_user_law_in_both_forms_agrees(fleet, paper_topology, physics, delays):
    """A user's law written per robot and in fleet form records the same run to 1e-12
    relative (switching, delays), and each runs on its own backend."""
    kw = dict(t_final=0.5, dt=0.005, delays=delays, progress=False)
    robots = lagcons.Fleet(fleet, physics=physics)
    per_robot = lagcons.simulate(robots, GravityPD(), paper_topology, PAPER_Q0, **kw)
    batched = lagcons.simulate(robots, FleetGravityPD(), paper_topology, PAPER_Q0, **kw)
    assert (per_robot.settings["backend"], batched.settings["backend"]) == ("per_robot", "numpy")
    assert_runs_equal(batched, per_robot)
    assert per_robot.state("x")[-1].min() > 0


def test_the_default_signal_rate_is_a_close_difference(fleet, paper_topology):
    """Without signal_rate, both forms differentiate the signal numerically: the delayed
    run agrees with the exact rate to 1e-8 relative."""

    class NoRate(FleetGravityPD):
        signal_rate = lagcons.FleetController.signal_rate

    kw = dict(t_final=0.5, dt=0.005, delays=0.05, progress=False)
    exact = lagcons.simulate(fleet, FleetGravityPD(), paper_topology, PAPER_Q0, **kw)
    numeric = lagcons.simulate(fleet, NoRate(), paper_topology, PAPER_Q0, **kw)
    assert_runs_equal(numeric, exact, rtol=1e-8)


def test_a_law_without_a_compiled_form_says_what_it_offers(fleet, paper_topology):
    """backend='compiled' (or 'numpy') for a law that does not offer it is one line naming
    the law and what it offers; an unknown backend names the four valid ones."""
    kw = dict(t_final=0.02, dt=0.005, progress=False)
    with pytest.raises(lagcons.InvalidArgumentError) as info:
        lagcons.simulate(fleet, GravityPD(), paper_topology, PAPER_Q0, backend="compiled", **kw)
    assert str(info.value).startswith(
        "backend='compiled': GravityPD offers no compiled form (it offers 'per_robot')"
    )
    with pytest.raises(lagcons.InvalidArgumentError, match="FleetGravityPD offers no per_robot"):
        lagcons.simulate(
            fleet, FleetGravityPD(), paper_topology, PAPER_Q0, backend="per_robot", **kw
        )
    with pytest.raises(
        lagcons.InvalidArgumentError, match="'auto', 'compiled', 'numpy', 'per_robot'"
    ):
        lagcons.simulate(fleet, GravityPD(), paper_topology, PAPER_Q0, backend="cuda", **kw)


def test_batched_false_still_works_with_a_deprecation_warning(fleet, paper_topology):
    """simulate(batched=False) warns (DeprecationWarning) and runs the per-robot loop;
    batched=True warns and changes nothing."""
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    kw = dict(t_final=0.02, dt=0.005, progress=False)
    with pytest.warns(DeprecationWarning, match="backend='per_robot'"):
        traj = lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, batched=False, **kw)
    assert traj.settings["backend"] == "per_robot"
    with pytest.warns(DeprecationWarning):
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, batched=True, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lagcons.simulate(fleet, ctrl, paper_topology, PAPER_Q0, **kw)


def test_a_user_fleet_law_is_checked_every_stage(fleet, paper_topology):
    """A fleet-form law that returns a wrong shape, a non-finite value or misses a state
    part gets one line naming the method and what was expected."""

    class Bad(FleetGravityPD):
        def __init__(self, mode):
            self.mode = mode

        def control(self, fleet, t, q, v, x, e):
            tau, rates = super().control(fleet, t, q, v, x, e)
            if self.mode == "shape":
                return tau[:, :1], rates
            if self.mode == "nan":
                return tau * np.nan, rates
            return tau, {}

    kw = dict(t_final=0.01, dt=0.005, progress=False)
    with pytest.raises(lagcons.ShapeError, match=r"Bad.control \(tau\) has shape \(6, 1\)"):
        lagcons.simulate(fleet, Bad("shape"), paper_topology, PAPER_Q0, **kw)
    with pytest.raises(lagcons.InvalidArgumentError, match=r"Bad.control \(tau\).*nan"):
        lagcons.simulate(fleet, Bad("nan"), paper_topology, PAPER_Q0, **kw)
    with pytest.raises(lagcons.InvalidArgumentError, match=r"state rates for \[\]"):
        lagcons.simulate(fleet, Bad("rates"), paper_topology, PAPER_Q0, **kw)
