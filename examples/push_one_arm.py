"""Push robot 0 for one second: the others follow it; where does the fleet settle?

On a fixed graph sum_i gamma_i (z_i + alpha q_i) is conserved whatever the
external torque (gamma^T L = 0), so the fleet settles at the gamma-weighted
mean of q_i(0) push or no push; under switching the invariant does not hold
and the push can shift the final value. This script measures both.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

import lagcons

HERE = Path(__file__).resolve().parent


def simulate(scenario: lagcons.Scenario) -> lagcons.Trajectory:
    built = scenario.build()
    return lagcons.simulate(
        built.robots, built.controller, built.topology, progress=False, **built.simulate_kwargs
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--t-final", type=float, default=None, help="horizon [s] (file: 20)")
    args = parser.parse_args()
    pushed = lagcons.load_scenario(HERE / "push_one_arm.toml")
    if args.t_final is not None:
        pushed = pushed.with_t_final(args.t_final)
    push = pushed.pushes[0]
    calm = dataclasses.replace(pushed, pushes=())
    switching = dict(kind="random", graphs=lagcons.paper_graphs(), topology_options={"seed": 0})

    fixed_p, fixed_c = simulate(pushed), simulate(calm)
    gamma = pushed.graphs[0].left_eigenvector()
    q0 = fixed_c.q[0]
    predicted = gamma @ q0 / gamma.sum()  # z(0) = 0
    during = (fixed_p.t >= push.start) & (fixed_p.t <= push.stop)
    others = [i for i in range(fixed_p.n_robots) if i != push.robot]
    if during.any():
        moved = np.abs(fixed_p.q[during] - fixed_c.q[during])[:, others].max()
        pushed_moved = np.abs(fixed_p.q[during] - fixed_c.q[during])[:, push.robot].max()
        print(
            f"during the push ({push.start:g}-{push.stop:g} s, {list(push.torque)} N m on robot "
            f"{push.robot}): robot {push.robot} is displaced by up to {pushed_moved:.3f} rad, "
            f"the others by up to {moved:.3f} rad"
        )
    print(f"fixed graph, invariant's prediction  q* = {np.round(predicted, 5)} rad")
    print(f"fixed graph, no push: final mean     q  = {np.round(fixed_c.q[-1].mean(0), 5)} rad")
    print(f"fixed graph, push:    final mean     q  = {np.round(fixed_p.q[-1].mean(0), 5)} rad")
    print(f"  final consensus error with push: {fixed_p.consensus_error()[-1]:.2e} rad")
    sw_p = simulate(dataclasses.replace(pushed, **switching))
    sw_c = simulate(dataclasses.replace(calm, **switching))
    shift = sw_p.q[-1].mean(0) - sw_c.q[-1].mean(0)
    print(
        f"random switching (paper graphs): the push shifts the final mean by "
        f"{np.round(shift, 5)} rad (final errors {sw_p.consensus_error()[-1]:.1e}, "
        f"{sw_c.consensus_error()[-1]:.1e} rad)"
    )


if __name__ == "__main__":
    main()
