"""Export time and page size of the paper-sized playback pages (prints a table).

Both fleets are real ``lagcons.simulate`` runs of 20 s, shown at 50 fps:
the paper's six 2-link arms with its gains under random switching of its
three graphs, and six UR arms (UR3/UR5/UR10 x 2) on two alternating rings.
The UR run uses small gains (K = 1) so that a 1 ms RK4 step is stable for
UR10's light wrist (at K = 10 it would need ~0.1 ms); its simulation time is
printed too, but is not what the table measures.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

import lagcons  # noqa: E402
from lagcons.viz.playback import export_html  # noqa: E402

DURATION = 20.0  # [s]
FPS = 50.0  # [1/s]


def two_link_run() -> tuple[lagcons.Trajectory, list[lagcons.Robot]]:
    """The paper's six arms, gains and graphs; the graph is redrawn every 0.05 s."""
    robots = lagcons.load_paper_fleet()
    q0 = np.random.default_rng(0).uniform(-2.0, 2.0, (6, 2))  # [rad]
    topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    traj = lagcons.simulate(
        robots, ctrl, topology, q0, t_final=DURATION, dt=0.005, record_every=4, progress=False
    )
    return traj, robots


def ur_run() -> tuple[lagcons.Trajectory, list[lagcons.Robot]]:
    """UR3, UR5, UR10, twice; two rings of opposite direction alternate every 0.5 s."""
    robots = [
        lagcons.Robot.from_example_robot_data(k) for _ in range(2) for k in ("ur3", "ur5", "ur10")
    ]
    n = len(robots)
    rings = [
        lagcons.Digraph.from_edges(n, [(i, (i + 1) % n) for i in range(n)]),
        lagcons.Digraph.from_edges(n, [((i + 1) % n, i) for i in range(n)]),
    ]
    topology = lagcons.RandomSwitching(rings, period=0.5, seed=0)
    q0 = np.random.default_rng(0).uniform(-0.8, 0.8, (n, 6))  # [rad]
    ctrl = lagcons.DynamicFeedbackConsensus(alpha=1.0, K=1.0, Gamma=0.5)
    traj = lagcons.simulate(
        robots, ctrl, topology, q0, t_final=DURATION, dt=0.001, record_every=20, progress=False
    )
    return traj, robots


def main() -> None:
    header = ("fleet", "duration", "fps", "sim [s]", "export [s]", "page [MB]")
    print("{:<22} {:>9} {:>5} {:>8} {:>11} {:>10}".format(*header))
    with tempfile.TemporaryDirectory() as tmp:
        for label, run in (("6 x 2-link", two_link_run), ("6 x UR (3/5/10 x 2)", ur_run)):
            start = time.perf_counter()
            traj, robots = run()
            simulated = time.perf_counter() - start
            start = time.perf_counter()
            page = export_html(traj, robots, Path(tmp) / "p.html", fps=FPS)
            elapsed = time.perf_counter() - start
            size = page.stat().st_size / 1e6
            print(
                f"{label:<22} {f'{DURATION:g} s':>9} {FPS:>5g} {simulated:>8.1f} {elapsed:>11.2f}"
                f" {size:>10.2f}"
            )


if __name__ == "__main__":
    main()
