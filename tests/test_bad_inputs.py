"""Non-real input anywhere in the API: one error naming the argument, its dtype and what is valid
(issue 10). Each module's own tests cover its other bad values."""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest

import lagcons
from lagcons._validation import plural, positive_number, real_array


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (
            lambda t: lagcons.DynamicFeedbackConsensus(3.0, 30.0 + 1j, 6.0),
            "ControllerError",
            "K cannot be read as real numbers: it is complex",
        ),
        (
            lambda t: lagcons.DynamicFeedbackConsensus(3.0, np.eye(2, dtype=bool), 6.0),
            "ControllerError",
            r"K cannot be read.*boolean",
        ),
        (
            lambda t: lagcons.DynamicFeedbackConsensus(3.0, "30", 6.0),
            "ControllerError",
            r"K = '30' is not a number",
        ),
        (
            lambda t: lagcons.DynamicFeedbackConsensus(1j, 30.0, 6.0),
            "ControllerError",
            r"alpha = 1j \(complex\) is not a real number",
        ),
        (
            lambda t: lagcons.DynamicFeedbackConsensus(3.0, 30.0, [6.0, None]),
            "ControllerError",
            r"Gamma\[1\] = None is not a number",
        ),
        (
            lambda t: lagcons.validate_delays(np.full((6, 6), 1j), t),
            "DelayError",
            "delays cannot be read as real numbers: it is complex",
        ),
        (lambda t: lagcons.validate_delays(True, t), "DelayError", "boolean"),
        (
            lambda t: lagcons.Digraph(np.ones((2, 2), dtype=complex)),
            "GraphError",
            "adjacency cannot be read.*complex",
        ),
        (lambda t: lagcons.Digraph([[False, True], [False, False]]), "GraphError", "boolean"),
        (
            lambda t: lagcons.Digraph.from_edges(3, [(0, 1)], 1j),
            "GraphError",
            "weights cannot be read.*complex",
        ),
        (
            lambda t: lagcons.Digraph.from_edges(3, [(0, 1)], "2"),
            "GraphError",
            "weights = '2' is not a number",
        ),
        (lambda t: lagcons.Digraph.from_edges(3, 5), "GraphError", "not a list of pairs"),
        (
            lambda t: lagcons.check_joint_connectivity(t, 1j),
            "InvalidArgumentError",
            r"t_end = 1j \(complex\)",
        ),
        (lambda t: t.switch_times("10"), "TopologyError", r"t_end = '10' \(str\)"),
    ],
)
def test_non_real_inputs_raise_the_module_error(paper_topology, make, error, match):
    """Complex, boolean, string and object values are refused without a numpy warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning slips through
        with pytest.raises(getattr(lagcons, error), match=match):
            make(paper_topology)


def test_real_array_accepts_real_input_of_any_real_dtype():
    """Integers, float32, Fractions and nested lists become float64; bad shapes name both."""
    assert real_array([1, 2], "x", shape=(2,)).dtype == np.float64
    assert real_array(np.float32(0.5), "x").shape == ()
    np.testing.assert_array_equal(real_array([Fraction(1, 2), 2], "x"), [0.5, 2.0])
    np.testing.assert_array_equal(real_array(3.0, "x", shape=(3,), broadcast_scalar=True), 3.0)
    with pytest.raises(lagcons.ShapeError, match=r"x has shape \(2,\), expected \(any, 3\)"):
        real_array([1.0, 2.0], "x", shape=(None, 3))


def test_positive_number_refuses_what_is_not_a_positive_real():
    """Zero, NaN, inf, booleans, strings, arrays and complex numbers are refused."""
    assert positive_number(np.float32(2.5), "x") == 2.5
    assert positive_number(0, "x", allow_zero=True) == 0.0
    for bad in (0, -1.0, float("nan"), float("inf"), True, "1", np.array([1.0]), 1j, None):
        with pytest.raises(lagcons.InvalidArgumentError, match="x = "):
            positive_number(bad, "x")


def test_plural_counts():
    """1 robot, 2 robots; irregular plurals when given."""
    assert plural(1, "robot") == "1 robot" and plural(2, "robot") == "2 robots"
    assert plural(0, "switch", "switches") == "0 switches"


def test_one_robot_summaries_are_singular():
    """Topology descriptions and graph reprs say '1 robot', '1 edge', '1 switch'."""
    one = lagcons.Digraph.from_edges(2, [(1, 0)])
    assert "1 edge:" in repr(one)
    schedule = lagcons.SwitchingTopology([one], [1.0], [0, 0])
    assert "1 graph on 2 robots, 1 switch " in schedule.describe()
    report = lagcons.check_joint_connectivity(schedule, 2.0)
    assert "1 switch," in str(report)


def test_robot_layer_odds_and_ends():
    """find_base_parameters, locked positions and n_samples refuse non-real or boolean input."""
    with pytest.raises(
        lagcons.ShapeError, match=r"samples has shape \(4, 3\), expected \(any, 2\)"
    ):
        lagcons.find_base_parameters(np.ones((4, 3)), ("a", "b"))
    with pytest.raises(lagcons.InvalidArgumentError, match="samples cannot be read.*complex"):
        lagcons.find_base_parameters(np.ones((4, 2), complex), ("a", "b"))
    arm = lagcons.paper_arm_paths()[0]
    with pytest.raises(lagcons.InvalidArgumentError, match="position True is not a number"):
        lagcons.Robot.from_urdf(arm, locked_joints={"joint2": True}, load_geometry=False)
    robot = lagcons.Robot.from_urdf(arm, load_geometry=False)
    with pytest.raises(lagcons.InvalidArgumentError, match="n_samples=True"):
        robot.mass_matrix_min_eigenvalue(n_samples=True)
