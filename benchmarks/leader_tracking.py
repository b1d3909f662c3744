"""What each joint-space law does with a leader: tracking errors over time against a leader at
rest, at constant velocity and accelerating (a sine), on the paper's fleet and switching.

Run: python benchmarks/leader_tracking.py [--t-final T] [--dt DT] [--check-step]

The paper's six 2-link arms (its form: horizontal, 3 parameters, estimates from 0), the
paper's random switching among its three graphs every 50 ms, the leader (vertex 6) heard by
robots 0 and 3 in every graph, no delay. The laws: the paper's dynamic feedback
(alpha 3, K 30, Gamma 6), the static Slotine-Li design (the same gains; its step is capped
at 1 ms, which it needs), PD (Kp 90, Kd 30; the arms are horizontal, so no gravity to
compensate) and Mei, Ren and Ma's DistributedTracking (the same alpha, K, Gamma; beta 2,
boundary layer 0.01 rad/s). The table gives max_i |q_i - q_0| [rad] at each mark;
``--check-step`` reruns every case at dt / 2 and prints how far the errors moved.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import lagcons  # noqa: E402
from lagcons.motions import ConstantVelocity, Hold, Sine  # noqa: E402

MARKS = (5.0, 10.0, 20.0, 30.0, 40.0)
LEADERS = {
    "at rest": Hold([0.3, -0.2]),
    "constant velocity (0.1, -0.05) rad/s": ConstantVelocity([0.3, -0.2], [0.1, -0.05]),
    "sine (0.3, 0.2) rad, 6 s": Sine([0.3, -0.2], [0.3, 0.2], 6.0),
}


def laws() -> dict[str, tuple[Any, float]]:
    """Each law and the largest step it runs at [s]."""
    return {
        "paper (dynamic feedback)": (lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0), 1.0),
        "static feedback": (lagcons.StaticFeedbackConsensus(3.0, 30.0, 6.0), 0.001),
        "PD": (lagcons.PDConsensus(90.0, 30.0), 1.0),
        "DistributedTracking": (
            lagcons.DistributedTracking(3.0, 30.0, 6.0, beta=2.0, boundary_layer=0.01),
            1.0,
        ),
    }


def run(law: Any, motion: Any, t_final: float, dt: float) -> lagcons.Trajectory:
    fleet = lagcons.load_paper_fleet(plane="horizontal")
    topo = lagcons.with_leader(
        lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0), receivers=[0, 3]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lagcons.AssumptionWarning)  # directed, switching
        return lagcons.simulate(
            fleet,
            law,
            topo,
            lagcons.paper_initial_positions(),
            t_final=t_final,
            dt=dt,
            leader=lagcons.Leader(motion),
            record_every=max(1, round(0.05 / dt)),
            progress=False,
        )


def at(traj: lagcons.Trajectory, marks: tuple[float, ...]) -> np.ndarray:
    err = traj.tracking_error()
    assert err is not None
    return np.array([err[max(int(np.searchsorted(traj.t, m, side="right")) - 1, 0)] for m in marks])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--t-final", type=float, default=40.0)
    parser.add_argument("--dt", type=float, default=0.002)
    parser.add_argument("--check-step", action="store_true", help="rerun at dt / 2")
    args = parser.parse_args()
    marks = tuple(m for m in MARKS if m <= args.t_final)
    head = " | ".join(f"t = {m:g} s" for m in marks)
    for name, motion in LEADERS.items():
        print(f"\nleader {name}: max_i |q_i - q_0| [rad]")
        print(f"| law | dt [ms] | {head} | moved at dt/2 | wall [s] |")
        print("|---" * (len(marks) + 4) + "|")
        for law_name, (law, cap) in laws().items():
            dt = min(args.dt, cap)
            t0 = time.perf_counter()
            err = at(run(law, motion, args.t_final, dt), marks)
            wall = time.perf_counter() - t0
            moved = "-"
            if args.check_step:
                half = at(run(law, motion, args.t_final, dt / 2), marks)
                moved = f"{np.abs(half - err).max():.1e}"
            cells = " | ".join(f"{e:.2e}" for e in err)
            print(f"| {law_name} | {1e3 * dt:g} | {cells} | {moved} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
