"""The delay history: Hermite accuracy, one-sided derivatives, bounded memory."""

import numpy as np

from lagcons.loops.history import SignalHistory


def _filled(h, t_end, f, df, n=2, m=3):
    hist = SignalHistory(n, m, max_delay=10.0)
    hist.start(f(0.0))
    for t in np.arange(0.0, t_end + h / 2, h):
        hist.push(t, f(t), df(t), df(t))
    return hist


def _signal(t):
    return np.sin(np.array([[1.0, 2.0, 3.0], [0.5, 1.5, 2.5]]) * t)


def _signal_dot(t):
    w = np.array([[1.0, 2.0, 3.0], [0.5, 1.5, 2.5]])
    return w * np.cos(w * t)


def test_hermite_interpolation_is_fourth_order():
    """Interpolating a smooth signal: the error falls ~16x when the spacing halves."""
    errs = []
    for h in (0.1, 0.05, 0.025):
        hist = _filled(h, 2.0, _signal, _signal_dot)
        tau = np.linspace(0.3, 1.9, 97)
        src = np.arange(97) % 2
        got = hist.at_edges(tau, src)
        want = np.array([_signal(t)[s] for t, s in zip(tau, src)])
        errs.append(np.abs(got - want).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 13) and np.all(ratios < 19), ratios


def test_before_zero_is_the_initial_value_or_the_given_history():
    """Queries before t = 0 give xi(0) by default, or phi(t) when given."""
    hist = _filled(0.1, 1.0, _signal, _signal_dot)
    np.testing.assert_array_equal(hist.at_edges(np.array([-0.5]), np.array([1])), [_signal(0)[1]])
    phi = SignalHistory(2, 3, 1.0, initial_history=lambda t: np.full((2, 3), t))
    phi.start(np.zeros((2, 3)))
    phi.push(0.0, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_allclose(phi.at_edges(np.array([-0.25]), np.array([0])), [[-0.25] * 3])


def test_left_and_right_derivatives_used_on_their_sides():
    """At a kink the interval before uses the left derivative, the interval after the right one."""
    hist = SignalHistory(1, 1, 10.0)
    hist.start(np.zeros((1, 1)))
    one = np.ones((1, 1))
    hist.push(0.0, 0 * one, one, one)  # xi = t on [0, 1]
    hist.push(1.0, one, one, -one)  # then xi = 2 - t on [1, 2]
    hist.push(2.0, 0 * one, -one, -one)
    got = hist.at_edges(np.array([0.5, 1.5]), np.array([0, 0]))
    np.testing.assert_allclose(got[:, 0], [0.5, 0.5], atol=1e-15)


def test_memory_is_bounded_by_the_largest_delay():
    """Pushing 20,000 samples with a 0.1 s delay at 1 ms spacing holds a few hundred at most."""
    hist = SignalHistory(3, 2, max_delay=0.1)
    x = np.zeros((3, 2))
    hist.start(x)
    for k in range(20000):
        hist.push(k * 1e-3, x, x, x)
    assert hist.count <= 512
    assert hist.nbytes <= 3 * 512 * 3 * 2 * 8
    # the oldest sample still covers t - max_delay
    assert hist._times[0] <= 19.999 - 0.1
