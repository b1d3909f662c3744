"""Simulator performance (issues 7, 13, 19, 20): the paper run, every law on every backend, a
user's law, scaling and the rigid-body floor, memory, delays, the controller comparison
example, studies on Dask and networks as they are (varying delays, sampled and lossy links).

Run: python benchmarks/simulator_performance.py [--quick] [--only SECTIONS] [--before DIR]

Sections (--only, comma-separated): paper, laws, scaling, memory, delay, comparison, sweep,
network.
``--before DIR`` also runs the cases that DIR (a checkout of an earlier lagcons, e.g.
``git worktree add /tmp/before <commit>`` with its kernel built) can run, interleaved with
this tree's, so both columns see the same machine load. Each case runs in its own
subprocess (peak RSS from resource.getrusage). Numbers vary with machine load: run it
alone on the machine.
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

ROOT = Path(__file__).resolve().parents[1]

SECTIONS = ("paper", "laws", "scaling", "memory", "delay", "comparison", "sweep", "network")


# -- a case, in its own interpreter --------------------------------------------------------
def run_case(spec: dict) -> dict:
    """One simulation (in this interpreter, on the tree spec['src']); returns the loop's wall
    time per run, process CPU time, steps, peak RSS and, with spec['floor'], the rigid-body
    floor."""
    sys.path.insert(0, str(Path(spec["src"]) / "src"))
    import numpy as np

    import lagcons

    new_api = hasattr(lagcons, "Fleet")
    robots, law, topo, q0 = _setup(spec, lagcons, np)
    kw = dict(
        t_final=spec["t_final"],
        dt=spec["dt"],
        delays=spec.get("delays"),
        record_every=spec.get("record_every", 1),
        progress=False,
        threads=spec.get("threads"),
    )
    if spec.get("network"):
        kw.update(_network(spec["network"], lagcons))
    backend = spec["backend"]
    if new_api:
        physics = spec.get("physics", "auto")
        fleet = lagcons.Fleet(robots, physics=physics)
        kw["backend"] = backend
    else:
        fleet = robots
        if backend == "per_robot":
            kw["batched"] = False
        else:
            kw["backend"] = backend
    walls, cpus = [], []
    for _ in range(int(spec.get("repeats", 1))):
        c0 = time.process_time()
        traj = lagcons.simulate(fleet, law, topo, q0, **kw)
        cpus.append(time.process_time() - c0)
        walls.append(traj.settings["wall_time"])
    ran = traj.settings.get("backend")
    if new_api or backend != "per_robot":
        assert ran == backend, (ran, backend)
    out = {
        "wall": min(walls),
        "cpu": min(cpus),
        "steps": int(traj.settings["n_steps"]),
        "rk4_steps": int(traj.settings.get("rk4_steps", traj.settings["n_steps"])),
        "samples": int(traj.t.shape[0]),
        "recorded_mb": sum(
            np.asarray(a).nbytes
            for a in [traj.t, traj.q, traj.v, traj.tau, traj.y, traj.x, traj.graph_index]
            + list(traj.outputs.values())
        )
        / 2**20,
        "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if spec.get("floor"):
        out["floor"] = _floor(fleet, traj, np, spec)
    return out


#: the network cases of section 8 (issue 20): name -> what simulate gets beside the fleet
NETWORK_CASES = (
    "constant 1 s",
    "sinusoidal 1 +- 0.5 s",
    "random 1 +- 0.5 s",
    "sampled 5 ms",
    "sampled 5 ms, 20 % loss",
    "sampled 5 ms + jitter, 20 % loss",
    "Gilbert-Elliott loss",
    "sampled-data control 5 ms",
)


def _network(case: str, lagcons) -> dict:  # noqa: ANN001
    """simulate's network arguments of a NETWORK_CASES case (every case delays by ~1 s)."""
    tx = lagcons.Transmission(0.005)
    jittered = lagcons.Transmission(0.005, jitter=0.0023, seed=1)
    bernoulli = lagcons.BernoulliLoss(0.2, seed=1)
    return {
        "constant 1 s": {"delays": 1.0},
        "sinusoidal 1 +- 0.5 s": {"delays": lagcons.SinusoidalDelay(1.0, 0.5, 4.0)},
        "random 1 +- 0.5 s": {"delays": lagcons.RandomDelay(1.0, 0.5, 4.0, seed=1)},
        "sampled 5 ms": {"delays": 1.0, "communication": lagcons.Communication(tx)},
        "sampled 5 ms, 20 % loss": {
            "delays": 1.0,
            "communication": lagcons.Communication(tx, bernoulli),
        },
        "sampled 5 ms + jitter, 20 % loss": {
            "delays": 1.0,
            "communication": lagcons.Communication(jittered, bernoulli),
        },
        "Gilbert-Elliott loss": {
            "delays": 1.0,
            "communication": lagcons.Communication(tx, lagcons.GilbertElliott(0.05, 0.3, seed=1)),
        },
        "sampled-data control 5 ms": {"delays": 1.0, "control_period": 0.005},
    }[case]


