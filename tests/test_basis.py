"""lagcons.models.basis: a user's basis of the identifiable parameters (validated), the
textbook Slotine-Li basis of the paper's arms, and the law with Gamma written in it."""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons.models.basis import ParameterBasis, gains_in_base, slotine_li_basis


@pytest.fixture(scope="module")
def horizontal() -> list[lagcons.Robot]:
    """The paper's six arms in the paper's form (3 base parameters each)."""
    return lagcons.load_paper_fleet(plane="horizontal")


def test_slotine_li_basis_is_the_textbook_combination(horizontal):
    """a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2), a2 = I2 + m2 lc2^2, a3 = m2 l1 lc2."""
    # arm 2 of robots/README.md: m1 0.8, l1 1.1, lc1 0.6, I1 0.15, me 2.4, lce 0.7, Ie 0.3
    m1, l1, lc1, i1, m2, lc2, i2 = 0.8, 1.1, 0.6, 0.15, 2.4, 0.7, 0.3
    robot = horizontal[2].with_basis("slotine_li")
    expected = [i1 + m1 * lc1**2 + i2 + m2 * (l1**2 + lc2**2), i2 + m2 * lc2**2, m2 * l1 * lc2]
    assert np.allclose(robot.parameters_in_basis, expected, rtol=1e-12)
    assert robot.basis is not None and robot.basis.names[2] == "a3 = m2 l1 lc2"
    # theta_basis = A theta_base, and back
    back = robot.basis.to_base(robot.parameters_in_basis)
    assert np.allclose(back, robot.parameters, rtol=1e-12)
    # not an orthogonal change of coordinates: Gamma = 6 I is another law in the other basis
    A = robot.basis.base_to_basis
    assert not np.allclose(A @ A.T, np.eye(3))


def test_the_law_in_a_basis_equals_its_definition(horizontal):
    """Gamma in a basis, run as A^-1 Gamma A^-T in base coordinates, equals the law written with
    Y_basis = Y_base A^-1 and theta_hat in the basis (a per-robot reference controller)."""
    robots = [r.with_basis("slotine_li") for r in horizontal]
    alpha, K, G = 3.0, 30.0, 6.0

    class InBasis(lagcons.Controller):
        """The paper's law (eqs. (3)-(5)) with the regressor and the estimate in the basis."""

        def signal_size(self, robot):
            return robot.dof

        def state_size(self, robot):
            return robot.dof + robot.n_parameters

        def initial_state(self, i, robot, q0, v0):
            return np.zeros(self.state_size(robot))

        def signal(self, i, robot, q, v, x):
            return v + alpha * q

        def control(self, i, robot, t, q, v, x, e):
            m = robot.dof
            z, theta = x[:m], x[m:]
            z_dot = -alpha * v - e
            s = v - z
            Y = robot.regressor(q, v, z, z_dot) @ robot.basis.basis_to_base  # Y_base A^-1
            return -K * s + Y @ theta, np.concatenate([z_dot, -G * Y.T @ s])

    top = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    q0 = lagcons.paper_initial_positions()
    common = {"t_final": 1.5, "dt": 0.005, "progress": False}
    ref = lagcons.simulate(robots, InBasis(), top, q0, backend="per_robot", **common)
    ctrl = lagcons.DynamicFeedbackConsensus(alpha, K, gains_in_base(robots, G))
    fast = lagcons.simulate(robots, ctrl, top, q0, backend="numpy", **common)
    assert np.max(np.abs(fast.q - ref.q)) < 1e-12
    assert np.max(np.abs(fast.tau - ref.tau)) < 1e-9
    # the same gain in the structural basis is a different run
    other = lagcons.simulate(
        horizontal, lagcons.DynamicFeedbackConsensus(alpha, K, G), top, q0, **common
    )
    assert np.max(np.abs(other.tau - fast.tau)) > 0.1


def test_a_basis_that_does_not_span_the_identifiable_set_is_refused(horizontal):
    """Rows outside the identifiable set, too few rows, dependent rows, unknown names: refused."""
    robot = horizontal[0]
    alone = ParameterBasis(
        "m2", {"a": {"link2.m": 1}, "b": {"link2.Izz": 1}, "c": {"link2.mcx": 1}}
    )
    with pytest.raises(lagcons.InvalidArgumentError, match="arm0: basis 'm2': a is not a comb"):
        robot.with_basis(alone)
    two = ParameterBasis("two", {"a": {"link2.Izz": 1}, "c": {"link2.mcx": 1}})
    with pytest.raises(
        lagcons.InvalidArgumentError, match="has 2 parameters .* identifiable set has 3"
    ):
        robot.with_basis(two)
    same = ParameterBasis(
        "dep", {"a": {"link2.Izz": 1}, "b": {"link2.Izz": 2}, "c": {"link2.mcx": 1}}
    )
    with pytest.raises(lagcons.InvalidArgumentError, match="not independent.*2 of the 3"):
        robot.with_basis(same)
    typo = ParameterBasis(
        "typo", {"a": {"link2.Izzz": 1}, "b": {"link2.Izz": 1}, "c": {"link2.m": 1}}
    )
    with pytest.raises(lagcons.InvalidArgumentError, match="uses 'link2.Izzz', not a full param"):
        robot.with_basis(typo)
    with pytest.raises(lagcons.InvalidArgumentError, match="'nope' is not a known basis"):
        robot.with_basis("nope")
    with pytest.raises(lagcons.InvalidArgumentError, match="the Slotine-Li basis is that of a pl"):
        slotine_li_basis(lagcons.load_paper_fleet()[0])  # the vertical arms: 6 parameters


def test_perturbed_copies_keep_their_basis(horizontal):
    """with_parameters_scaled keeps the basis (re-checked on the scaled arm)."""
    robot = horizontal[1].with_basis("slotine_li").with_parameters_scaled(seed=3, spread=0.3)
    assert robot.basis is not None and robot.basis.name == "slotine_li"
    T = robot.basis.full_to_basis
    assert np.allclose(T @ robot.full_parameters, robot.parameters_in_basis)


def test_scenario_basis_key(scenario_file):
    """[[robots]] basis = "slotine_li" builds the basis and Gamma in it; a bad one names the key."""
    text = lagcons.shipped_scenario("paper_switching_slotine_li").read_text()
    sc = lagcons.load_scenario(scenario_file(text, "sl.toml"))
    built = sc.build()
    assert all(r.basis is not None and r.basis.name == "slotine_li" for r in built.robots)
    gamma = built.controller.gains.Gamma[0]
    assert np.allclose(gamma, built.robots[0].basis.gain_in_base(6.0))
    vertical = text.replace('plane = "horizontal"', 'plane = "vertical"')
    with pytest.raises(lagcons.ScenarioError, match=r"robots\[0\].basis.*Slotine-Li basis"):
        lagcons.load_scenario(scenario_file(vertical, "v.toml")).build()
    with pytest.raises(lagcons.ScenarioError, match="did you mean 'slotine_li'"):
        lagcons.load_scenario(scenario_file(text.replace('"slotine_li"', '"slotine"'), "t.toml"))
