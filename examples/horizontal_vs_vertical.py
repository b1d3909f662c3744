"""The paper's fleet with gravity in its plane of motion (vertical arms) and along the joint axes
(horizontal arms): both reach consensus; where each settles."""

from __future__ import annotations

import argparse
import dataclasses

import lagcons

CASES = {"vertical": (0.0, 0.0, -9.81), "horizontal": (0.0, -9.81, 0.0)}  # [m/s^2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=20.0, help="horizon [s]")
    args = parser.parse_args()
    base = lagcons.load_scenario(lagcons.shipped_scenario("paper_switching_gravity"))
    for label, gravity in CASES.items():
        scenario = dataclasses.replace(base.with_t_final(args.t_final), gravity=gravity)
        built = scenario.build()
        traj = lagcons.simulate(
            built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
        )
        s = lagcons.summarize(traj)
        value = ", ".join(f"{x:+.4f}" for x in s["consensus_value"])
        ttc = s["time_to_1e-3"]
        print(
            f"{label:10s} gravity {gravity}: settles at q = [{value}] rad, "
            f"error {s['final_consensus_error']:.2e} rad, below 1e-3 from "
            f"{'never' if ttc is None else f'{ttc:.2f} s'}, "
            f"{built.robots[0].n_parameters} parameters per arm, "
            f"peak torque {max(s['peak_torque']):.1f} N m"
        )


if __name__ == "__main__":
    main()