def _ring_with_chords(lagcons, np, n: int, seed: int):  # noqa: ANN001, ANN202
    """A directed ring plus n // 3 random chords (bounded degree)."""
    rng = np.random.default_rng(seed)
    edges = {(i, (i + 1) % n) for i in range(n)}
    while len(edges) < n + n // 3:
        i, j = (int(a) for a in rng.integers(0, n, 2))
        if i != j:
            edges.add((i, j))
    return lagcons.Digraph.from_edges(n, sorted(edges))


def _setup(spec: dict, lagcons, np):  # noqa: ANN001, ANN202
    """(robots, law, topology, q0) of a case: the paper's fleet and switching, or n UR5 /
    2-link arms on two rings with chords switching every 50 ms; laws with the case's gains."""
    kind, n = spec["kind"], spec["n"]
    if kind == "paper":
        robots = lagcons.load_paper_fleet(plane="horizontal")
        topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
        q0 = lagcons.paper_initial_positions()
        gains = (3.0, 30.0, 6.0)
    else:
        if kind == "ur5":
            ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
            robots = [ur5] * n
            gains = (1.0, 10.0, 1.0)  # the static design diverges at dt = 1 ms with K = 30
        else:
            arms = lagcons.load_paper_fleet()
            robots = [arms[i % 6] for i in range(n)]
            gains = (3.0, 30.0, 6.0)
        graphs = [_ring_with_chords(lagcons, np, n, 1), _ring_with_chords(lagcons, np, n, 2)]
        topo = lagcons.RandomSwitching(graphs, period=0.05, seed=0)
        q0 = np.random.default_rng(0).uniform(-1, 1, (n, robots[0].dof))
    alpha, K, Gamma = gains
    law = spec.get("law", "dynamic")
    if law == "dynamic":
        ctrl = lagcons.DynamicFeedbackConsensus(alpha=alpha, K=K, Gamma=Gamma)
    elif law == "static":
        ctrl = lagcons.StaticFeedbackConsensus(alpha=alpha, K=K, Gamma=Gamma)
    elif law == "pd":
        ctrl = lagcons.PDConsensus(alpha * K, K, gravity_model=robots)
    else:
        ctrl = _user_law(law, lagcons, np, alpha * K, K)
    return robots, ctrl, topo, q0


def _user_law(law: str, lagcons, np, kp: float, kd: float):  # noqa: ANN001, ANN202
    """The README's user law, PD with exact gravity, in fleet form or per robot."""
    if law == "user-fleet":

        class GravityPD(lagcons.FleetController):
            def signal_size(self, fleet):  # noqa: ANN001, ANN202
                return fleet.m

            def signal(self, fleet, t, q, v, x):  # noqa: ANN001, ANN202
                return q

            def signal_rate(self, fleet, t, q, v, x, a, x_dot):  # noqa: ANN001, ANN202
                return v

            def control(self, fleet, t, q, v, x, e):  # noqa: ANN001, ANN202
                return fleet.gravity(q) - kd * v - kp * e, {}

            def stiffness(self, fleet):  # noqa: ANN001, ANN202
                return np.full(fleet.n, kd)

        return GravityPD()

    class RobotGravityPD(lagcons.Controller):
        def signal_size(self, robot):  # noqa: ANN001, ANN202
            return robot.dof

        def state_size(self, robot):  # noqa: ANN001, ANN202
            return 0

        def initial_state(self, i, robot, q0, v0):  # noqa: ANN001, ANN202
            return np.zeros(0)

        def signal(self, i, robot, q, v, x):  # noqa: ANN001, ANN202
            return q

        def signal_rate(self, i, robot, q, v, x, a, x_dot):  # noqa: ANN001, ANN202
            return v

        def control(self, i, robot, t, q, v, x, e):  # noqa: ANN001, ANN202
            return robot.gravity_torque(q) - kd * v - kp * e, np.zeros(0)

        def stiffness(self, i, robot):  # noqa: ANN001, ANN202
            return kd

    return RobotGravityPD()


