"""Six UR arms (UR3, UR5, UR10 and perturbed copies) reach consensus under random switching."""

from __future__ import annotations

import argparse
from pathlib import Path

import lagcons

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=None, help="horizon [s] (file: 30)")
    parser.add_argument("--out", type=Path, default=HERE / "out" / "ur_fleet", help="outputs")
    parser.add_argument("--html", action="store_true", help="also write playback.html")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    scenario = lagcons.load_scenario(HERE / "ur_fleet.toml")
    if args.t_final is not None:
        scenario = scenario.with_t_final(args.t_final)
    built = scenario.build()
    gains = built.controller.bind(
        [r.dof for r in built.robots], [r.n_parameters for r in built.robots]
    )
    limits = lagcons.stability_step_limit(built.robots, gains)  # [s], one per robot
    print(f"RK4 step limit per robot [ms]: {', '.join(f'{1e3 * h:.2f}' for h in limits)}")
    print(f"dt = {1e3 * scenario.dt:.2f} ms ({scenario.dt / limits.min():.0%} of the smallest)")
    lagcons.run_scenario(scenario, args.out, html=args.html, quiet=args.quiet)


if __name__ == "__main__":
    main()
