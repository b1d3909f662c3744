"""The paper's switching: eq. (9)'s l1, l2 fitted to Phi(t, t0), how far denser start times
exceed that fit, Phi's measured long-run rate, and a run's measured consensus rate.

Fitted is not predicted (lagcons.analysis): the fit describes the sampled start times of one
switching sequence over a finite horizon; for i.i.d. switching among graphs none of which has a
spanning tree no (l1, l2) holds uniformly on an infinite horizon.
"""

from __future__ import annotations

import argparse

import lagcons
from lagcons.analysis import (
    decay_bound_excess,
    fit_decay_bound,
    long_run_decay_rate,
    measured_decay_rate,
)


def main() -> None:
    """Print, per switching seed, the fitted l2 [1/s], its excess, Phi's long-run rate and the
    run's measured consensus rate."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--t-final", type=float, default=30.0, help="simulated horizon [s]")
    parser.add_argument("--seeds", type=int, default=3, help="random switching sequences")
    parser.add_argument(
        "--dense", type=int, default=200, help="start times at which the fitted envelope is checked"
    )
    parser.add_argument(
        "--long-run", type=float, default=400.0, help="horizon of Phi's long-run rate [s]"
    )
    args = parser.parse_args()
    scenario = lagcons.load_scenario(lagcons.shipped_scenario("paper_switching"))
    scenario = scenario.with_t_final(args.t_final)
    built = scenario.build()
    for seed in range(args.seeds):
        topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=seed)
        bound = fit_decay_bound(topology, 40.0)  # 20 t0 in [0, 20] s, lags up to 20 s
        excess = decay_bound_excess(topology, bound, n_starts=args.dense)
        long_run = long_run_decay_rate(topology, args.long_run)
        traj = lagcons.simulate(
            built.robots, built.controller, topology, progress=False, **built.simulate_kwargs
        )
        measured = measured_decay_rate(traj)  # slope of log max|q_i - q_j| [1/s]
        print(
            f"seed {seed}: fitted l2 = {bound.l2:.3f} 1/s (l1 = {bound.l1:.2f}; exceeded by "
            f"{100 * excess:.1f} % at {args.dense} start times), Phi's long-run rate over "
            f"{args.long_run:g} s = {long_run:.3f} 1/s, a run's measured consensus rate = "
            f"{measured:.3f} 1/s (alpha = {scenario.controller['alpha']:g})"
        )


if __name__ == "__main__":
    main()
