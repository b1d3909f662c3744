"""Median per-call cost [us] of Robot.regressor and forward_dynamics (2-link arm, UR5, kinova).

Run: python benchmarks/robot_regressor.py   (single-threaded; numbers vary with machine load)
"""

from __future__ import annotations

import timeit

import numpy as np

import lagcons
from lagcons import Robot


def median_us(call, number: int = 20000, repeat: int = 7) -> float:
    """Median over ``repeat`` runs of the mean cost of ``number`` calls, in microseconds."""
    timer = timeit.Timer(call)
    return float(np.median([timer.timeit(number) / number for _ in range(repeat)]) * 1e6)


def main() -> None:
    """Print one line per robot."""
    robots = [
        ("2-link arm 0", Robot.from_urdf(lagcons.paper_arm_paths()[0], load_geometry=False)),
        ("ur5", Robot.from_example_robot_data("ur5", load_geometry=False)),
        (
            "ur5 (full)",
            Robot.from_example_robot_data("ur5", load_geometry=False, parameterization="full"),
        ),
        ("kinova", Robot.from_example_robot_data("kinova", load_geometry=False)),
    ]
    for label, robot in robots:
        text = ", ".join(f"{name} {cost:.2f}" for name, cost in costs(robot).items())
        print(f"{label:13s} p={robot.n_parameters:3d}: {text} us")


def costs(robot: Robot) -> dict[str, float]:
    """Median cost [us] of each hot-path call at one random state."""
    q, v, zeta, zeta_dot = np.random.default_rng(0).standard_normal((4, robot.dof))
    out = np.empty((robot.dof, robot.n_parameters))
    calls = {
        "regressor": lambda: robot.regressor(q, v, zeta, zeta_dot),
        "_regressor_unchecked": lambda: robot._regressor_unchecked(q, v, zeta, zeta_dot),
        "... out=": lambda: robot._regressor_unchecked(q, v, zeta, zeta_dot, out=out),
        "forward_dynamics": lambda: robot.forward_dynamics(q, v, zeta_dot),
        "_forward_dynamics_unchecked": lambda: robot._forward_dynamics_unchecked(q, v, zeta_dot),
    }
    return {name: median_us(call) for name, call in calls.items()}


if __name__ == "__main__":
    main()
