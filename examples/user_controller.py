"""Your own consensus law on lagcons's network: PD with exact gravity, written in a few lines,
robot by robot and for the whole fleet.

Per robot, a law is a subclass of ``lagcons.Controller`` with five methods: the
length of the signal it sends, the size of its own state, that state at t = 0,
the signal, and the law (torque and state rate) given the disagreement
e_i = sum_j w_ij(t) [y_i(t) - y_j(t - T_ij)] that the simulator computes. For the
whole fleet at once (a handful of numpy calls per RK4 stage instead of one per robot),
it is a subclass of ``lagcons.FleetController`` whose methods take (n, m) arrays and the
fleet's batched physics. The same switching graphs, delays, RK4, checks and recording
then work for either.

Run: python examples/user_controller.py [--t-final T]
"""

from __future__ import annotations

import argparse

import numpy as np

import lagcons


class GravityPD(lagcons.Controller):
    """tau_i = g_i(q_i) - Kd v_i - Kp e_i, with y_i = q_i: PD consensus, exact gravity."""

    kind = "gravity_pd"

    def __init__(self, kp: float, kd: float) -> None:
        self.kp, self.kd = kp, kd

    def signal_size(self, robot: lagcons.Robot) -> int:
        return robot.dof  # y_i = q_i

    def state_size(self, robot: lagcons.Robot) -> int:
        return 0  # no controller state

    def initial_state(self, i, robot, q0, v0):
        return np.zeros(0)

    def signal(self, i, robot, q, v, x):
        return q

    def control(self, i, robot, t, q, v, x, e):
        tau = robot.gravity_torque(q) - self.kd * v - self.kp * e  # [N m]
        return tau, np.zeros(0)

    def stiffness(self, i, robot):
        return self.kd  # the velocity gain, for the RK4 step-size check


class FleetGravityPD(lagcons.FleetController):
    """The same law for the whole fleet: q, v, e are (n, m), fleet.gravity one call."""

    kind = "gravity_pd"

    def __init__(self, kp: float, kd: float) -> None:
        self.kp, self.kd = kp, kd

    def signal_size(self, fleet):
        return fleet.m  # y_i = q_i

    def signal(self, fleet, t, q, v, x):
        return q

    def control(self, fleet, t, q, v, x, e):
        return fleet.gravity(q) - self.kd * v - self.kp * e, {}  # [N m], no state

    def stiffness(self, fleet):
        return np.full(fleet.n, self.kd)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=20.0, help="horizon [s]")
    args = parser.parse_args()

    fleet = lagcons.load_paper_fleet()  # six 2-link arms, gravity in their plane
    graph = lagcons.union(lagcons.paper_graphs())  # the paper's union: strongly connected
    undirected = lagcons.Digraph(np.maximum(graph.adjacency, graph.adjacency.T))
    q0 = lagcons.paper_initial_positions()
    run = {}
    for name, controller in (
        ("GravityPD (yours)", GravityPD(kp=90.0, kd=30.0)),
        ("FleetGravityPD (yours)", FleetGravityPD(kp=90.0, kd=30.0)),
        ("PDConsensus, exact gravity", lagcons.PDConsensus(90.0, 30.0, gravity_model=fleet)),
        ("paper's dynamic feedback", lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)),
    ):
        run[name] = lagcons.simulate(
            fleet, controller, undirected, q0, t_final=args.t_final, dt=0.005, progress=False
        )
    same = np.abs(run["GravityPD (yours)"].q - run["PDConsensus, exact gravity"].q).max()
    forms = np.abs(run["GravityPD (yours)"].q - run["FleetGravityPD (yours)"].q).max()
    print(f"fixed undirected graph (the paper graphs' union made symmetric), {args.t_final:g} s:")
    for name, traj in run.items():
        ttc = traj.time_to_consensus(1e-3)
        reached = "not reached" if ttc is None else f"{ttc:.2f} s"
        err = traj.consensus_error()[-1]
        print(
            f"  {name:28s} {traj.settings['backend']:>9s}: final error {err:.2e} rad, "
            f"below 1e-3 from {reached}, consensus value {np.round(traj.consensus_value(), 4)}"
        )
    print(f"your controller vs lagcons.PDConsensus: max |q difference| = {same:.1e} rad")
    print(f"your two forms (per robot, fleet): max |q difference| = {forms:.1e} rad")


if __name__ == "__main__":
    main()