def _floor(fleet, traj, np, spec: dict) -> float:  # noqa: ANN001
    """The rigid-body work of one RK4 step alone [s]: 4 stages x (Y theta and Y^T s, forward
    dynamics) for the whole fleet through the Fleet API (one call each per stage), at a
    state of the run; the best of 5 timings."""
    q, v = np.asarray(traj.q[-1]), np.asarray(traj.v[-1])
    rng = np.random.default_rng(1)
    zeta, zd = rng.standard_normal(q.shape) * 0.3, rng.standard_normal(q.shape) * 0.3
    theta = fleet.parameters("nominal")
    tau = np.zeros_like(q)
    loops = max(5, 4000 // fleet.n)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(loops):
            for _stage in range(4):
                fleet.slotine_li(q, v, zeta, zd, theta, v)
                fleet.forward_dynamics(q, v, tau)
        best = min(best, (time.perf_counter() - t0) / loops)
    return best


def in_subprocess(spec: dict) -> dict | None:
    """Run a case in a fresh interpreter (its own peak RSS); None when the tree cannot."""
    proc = subprocess.run(
        [sys.executable, __file__, "--case", json.dumps(spec)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        if spec["src"] != str(ROOT):
            return None  # an earlier tree without the feature
        raise RuntimeError(f"case {spec} failed: {last}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def machine() -> str:
    """Cores, CPU model, load and library versions."""
    import numpy as np
    import pinocchio
    import scipy

    sys.path.insert(0, str(ROOT / "src"))
    import lagcons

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


def _trees(before: str | None) -> list[tuple[str, str]]:
    trees = [("after", str(ROOT))]
    if before:
        trees.insert(0, ("before", str(Path(before).resolve())))
    return trees


def _fmt(r: dict | None, per_step: bool = True) -> str:
    if r is None:
        return f"{'-':>10}"
    per = r["wall"] / r["steps"]
    return f"{per * 1e6:10.1f}" if per_step else f"{r['wall']:10.3f}"


def section_paper(trees: list[tuple[str, str]], quick: bool) -> None:
    print("\n1. the paper's Simulation 1 (6 horizontal 2-link arms, 20 s, switching every 50 ms,")
    print("   every step recorded): the simulate loop's wall time [s] and real-time factor")
    print(
        f"{'dt [ms]':>8} {'backend':>10} {'tree':>7} {'wall [s]':>9} {'cpu [s]':>8} {'x real':>8}"
    )
    t_final = 5.0 if quick else 20.0
    for dt in (0.005, 0.001):
        for backend in ("numpy", "compiled"):
            for label, src in trees:
                spec = {"src": src, "kind": "paper", "n": 6, "dt": dt, "t_final": t_final}
                r = in_subprocess({**spec, "backend": backend, "repeats": 3})
                if r is None:
                    continue
                print(
                    f"{dt * 1e3:8.0f} {backend:>10} {label:>7} {r['wall']:9.3f} {r['cpu']:8.3f} "
                    f"{t_final / r['wall']:8.1f}"
                )


def section_laws(trees: list[tuple[str, str]], quick: bool) -> None:
    print("\n2. every law on 24 UR5 (dt = 1 ms, switching rings, alpha 1, K 10, Gamma 1; PD")
    print("   Kp 10, Kd 10, exact gravity): us per RK4 step; 'x paper' = / the compiled")
    print("   paper law's step of the same tree; user = the README's law (PD, exact gravity)")
    print(f"{'law':>12} {'backend':>10} {'tree':>7} {'us/step':>10} {'x paper':>8}")
    steps = 100 if quick else 300
    rows = [
        ("dynamic", "compiled"),
        ("static", "compiled"),
        ("pd", "compiled"),
        ("dynamic", "numpy"),
        ("static", "numpy"),
        ("pd", "numpy"),
        ("user-fleet", "numpy"),
        ("dynamic", "per_robot"),
        ("static", "per_robot"),
        ("pd", "per_robot"),
        ("user-robot", "per_robot"),
    ]
    paper: dict[str, float] = {}
    for law, backend in rows:
        for label, src in trees:
            n_steps = steps if backend != "per_robot" else max(10, steps // 10)
            spec = {"src": src, "kind": "ur5", "n": 24, "dt": 0.001, "law": law}
            spec.update(backend=backend, t_final=n_steps * 1e-3, record_every=50, repeats=2)
            spec["threads"] = 1
            r = in_subprocess(spec)
            if r is None:
                continue
            per = r["wall"] / r["steps"]
            if (law, backend) == ("dynamic", "compiled"):
                paper[label] = per
            ratio = f"{per / paper[label]:8.2f}" if label in paper else f"{'-':>8}"
            print(f"{law:>12} {backend:>10} {label:>7} {per * 1e6:10.1f} {ratio}")


def section_scaling(trees: list[tuple[str, str]], quick: bool) -> None:
    print("\n3. scaling at dt = 1 ms (the paper's law, rings + chords, switching): us per RK4")
    print("   step and per robot-step; floor = the rigid-body work alone through the Fleet")
    print("   API (4 stages x one slotine_li + one forward_dynamics call for the fleet, the")
    print("   fleet's physics), ratio = step / floor; 'compiled k' = k threads asked (>= 12")
    print("   robots each)")
    print(
        f"{'robots':>12} {'backend':>11} {'us/step':>9} {'us/robot':>9} {'x real':>8} "
        f"{'floor us':>9} {'ratio':>6}"
    )
    cases = [("ur5", 6), ("ur5", 24), ("ur5", 100), ("2link", 6), ("2link", 100), ("2link", 1000)]
    for kind, n in cases:
        t_final = (0.1 if quick else 0.3) * (6 / max(n, 6)) ** 0.5 * (3 if kind == "2link" else 1)
        t_final = max(round(t_final, 3), 0.02)
        for label in ("numpy", "compiled 1", "compiled 2"):
            backend, _, threads = label.partition(" ")
            compiled = backend == "compiled"
            spec = {"src": str(ROOT), "kind": kind, "n": n, "dt": 0.001, "backend": backend}
            spec.update(t_final=5 * t_final if compiled else t_final, floor=True)
            spec.update(record_every=10, threads=int(threads) if threads else 1)
            if not compiled:
                spec["physics"] = "numpy"
            r = in_subprocess(spec)
            assert r is not None
            per = r["wall"] / r["steps"]
            print(
                f"{f'{n} {kind}':>12} {label:>11} {per * 1e6:9.0f} {per / n * 1e6:9.2f} "
                f"{1e-3 / per:8.3f} {r['floor'] * 1e6:9.0f} {per / r['floor']:6.2f}"
            )


def section_memory(quick: bool) -> None:
    print("\n4. peak RSS, 100 UR5 at dt = 1 ms (compiled, fresh process per run)")
    runs = [(0.5, 100), (2.0, 400), (2.0, 100)] if quick else [(2.0, 100), (20.0, 1000)]
    for t_final, every in runs:
        spec = {"src": str(ROOT), "kind": "ur5", "n": 100, "dt": 0.001, "backend": "compiled"}
        r = in_subprocess({**spec, "t_final": t_final, "record_every": every, "threads": 1})
        assert r is not None
        print(
            f"  {t_final:5.1f} s ({r['steps']:6d} steps), recording every {every:4d}: "
            f"{r['samples']:4d} samples = {r['recorded_mb']:6.2f} MB recorded; "
            f"peak RSS {r['maxrss_mb']:.0f} MB, wall {r['wall']:.1f} s"
        )


def section_delay(quick: bool) -> None:
    print("\n5. delay machinery: the paper's setting at dt = 1 ms with 1 s on every edge, and")
    print("   100 UR5 (compiled, one thread) with 0.1 s on every edge: loop wall time")
    t_final = 5.0 if quick else 20.0
    paper = {"src": str(ROOT), "kind": "paper", "n": 6, "dt": 0.001, "t_final": t_final}
    cases = [({**paper, "backend": b, "repeats": 3}, 1.0) for b in ("numpy", "compiled")]
    ur5 = {"src": str(ROOT), "kind": "ur5", "n": 100, "dt": 0.001, "backend": "compiled"}
    cases.append(({**ur5, "t_final": 0.3 if quick else 1.0, "threads": 1, "repeats": 2}, 0.1))
    for spec, delay in cases:
        base, late = in_subprocess(spec), in_subprocess({**spec, "delays": delay})
        assert base is not None and late is not None
        print(
            f"  {spec['n']} {spec['kind']} {spec['backend']:>8}: undelayed {base['wall']:.3f} s, "
            f"delayed {late['wall']:.3f} s: "
            f"overhead {100 * (late['wall'] / base['wall'] - 1):.1f} %"
        )


def section_network(quick: bool) -> None:
    print("\n8. networks as they are (issue 20): loop wall time of each network against the")
    print("   constant 1 s delay on the same fleet and backend (targets, compiled: a varying")
    print("   delay <= +25 %, sampled links with loss <= +40 %), and per RK4 step (events off")
    print("   the step grid, e.g. jittered sends, cut steps: more steps, each costing the same)")
    t_final = 5.0 if quick else 20.0
    paper = {"src": str(ROOT), "kind": "paper", "n": 6, "dt": 0.001, "t_final": t_final}
    fleets = [({**paper, "backend": b, "repeats": 3}) for b in ("compiled", "numpy")]
    ur5 = {"src": str(ROOT), "kind": "ur5", "n": 24, "dt": 0.001, "backend": "compiled"}
    fleets.append({**ur5, "t_final": 0.5 if quick else 2.0, "threads": 1, "repeats": 2})
    for spec in fleets:
        print(f"  {spec['n']} {spec['kind']}, {spec['backend']}, {spec['t_final']:g} s at 1 ms:")
        base = None
        for case in NETWORK_CASES:
            try:
                r = in_subprocess({**spec, "network": case})
            except RuntimeError as exc:  # a physical result too (e.g. a too slow controller)
                print(f"    {case:34s} failed: {str(exc).split(' failed: ', 1)[-1]}")
                continue
            assert r is not None
            per = r["wall"] / r["rk4_steps"]
            base = base if base is not None else (r["wall"], per)
            print(
                f"    {case:34s} {r['wall']:7.3f} s  {100 * (r['wall'] / base[0] - 1):+6.1f} %  "
                f"({r['rk4_steps']} RK4 steps; per step {100 * (per / base[1] - 1):+6.1f} %)"
            )


def _timed_command(argv: list[str], cwd: Path, src: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(Path(src) / "src"), "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=cwd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def section_comparison(trees: list[tuple[str, str]]) -> None:
    import tempfile

    print("\n6. examples/controller_comparison.py, full run (12 runs, figure, table): wall [s]")
    for label, src in trees:
        with tempfile.TemporaryDirectory() as tmp:
            script = Path(src) / "examples" / "controller_comparison.py"
            wall = _timed_command([sys.executable, str(script), "--out", "out"], Path(tmp), src)
        print(f"  {label:>7}: {wall:.1f} s")
    print("   the same 12 files, one run each at the files' dt (1 ms), one after another in one")
    print("   process (the example's workload before it checked its steps): simulate wall [s]")
    for label, src in trees:
        walls = _comparison_runs(src)
        per = ", ".join(f"{k} {v:.1f}" for k, v in sorted(walls.items()))
        print(f"  {label:>7}: {sum(walls.values()):.1f} s ({per})")


def _comparison_runs(src: str) -> dict[str, float]:
    """Per controller, the summed simulate wall time of examples/comparison/*.toml in src."""
    files = str(Path(src) / "examples" / "comparison")
    code = (
        "import sys, time, json\n"
        f"sys.path.insert(0, {str(Path(src) / 'src')!r})\n"
        "from pathlib import Path\n"
        "import lagcons\n"
        "from lagcons.scenario import load_scenario\n"
        "walls = {}\n"
        f"for path in sorted(Path({files!r}).glob('*.toml')):\n"
        "    built = load_scenario(path).build()\n"
        "    kw = {**built.simulate_kwargs, 'progress': False}\n"
        "    t0 = time.perf_counter()\n"
        "    lagcons.simulate(built.robots, built.controller, built.topology, **kw)\n"
        "    law = path.stem.split('_')[-1]\n"
        "    walls[law] = walls.get(law, 0.0) + time.perf_counter() - t0\n"
        "print(json.dumps(walls))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def section_sweep(trees: list[tuple[str, str]], quick: bool) -> None:
    import tempfile

    runs = 10 if quick else 40
    print(f"\n7. studies: {runs} runs of the paper's Simulation 1 (20 s at 5 ms, seeds 0..), the")
    print("   whole `lagcons sweep` command on a local cluster of 1 and 2 workers, against the")
    print("   same runs one after another in one Python process (scenario build + simulate +")
    print("   the study's metrics; imports excluded): wall [s]")
    study = f'scenario = "paper_switching"\n[repeat]\n"topology.seed" = {{ range = {runs} }}\n'
    for label, src in trees:
        with tempfile.TemporaryDirectory() as tmp:
            Path(tmp, "study.toml").write_text(study, encoding="utf-8")
            serial = _serial_runs(src, Path(tmp, "study.toml"))
            walls = []
            for workers in (1, 2):
                argv = [sys.executable, "-m", "lagcons.cli", "sweep", "study.toml"]
                argv += ["--out", f"out{workers}", "--workers", str(workers), "--quiet"]
                walls.append(_timed_command(argv, Path(tmp), src))
        print(
            f"  {label:>7}: serial {serial:.1f} s; sweep 1 worker {walls[0]:.1f} s "
            f"({walls[0] / serial:.2f} x serial), 2 workers {walls[1]:.1f} s "
            f"({walls[0] / walls[1]:.2f} x faster than 1)"
        )


def _serial_runs(src: str, study: Path) -> float:
    code = (
        "import sys, time\n"
        f"sys.path.insert(0, {str(Path(src) / 'src')!r})\n"
        "from lagcons.study import read_study\n"
        "from lagcons.study.run import execute_run\n"
        f"study = read_study({str(study)!r})\n"
        "t0 = time.perf_counter()\n"
        "for run in study.runs:\n"
        "    execute_run(dict(run.document), str(study.scenario_path), run.run_id, False)\n"
        "print(time.perf_counter() - t0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    """Print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short horizons")
    parser.add_argument("--only", default="paper,laws,scaling,memory,delay")
    parser.add_argument("--before", default=None, metavar="DIR", help="an earlier checkout")
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(json.loads(args.case))))
        return
    only = args.only.split(",")
    unknown = sorted(set(only) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown sections {unknown}; choose from {', '.join(SECTIONS)}")
    print(machine())
    print("times are the best of the repeats; wall = simulate's loop, cpu = process CPU time")
    trees = _trees(args.before)
    if "paper" in only:
        section_paper(trees, args.quick)
    if "laws" in only:
        section_laws(trees, args.quick)
    if "scaling" in only:
        section_scaling(trees, args.quick)
    if "memory" in only:
        section_memory(args.quick)
    if "delay" in only:
        section_delay(args.quick)
    if "comparison" in only:
        section_comparison(trees)
    if "sweep" in only:
        section_sweep(trees, args.quick)
    if "network" in only:
        section_network(args.quick)


if __name__ == "__main__":
    main()
