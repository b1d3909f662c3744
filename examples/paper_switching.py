"""The paper's Simulation 1 via the Python API: six 2-link arms, random switching every 50 ms."""

from __future__ import annotations

import argparse
from pathlib import Path

import lagcons

PAPER_Q0 = lagcons.paper_initial_positions()  # q_i(0) [rad]; the paper's robot k is k - 1


def run(t_final: float, delays: float | None = None) -> lagcons.Trajectory:
    """Simulate the paper's fleet for ``t_final`` [s], with an optional delay [s] on every edge."""
    fleet = lagcons.load_paper_fleet(plane="horizontal")  # the paper's form: 3 parameters per arm
    controller = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)  # 50 ms
    print(lagcons.check_joint_connectivity(topology, t_final))
    return lagcons.simulate(
        fleet, controller, topology, PAPER_Q0, t_final=t_final, dt=0.005, delays=delays
    )


def report(traj: lagcons.Trajectory, out: Path | None) -> None:
    """Print the summary table; with ``out``, write the figures there."""
    print(lagcons.format_summary(lagcons.summarize(traj)))
    if out is not None:
        from lagcons.viz.plots import save_run_figures

        out.mkdir(parents=True, exist_ok=True)
        for path in save_run_figures(traj, out):
            print("wrote", path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=20.0, help="horizon [s] (paper: 20)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the figures")
    args = parser.parse_args()
    report(run(args.t_final), args.out)


if __name__ == "__main__":
    main()
