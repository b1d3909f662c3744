"""Simulator performance (issue 7): paper run, scaling, Pinocchio-call floor, memory, delays.

Run: python benchmarks/simulator_performance.py [--quick] [--only paper,scaling,memory,delay]
Each case runs in its own subprocess (peak RSS from resource.getrusage). Numbers vary with
machine load; run it alone on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import lagcons  # noqa: E402

PAPER_Q0 = lagcons.paper_initial_positions()


def ring_with_chords(n: int, seed: int) -> lagcons.Digraph:
    """A directed ring plus n // 3 random chords (bounded degree)."""
    rng = np.random.default_rng(seed)
    edges = {(i, (i + 1) % n) for i in range(n)}
    while len(edges) < n + n // 3:
        i, j = (int(a) for a in rng.integers(0, n, 2))
        if i != j:
            edges.add((i, j))
    return lagcons.Digraph.from_edges(n, sorted(edges))


def fleet(kind: str, n: int) -> list[lagcons.Robot]:
    """n UR5 arms (nominal and perturbed copies) or n of the six paper arms, cycled."""
    if kind == "ur5":
        ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
        return [ur5] * n
    arms = lagcons.load_paper_fleet()
    return [arms[i % 6] for i in range(n)]


def floor_per_step(robots: list[lagcons.Robot], repeats: int = 5) -> float:
    """Time [s] of the Pinocchio calls one RK4 step makes (4 stages x n robots x two
    regressor calls and one aba), from Python, preallocated inputs, best of ``repeats``."""
    import pinocchio as pin

    m = robots[0].dof
    rng = np.random.default_rng(1)
    args = [
        (r.model, r.data, r._model0, r._data0, *rng.standard_normal((4, m)) * 0.3, np.zeros(m))
        for r in robots
    ]
    reg, aba = pin.computeJointTorqueRegressor, pin.aba
    loops = max(3, 2000 // len(robots))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(loops):
            for _stage in range(4):
                for M, D, M0, D0, q, a, b, c, z in args:
                    reg(M, D, q, a, b)
                    reg(M0, D0, q, c, z)
                    aba(M, D, q, a, b)
        best = min(best, (time.perf_counter() - t0) / loops)
    return best


def run_case(spec: dict) -> dict:
    """One simulation; returns wall time, steps, floor and peak RSS."""
    kind, n, dt, t_final = spec["kind"], spec["n"], spec["dt"], spec["t_final"]
    robots = fleet(kind, n)
    if kind == "paper":
        topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
        q0 = PAPER_Q0
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=3.0, K=30.0, Gamma=6.0)
    else:
        graphs = [ring_with_chords(n, 1), ring_with_chords(n, 2)]
        topo = lagcons.RandomSwitching(graphs, period=0.05, seed=0)
        q0 = np.random.default_rng(0).uniform(-1, 1, (n, robots[0].dof))
        gains = (2.0, 20.0, 2.0) if kind == "ur5" else (3.0, 30.0, 6.0)
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=gains[0], K=gains[1], Gamma=gains[2])
    walls, cpus = [], []
    for _ in range(int(spec.get("repeats", 1))):
        c0 = time.process_time()
        traj = lagcons.simulate(
            robots,
            ctrl,
            topo,
            q0,
            t_final=t_final,
            dt=dt,
            delays=spec.get("delays"),
            record_every=spec.get("record_every", 1),
            progress=False,
            backend=spec.get("backend", "numpy"),
            threads=spec.get("threads"),
        )
        assert traj.settings["backend"] == spec.get("backend", "numpy")
        cpus.append(time.process_time() - c0)
        walls.append(traj.settings["wall_time"])
    steps = int(traj.settings["n_steps"])
    out = {
        "wall": min(walls),
        "cpu": min(cpus),
        "steps": steps,
        "samples": int(traj.t.shape[0]),
        "recorded_mb": sum(
            np.asarray(getattr(traj, name)).nbytes
            for name in ("t", "q", "v", "z", "s", "tau", "theta_hat", "graph_index", "s_energy")
        )
        / 2**20,
        "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if spec.get("floor"):
        out["floor"] = floor_per_step(robots)
    if spec.get("cpp_floor"):
        from lagcons.sim.compiled import CompiledNetworkDynamics

        dyn = CompiledNetworkDynamics(robots, ctrl.bind(robots), topo.graphs)
        x = np.asarray(traj.x[-1])  # a state of the run: z and theta_hat
        nm = n * robots[0].dof
        state = np.concatenate([traj.q[-1].ravel(), traj.v[-1].ravel(), x])
        assert state.size == dyn.size and nm > 0
        dyn.derivative(0.0, state, 0)
        out["cpp_floor"] = dyn.pinocchio_floor(loops=max(3, 2000 // n))
        out["cpp_floor_y"] = dyn.pinocchio_floor(loops=max(3, 2000 // n), form_y=True)
    return out


def in_subprocess(spec: dict) -> dict:
    """Run a case in a fresh interpreter (its own peak RSS)."""
    proc = subprocess.run(
        [sys.executable, __file__, "--case", json.dumps(spec)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def machine() -> str:
    """Cores, CPU model and library versions."""
    import pinocchio
    import scipy

    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"machine: {os.cpu_count()} cores, {model}, load {load:.2f}; python "
        f"{platform.python_version()}, lagcons {lagcons.__version__}, pinocchio "
        f"{pinocchio.__version__}, numpy {np.__version__}, scipy {scipy.__version__}"
    )


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short horizons (about a minute)")
    parser.add_argument("--only", default="paper,scaling,memory,delay")
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(json.loads(args.case))))
        return
    only = set(args.only.split(","))
    quick = args.quick
    print(machine())
    print("times are the best of the repeats; wall = simulate's loop, cpu = process CPU time")
    from lagcons.sim.compiled import compiled_available, compiled_missing

    backends = ["numpy", "compiled"] if compiled_available() else ["numpy"]
    if not compiled_available():
        print(f"compiled column left out: {compiled_missing()}")
    if "paper" in only:
        print("\n1. paper Simulation 1 (6 two-link arms, 20 s, switching every 50 ms, every")
        print("   step recorded); whole simulate loop")
        print(
            f"{'dt [ms]':>8} {'backend':>9} {'wall [s]':>9} {'cpu [s]':>8} {'us/step':>8} "
            f"{'real-time x':>12}"
        )
        for dt in (0.005, 0.001):
            for backend in backends:
                spec = {"kind": "paper", "n": 6, "dt": dt, "t_final": 20.0, "repeats": 2}
                r = in_subprocess({**spec, "backend": backend})
                print(
                    f"{dt * 1e3:8.0f} {backend:>9} {r['wall']:9.3f} {r['cpu']:8.3f} "
                    f"{r['wall'] / r['steps'] * 1e6:8.1f} {20.0 / r['wall']:12.2f}"
                )
    if "scaling" in only:
        print("\n2-3. scaling at dt = 1 ms (ring + random chords, switching); floor = the")
        print("     rigid-body work alone, 4 stages x n robots: numpy rows, from Python, 2")
        print("     regressor calls + aba; compiled rows, timed in C++ inside the kernel (one")
        print("     thread), 'C++' = what the kernel runs (the O(n) Slotine-Li pass + aba),")
        print("     'C++ Y' = 2 regressor calls + aba in C++ (forming Y, the issue's prototype);")
        print("     ratio = step / floor; 'compiled k' = k threads asked (>= 12 robots each)")
        print(
            f"{'robots':>12} {'backend':>10} {'us/step':>9} {'us/robot':>9} {'real-time x':>12} "
            f"{'floor us':>11} {'ratio':>6} {'C++ Y us':>9} {'ratio':>6}"
        )
        cases = [("ur5", 6), ("ur5", 24), ("ur5", 100), ("2link", 6), ("2link", 100)]
        cases.append(("2link", 1000))
        for kind, n in cases:
            t_final = (
                (0.1 if quick else 0.3) * (6 / max(n, 6)) ** 0.5 * (3 if kind == "2link" else 1)
            )
            t_final = max(round(t_final, 3), 0.02)
            for label in [b for b in backends if b != "compiled"] + (
                ["compiled 1", "compiled 2"] if "compiled" in backends else []
            ):
                backend, _, threads = label.partition(" ")
                compiled = backend == "compiled"
                r = in_subprocess(
                    {
                        "kind": kind,
                        "n": n,
                        "dt": 0.001,
                        # compiled runs are 3-5x faster: 5x the horizon, so that each
                        # row times about as long (at least 0.3 s: pool start-up is noise)
                        "t_final": 5 * t_final if compiled else t_final,
                        "floor": not compiled,
                        "cpp_floor": compiled,
                        "record_every": 10,
                        "backend": backend,
                        "threads": int(threads) if threads else None,
                    }
                )
                per = r["wall"] / r["steps"]
                floor = r["cpp_floor"] if compiled else r["floor"]
                extra = (
                    f" {r['cpp_floor_y'] * 1e6:9.0f} {per / r['cpp_floor_y']:6.2f}"
                    if compiled
                    else ""
                )
                print(
                    f"{f'{n} {kind}':>12} {label:>10} {per * 1e6:9.0f} {per / n * 1e6:9.2f} "
                    f"{1e-3 / per:12.3f} {floor * 1e6:7.0f} {'C++' if compiled else 'py ':>3} "
                    f"{per / floor:6.2f}{extra}"
                )
    if "memory" in only:
        print("\n4. peak RSS, 100 UR5 at dt = 1 ms (fresh process per run)")
        if quick:
            runs = [(0.5, 100), (2.0, 400), (2.0, 100)]
        else:
            runs = [(2.0, 100), (20.0, 1000), (60.0, 100)]
        for t_final, every in runs:
            r = in_subprocess(
                {"kind": "ur5", "n": 100, "dt": 0.001, "t_final": t_final, "record_every": every}
            )
            print(
                f"  {t_final:5.1f} s ({r['steps']:6d} steps), recording every {every:4d}: "
                f"{r['samples']:4d} samples = {r['recorded_mb']:6.2f} MB recorded; "
                f"peak RSS {r['maxrss_mb']:.0f} MB, wall {r['wall']:.1f} s"
            )
    if "delay" in only:
        print("\n5. delay machinery: paper setting at dt = 1 ms, 1 s on every edge; and 100 UR5")
        print("   (compiled, one thread), 0.1 s on every edge")
        t_final = 5.0 if quick else 20.0
        cases = [
            (backend, {"kind": "paper", "n": 6, "dt": 0.001, "t_final": t_final, "repeats": 3}, 1.0)
            for backend in backends
        ]
        if "compiled" in backends:
            ur5 = {"kind": "ur5", "n": 100, "dt": 0.001, "t_final": 0.3 if quick else 1.0}
            cases.append(("compiled", {**ur5, "repeats": 2, "threads": 1, "record_every": 10}, 0.1))
        for backend, spec, delay in cases:
            spec = {**spec, "backend": backend}
            base = in_subprocess(spec)
            late = in_subprocess({**spec, "delays": delay})
            for what in ("wall", "cpu"):
                print(
                    f"  {spec['n']} {spec['kind']} {backend:>8} {what}: undelayed "
                    f"{base[what]:.3f} s, delayed {late[what]:.3f} s: overhead "
                    f"{100 * (late[what] / base[what] - 1):.1f} %"
                )


if __name__ == "__main__":
    main()
