"""The paper's switching: eq. (9)'s rate l2, fitted to Phi(t, t0), beside a run's measured rate."""

from __future__ import annotations

import argparse

import lagcons
from lagcons.analysis import fit_decay_bound, measured_decay_rate


def main() -> None:
    """Print, per switching seed, the predicted l2 [1/s] and a run's measured consensus rate."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=30.0, help="simulated horizon [s]")
    parser.add_argument("--seeds", type=int, default=3, help="random switching sequences")
    args = parser.parse_args()
    scenario = lagcons.load_scenario(lagcons.shipped_scenario("paper_switching"))
    scenario = scenario.with_t_final(args.t_final)
    built = scenario.build()
    for seed in range(args.seeds):
        topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=seed)
        bound = fit_decay_bound(topology, 40.0)  # Phi(t0 + lag, t0), lags up to 20 s [s]
        traj = lagcons.simulate(
            built.robots, built.controller, topology, progress=False, **built.simulate_kwargs
        )
        measured = measured_decay_rate(traj)  # slope of log max|q_i - q_j| [1/s]
        print(
            f"seed {seed}: predicted l2 = {bound.l2:.3f} 1/s (l1 = {bound.l1:.2f}), "
            f"measured decay rate = {measured:.3f} 1/s (alpha = {scenario.controller['alpha']:g})"
        )


if __name__ == "__main__":
    main()
