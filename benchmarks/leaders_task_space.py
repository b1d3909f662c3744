"""Per-step cost of the laws of issue 21 (leaders, tracking, task space), numpy-only for now,
against the compiled paper law on the same fleet.

Run: python benchmarks/leaders_task_space.py [--quick]

Each case simulates N and 2N RK4 steps (recording one sample in 50), the fastest of three
runs each; the table gives (T(2N) - T(N)) / N, the wall time per RK4 step [ms] without the
set-up, and its ratio to the
compiled paper law (``DynamicFeedbackConsensus`` without a leader) on the same robots.
The fleets: the paper's six 2-link arms (with a tip frame for the task laws; the paper's
random switching, with the leader heard by robots 0 and 3) and the example's mixed fleet
(2 UR5, 2 panda, 2 planar arms; ``examples/task_space_formation.toml``). Numbers vary with
the machine's load: run it alone.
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
from lagcons.motions import Circle, Sine  # noqa: E402


def per_step(
    robots: Any, law: Any, topology: Any, q0: Any, steps: int, dt: float, **kw: Any
) -> float:
    """Wall time per RK4 step [ms]: (T(2 steps) - T(steps)) / steps, each T the fastest of
    three runs, so the set-up (loading, the first stage, the recorder) cancels out."""

    def fastest(n: int) -> float:
        best = float("inf")
        for _ in range(3):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", lagcons.AssumptionWarning)
                t0 = time.perf_counter()
                lagcons.simulate(
                    robots,
                    law,
                    topology,
                    q0,
                    t_final=n * dt,
                    dt=dt,
                    record_every=50,
                    progress=False,
                    **kw,
                )
                best = min(best, time.perf_counter() - t0)
        return best

    return 1e3 * (fastest(2 * steps) - fastest(steps)) / steps


def paper_cases(steps: int) -> list[tuple[str, float, str]]:
    """The six paper arms: the compiled paper law, then each law of issue 21 on numpy."""
    arms = [
        r.with_frame("tip", "link2", [1.0, 0, 0])
        for r in lagcons.load_paper_fleet(plane="horizontal")
    ]
    switching = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    led = lagcons.with_leader(switching, receivers=[0, 3])
    q0 = lagcons.paper_initial_positions()
    joint = lagcons.Leader(Sine([0.3, -0.2], [0.3, 0.2], 8.0))
    task = lagcons.Leader(Circle([1.2, 0.9, 0.4], 0.1, 8.0))
    dt = 0.002
    paper = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    rows = [
        ("paper law, no leader", per_step(arms, paper, switching, q0, steps, dt), "compiled"),
        (
            "paper law, no leader",
            per_step(arms, paper, switching, q0, steps, dt, backend="numpy"),
            "numpy",
        ),
        ("paper law + leader", per_step(arms, paper, led, q0, steps, dt, leader=joint), "numpy"),
        (
            "DistributedTracking + leader",
            per_step(
                arms,
                lagcons.DistributedTracking(3.0, 30.0, 6.0, beta=2.0, boundary_layer=0.01),
                led,
                q0,
                steps,
                dt,
                leader=joint,
            ),
            "numpy",
        ),
        (
            "TaskSpaceDynamicFeedback + leader",
            per_step(
                arms,
                lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip"),
                led,
                q0,
                steps,
                dt,
                leader=task,
            ),
            "numpy",
        ),
        (
            "TaskSpaceTracking + leader",
            per_step(
                arms,
                lagcons.TaskSpaceTracking(3.0, 30.0, 6.0, "tip", beta=0.5, boundary_layer=0.01),
                led,
                q0,
                steps,
                dt,
                leader=task,
            ),
            "numpy",
        ),
        (
            "TaskSpacePD + leader",
            per_step(arms, lagcons.TaskSpacePD(50.0, 10.0, "tip"), led, q0, steps, dt, leader=task),
            "numpy",
        ),
    ]
    return rows


def mixed_cases(steps: int) -> list[tuple[str, float, str]]:
    """The example's 2 UR5 + 2 panda + 2 planar arms: the three task laws (numpy), beside the
    compiled paper law on 6 UR5 (the mixed fleet has no joint-space law to compare with)."""
    built = lagcons.load_scenario(ROOT / "examples" / "task_space_formation.toml").build()
    kw = dict(built.simulate_kwargs)
    q0 = kw.pop("q0")
    for key in ("t_final", "dt", "record_every", "step_check", "external_torque"):
        kw.pop(key, None)
    dt = 0.002
    law = built.controller
    frames, offsets = law.frames, law.offsets
    ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False, armature=0.05)
    ring = lagcons.Digraph.from_edges(6, [(i, (i + 1) % 6) for i in range(6)])
    q_ur5 = np.tile([0.0, -1.3, 1.6, -1.9, -1.57, 0.0], (6, 1))
    paper = lagcons.DynamicFeedbackConsensus(2.0, 10.0, 1.0)
    rows = [
        (
            "paper law on 6 UR5, no leader",
            per_step([ur5] * 6, paper, ring, q_ur5, steps, dt),
            "compiled",
        ),
        (
            "TaskSpaceTracking (the example)",
            per_step(built.robots, law, built.topology, q0, steps, dt, **kw),
            "numpy",
        ),
        (
            "TaskSpaceDynamicFeedback",
            per_step(
                built.robots,
                lagcons.TaskSpaceDynamicFeedback(
                    2.0, law.K, 1.0, frames, offsets=offsets, theta_hat0="nominal"
                ),
                built.topology,
                q0,
                steps,
                dt,
                **kw,
            ),
            "numpy",
        ),
        (
            "TaskSpacePD",
            per_step(
                built.robots,
                lagcons.TaskSpacePD(200.0, 10.0, frames, offsets=offsets),
                built.topology,
                q0,
                steps,
                dt,
                **kw,
            ),
            "numpy",
        ),
        (
            "TaskSpaceTracking (the example)",
            per_step(
                built.robots, law, built.topology, q0, steps // 4, dt, backend="per_robot", **kw
            ),
            "per_robot",
        ),
    ]
    return rows


def show(title: str, rows: list[tuple[str, float, str]]) -> None:
    base = rows[0][1]
    print(f"\n{title}")
    print("| case | backend | per RK4 step [ms] | vs compiled paper law |")
    print("|---|---|---|---|")
    for name, ms, backend in rows:
        print(f"| {name} | {backend} | {ms:.3f} | {ms / base:.1f}x |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = parser.parse_args()
    steps = 100 if args.quick else 1000
    show(
        "six paper arms (dt 2 ms, paper switching, leader heard by robots 0 and 3)",
        paper_cases(steps),
    )
    show(
        "the example's mixed fleet (2 UR5, 2 panda, 2 planar arms; 0.2 s delays)",
        mixed_cases(steps),
    )


if __name__ == "__main__":
    main()
