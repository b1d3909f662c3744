"""lagcons.analysis: the transition matrix of eq. (17), the bound of eq. (9), signal norms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.linalg import expm

import lagcons
from lagcons.analysis import (
    decay_bound_excess,
    difference_matrix,
    disagreement_matrix,
    fit_decay_bound,
    long_run_decay_rate,
    measured_decay_rate,
    signal_norms,
    transition_matrix,
    transition_norms,
)

#: a directed 4-robot graph with a spanning tree and distinct Laplacian eigenvalues
#: (diagonalisable: |exp(-Omega t)| decays at exactly the smallest real part)
_G = lagcons.Digraph.from_edges(
    4, [(1, 0), (2, 1), (3, 2), (0, 3), (2, 0)], [1.0, 2.0, 3.0, 1.5, 0.7]
)


def test_omega_maps_differences():
    """E L = Omega E: the differences xi_E = E xi follow xi_E' = -Omega xi_E (eq. (17))."""
    lap = _G.laplacian
    e = difference_matrix(4)
    assert np.allclose(e @ lap, disagreement_matrix(lap) @ e, atol=1e-12)


def test_fixed_graph_phi_is_expm():
    """On a fixed graph Phi(t, t0) = expm(-Omega (t - t0))."""
    top = lagcons.FixedTopology(_G)
    omega = disagreement_matrix(_G.laplacian)
    for t0, t in ((0.0, 0.7), (0.3, 2.5), (1.0, 1.0)):
        assert np.allclose(transition_matrix(top, t, t0), expm(-omega * (t - t0)), atol=1e-13)


def test_fitted_rate_is_the_smallest_nonzero_eigenvalue():
    """On a fixed graph the fitted l2 is min Re(lambda) over the nonzero Laplacian eigenvalues."""
    eig = np.linalg.eigvals(_G.laplacian)
    expected = np.sort(eig.real)[1]
    bound = fit_decay_bound(lagcons.FixedTopology(_G), 20.0)
    assert bound.l2 == pytest.approx(expected, rel=0.03)
    assert bound.l1 >= 1.0


def test_switching_phi_composes(paper_topology):
    """Phi(t2, t0) = Phi(t2, t1) Phi(t1, t0) on the paper's switching (not at switch instants)."""
    t0, t1, t2 = 0.013, 0.777, 2.31
    phi = transition_matrix(paper_topology, t2, t0)
    assert np.allclose(
        phi, transition_matrix(paper_topology, t2, t1) @ transition_matrix(paper_topology, t1, t0)
    )


def test_paper_switching_decays(paper_topology):
    """On the paper's switching (no graph alone has a spanning tree) l2 > 0 and the bound holds."""
    bound = fit_decay_bound(paper_topology, 20.0, n_starts=6, n_lags=80)
    assert bound.l2 > 0.1
    floor = bound.envelope > np.log(1e-12)
    assert np.all(bound.envelope[floor] <= np.log(bound.l1) - bound.l2 * bound.lags[floor] + 1e-9)
    norms = transition_norms(paper_topology, 0.0, [0.0, 5.0, 10.0])
    assert norms[0] == pytest.approx(1.0) and norms[2] < norms[1] < 1.0


def test_fitted_envelope_holds_at_its_own_starts_and_not_beyond(paper_topology):
    """The fitted l1, l2 hold at the sampled t0 (excess <= 0) but denser t0 exceed them."""
    bound = fit_decay_bound(paper_topology, 20.0, n_starts=6, n_lags=80)
    assert decay_bound_excess(paper_topology, bound, n_starts=6) <= 1e-9
    assert decay_bound_excess(paper_topology, bound, n_starts=60) > 0.0


def test_long_run_rate_of_a_fixed_graph_is_its_eigenvalue():
    """On a fixed graph -log |Phi(T, 0)| / T tends to min Re(lambda) (error ~ log(cond) / T)."""
    expected = np.sort(np.linalg.eigvals(_G.laplacian).real)[1]
    top = lagcons.FixedTopology(_G)
    errors = [abs(long_run_decay_rate(top, T) - expected) for T in (10.0, 100.0, 1000.0)]
    assert errors[2] < 1e-2 * expected and errors[2] < errors[1] < errors[0]


def test_long_run_rate_does_not_underflow(paper_topology):
    """Over 2000 s (|Phi| ~ e^-1100, below the smallest double) the rate stays finite, ~0.55."""
    assert long_run_decay_rate(paper_topology, 2000.0) == pytest.approx(0.55, abs=0.03)


def test_bad_analysis_inputs(paper_topology):
    """Too few robots, t before t0 and a window longer than the horizon are refused."""
    with pytest.raises(lagcons.InvalidArgumentError, match="at least 2 robots"):
        difference_matrix(1)
    with pytest.raises(lagcons.InvalidArgumentError, match="t0 <= t"):
        transition_matrix(paper_topology, 1.0, 2.0)
    with pytest.raises(lagcons.InvalidArgumentError, match="longer than the horizon"):
        fit_decay_bound(paper_topology, 1.0, window=2.0)


@pytest.fixture(scope="module")
def short_run(fleet):
    """A 3 s run of the paper's fleet and switching (Simulation 1's controller)."""
    q0 = np.array(lagcons.paper_initial_positions())
    top = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    return lagcons.simulate(fleet, ctrl, top, q0, t_final=3.0, dt=0.005, progress=False)


def test_signal_norms_by_hand(short_run):
    """The L2 / L_inf norms of q_E, xi_E and s equal a direct per-pair computation."""
    traj = short_run
    norms = signal_norms(traj)
    n = traj.n_robots
    q_e = np.stack([traj.q[:, i] - traj.q[:, i + 1] for i in range(n - 1)], axis=1)
    xi = traj.v + 3.0 * traj.q
    xi_e = np.stack([xi[:, i] - xi[:, i + 1] for i in range(n - 1)], axis=1)
    for name, x in (("qE", q_e), ("xiE", xi_e), ("s", traj.s)):
        sq = (x**2).sum(axis=(1, 2))
        assert norms[f"{name}_L2"] == pytest.approx(np.sqrt(trapezoid(sq, traj.t)), rel=1e-12)
        assert norms[f"{name}_Linf"] == pytest.approx(np.sqrt(sq.max()), rel=1e-12)


def test_measured_rate_of_a_run(short_run):
    """The measured decay rate of a converging run is positive and finite."""
    rate = measured_decay_rate(short_run, high=0.5)
    assert np.isfinite(rate) and rate > 0
