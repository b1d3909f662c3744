"""The paper's two simulations: consensus error at 10, 20, 40 s, consensus value, wall times.

Both forms: the paper's (horizontal arms, 3 parameters; the shipped
``paper_switching*.toml``) and the gravity variant (vertical arms, 6;
``paper_switching*_gravity.toml``); the paper's form in both bases of Gamma = 6 I_3
(lagcons's structural base parameters, and the textbook Slotine-Li [a1, a2, a3] of
``paper_switching*_slotine_li.toml``), each with its step-doubling estimate
(max |q(dt) - q(dt/2)|) and peak torque.

Run: python benchmarks/paper_consensus.py   (about a minute on 2 cores)
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import lagcons

PAPER_Q0 = lagcons.paper_initial_positions()


def run(
    delays: float | None,
    t_final: float,
    dt: float,
    plane: str = "horizontal",
    basis: str | None = None,
    check: bool = False,
) -> tuple[lagcons.Trajectory, float, float | None]:
    """One simulation of the paper fleet in form ``plane``, Gamma = 6 I in ``basis``: the
    trajectory, the wall time [s] and (``check``) max |q(dt) - q(dt/2)| [rad]."""
    from lagcons.models.basis import gains_in_base
    from lagcons.sim.step_check import check_step

    fleet = [r.with_basis(basis) for r in lagcons.load_paper_fleet(plane=plane)]  # type: ignore[arg-type]
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=gains_in_base(fleet, 6.0))
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    t0 = time.perf_counter()
    traj = lagcons.simulate(
        fleet, ctrl, topo, PAPER_Q0, t_final=t_final, dt=dt, delays=delays, progress=False
    )
    wall = time.perf_counter() - t0
    if not check:
        return traj, wall, None
    step = check_step(
        fleet, ctrl, topo, PAPER_Q0, t_final=t_final, dt=dt, delays=delays, trajectory=traj
    )
    return traj, wall, step.max_q_difference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=40.0, help="horizon [s] (default 40)")
    args = parser.parse_args()
    print(f"lagcons {lagcons.__version__}, {os.cpu_count()} cores")
    print(
        f"{'case (dt = 5 ms)':<46} {'err@10s':>9} {'err@20s':>9} {'err@40s':>9} "
        f"{'|v|@end':>9} {'peak':>6} {'dq(dt/2)':>9}  value"
    )
    cases = [
        (f"{form}: {name}", delays, plane, basis)
        for form, plane, basis in (
            ("paper, structural basis", "horizontal", None),
            ("paper, Slotine-Li basis", "horizontal", "slotine_li"),
            ("gravity", "vertical", None),
        )
        for name, delays in (("switching", None), ("switching + 1 s delay", 1.0))
    ]
    for name, delays, plane, basis in cases:
        traj, _, dq = run(delays, args.t_final, 0.005, plane, basis, check=True)
        err = traj.consensus_error()
        at = [err[np.searchsorted(traj.t, s)] if s <= traj.t[-1] else np.nan for s in (10, 20, 40)]
        print(
            f"{name:<46} {at[0]:9.2e} {at[1]:9.2e} {at[2]:9.2e} {traj.velocity_norm()[-1]:9.2e}"
            f" {np.abs(traj.tau).max():6.2f} {dq:9.1e}"
            f"  {np.array2string(traj.consensus_value(), precision=4)}"
        )
    print("\nwall time of a 20 s run (6 paper-form arms, random switching every 50 ms):")
    for dt in (0.005, 0.001):
        for name, delays in (("no delay", None), ("1 s delay", 1.0)):
            _, wall, _ = run(delays, 20.0, dt)
            print(
                f"  dt = {dt * 1e3:.0f} ms, {name:<9}: {wall:6.2f} s "
                f"({20.0 / wall:5.1f}x real time)"
            )


if __name__ == "__main__":
    main()
