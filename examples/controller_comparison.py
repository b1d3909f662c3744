"""The paper's claims, measured: its dynamic feedback against the static Slotine-Li design and
PD consensus, on the same fleet, graphs and seed, in four settings; one figure, one table.

The runs are the twelve scenario files of ``comparison/`` (setting x controller); within a
setting they differ only in ``[controller]``, which this script checks, and each also runs
alone with ``lagcons run``. Settings: (a) the paper's switching (three graphs, one drawn
every 50 ms, seed 0), (b) a fixed graph (the union of the paper's three), (c) (a) with a
1 s delay on every edge (40 s), (d) (a) with every arm's link masses and inertias +-30 %
off the nominal model. Controllers: the paper's law (alpha 3, K 30, Gamma 6,
theta_hat(0) = 0); the static design with the same gains and theta_hat(0) = 0; PD with
Kd = K = 30 and Kp = alpha K = 90 (the static design's s-loop -K (v + alpha e_q) without
its adaptive feed-forward), compensating gravity with the NOMINAL arms (exact in (a)-(c),
30 % off in (d)).

Every number comes from a converged step: each run starts at its file's dt (1 ms), is run
again at dt/2 and compared (lagcons.sim.step_check.compare_runs: max |q(dt) - q(dt/2)| over the
run); while the difference exceeds ``--step-tolerance`` (1e-4 rad) the step is halved (the
dt/2 run becomes the run to check), at most ``--halvings`` times. The table gives the dt each
run's numbers come from and its estimate; a run that diverges is halved as well.

Writes into ``--out`` (default ``controller-comparison/``, a new folder): the figure
``controller_comparison.png``, the table ``controller_comparison.md`` (also printed) and
``controller_comparison.csv``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import dataclasses
import io
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import lagcons
from lagcons._io import OutputFolder
from lagcons.sim.step_check import STEP_TOLERANCE, compare_runs

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE / "comparison"  # <setting>_<controller>.toml

SETTINGS = {
    "switching": "(a) paper switching",
    "fixed": "(b) fixed graph",
    "delays": "(c) 1 s delays",
    "perturbed": "(d) arms +-30 %",
}
CONTROLLERS = {
    "dynamic": "dynamic feedback (paper)",
    "static": "static feedback",
    "pd": "PD, nominal gravity",
}
ADAPTIVE = ("dynamic", "static")
COLOURS = {"dynamic": "tab:blue", "static": "tab:orange", "pd": "tab:green"}
TOL = 1e-3  # [rad] the consensus tolerance of the table
FIGURE, TABLE, CSV = (f"controller_comparison.{ext}" for ext in ("png", "md", "csv"))
ZOOM = (2.0, 3.0)  # [s] the window of the torque and V_0 close-ups, setting (a)
#: a V_i rise below ROUNDING * max |V_i| is floating-point rounding (64 eps), not a jump
ROUNDING = 64 * float(np.finfo(float).eps)

Runs = dict[tuple[str, str], lagcons.Trajectory]


# -- the runs ---------------------------------------------------------------------------
def _robot_key(spec: Any) -> tuple[Any, ...]:
    """What a scenario's robot entry loads, as comparable values."""
    base = None if spec.base is None else np.asarray(spec.base).tolist()
    fields = ("source", "q0", "v0", "perturb", "locked_joints", "parameterization", "armature")
    return (base, *(getattr(spec, f) for f in fields))


def load_setting(setting: str) -> dict[str, lagcons.Scenario]:
    """The three scenarios of one setting, checked to differ only in their controller."""
    scenarios = {c: lagcons.load_scenario(SCENARIOS / f"{setting}_{c}.toml") for c in CONTROLLERS}
    first, *others = scenarios.values()
    for other in others:
        if [_robot_key(r) for r in other.robots] != [_robot_key(r) for r in first.robots]:
            raise SystemExit(f"{other.path.name} and {first.path.name} differ in [[robots]]")
        for name in ("t_final", "dt", "record_every", "gravity", "delays", "kind", "pushes"):
            if getattr(other, name) != getattr(first, name):
                raise SystemExit(f"{other.path.name} and {first.path.name} differ in {name}")
        same_graphs = len(other.graphs) == len(first.graphs) and all(
            np.array_equal(a.adjacency, b.adjacency) for a, b in zip(other.graphs, first.graphs)
        )
        if not same_graphs or dict(other.topology_options) != dict(first.topology_options):
            raise SystemExit(f"{other.path.name} and {first.path.name} differ in [topology]")
    return scenarios


@dataclasses.dataclass(frozen=True)
class Row:
    """One run's line of the table; a diverged run has ``diverged`` and None for the rest."""

    setting: str
    controller: str
    k: int  # values each robot sends
    final_error: float | None  # [rad]
    time_to_tol: float | None  # [s], None: not reached (and stayed) by t_final
    peak_torque: float | None  # [N m], max over robots, joints and time
    consensus_value: tuple[float, ...] | None  # [rad], the mean q at t_final
    final_speed: float | None  # [rad/s] max over robots of |v_i| at t_final
    v_rise_switch: float | None  # largest V_i(t_k) - V_i(t_k - dt) over switch instants t_k
    v_rise_between: float | None  # the same over every other step (dV/dt <= 0 there)
    v_max: float | None  # max over robots and time of V_i (the scale of the rises)
    torque_step_switch: float | None  # [N m] largest |tau(t_k) - tau(t_k - dt)| at a switch
    t_final: float  # [s] the horizon asked for
    dt: float  # [s] the step the numbers come from
    wall: float  # [s] every run of the step search included
    diverged: float | None = None  # [s] when RK4 diverged (lagcons.SimulationDiverged)
    step_dq: float | None = None  # [rad] max |q(dt) - q(dt/2)| over the run at that dt
    steps_tried: str = ""  # each dt tried [s] and its max |q(dt) - q(dt/2)| (or divergence)


def switch_steps(traj: lagcons.Trajectory) -> np.ndarray:
    """(N - 1,) bool: True where the graph changed between samples k and k + 1."""
    g = np.asarray(traj.graph_index)
    return np.asarray(g[1:] != g[:-1])


def lyapunov_rises(traj: lagcons.Trajectory) -> tuple[float | None, float | None]:
    """The largest one-step rise of any V_i across a switch, and between switches."""
    if not traj.has_lyapunov:
        return None, None
    dV = np.diff(traj.lyapunov(), axis=0)  # (N - 1, n)
    sw = switch_steps(traj)
    at = float(dV[sw].max()) if sw.any() else None
    between = float(dV[~sw].max()) if (~sw).any() else None
    return at, between


def _simulate(built: lagcons.BuiltScenario, dt: float) -> lagcons.Trajectory:
    kwargs = {**built.simulate_kwargs, "dt": dt, "record_every": 1}
    return lagcons.simulate(
        built.robots, built.controller, built.topology, progress=False, **kwargs
    )


def converged_run(
    scenario: lagcons.Scenario, tolerance: float, halvings: int
) -> tuple[lagcons.Trajectory | None, float, float | None, str, float | None]:
    """The run at the largest step, from the file's dt down by halvings, whose step-doubling
    estimate max |q(dt) - q(dt/2)| is within ``tolerance`` [rad]; the last one tried when
    none is. Returns (trajectory or None, dt [s], estimate [rad], the steps tried, the time
    [s] of a divergence when every step diverged)."""
    built = scenario.build()
    dt, tried = float(scenario.dt), []
    coarse: lagcons.Trajectory | None = None
    diverged = None
    for _ in range(halvings + 1):
        try:
            if coarse is None:
                coarse = _simulate(built, dt)
            fine = _simulate(built, dt / 2)
        except lagcons.SimulationDiverged as exc:  # too coarse a step: halve it
            tried.append(f"{dt * 1e3:g} ms: diverged at {exc.time:.3g} s")
            coarse, diverged, dt = None, exc.time, dt / 2
            continue
        check = compare_runs(
            coarse, fine, dt=dt, window=scenario.t_final, whole_run=True, tolerance=tolerance
        )
        tried.append(f"{dt * 1e3:g} ms: {check.max_q_difference:.2g}")
        if check.ok:
            return coarse, dt, check.max_q_difference, "; ".join(tried), None
        coarse, dt = fine, dt / 2  # the dt/2 run, recorded at every step, is the next to check
    if coarse is None:
        return None, dt, None, "; ".join(tried), diverged
    return coarse, dt, None, "; ".join(tried) + " (not converged)", None


def run_one(
    setting: str, controller: str, scenario: lagcons.Scenario, tolerance: float, halvings: int
) -> tuple[Row, lagcons.Trajectory | None]:
    """Simulate one scenario file at a converged step and measure the table's quantities."""
    built = scenario.build()
    k = int(built.controller.signal_size(built.robots[0]))
    common = {"setting": setting, "controller": controller, "k": k, "t_final": scenario.t_final}
    wall0 = time.perf_counter()
    traj, dt, dq, tried, diverged = converged_run(scenario, tolerance, halvings)
    wall = time.perf_counter() - wall0
    if traj is None:
        nothing = dict.fromkeys(
            ("final_error", "time_to_tol", "peak_torque", "consensus_value", "final_speed"),
        )
        row = Row(
            **common,
            **nothing,
            v_rise_switch=None,
            v_rise_between=None,
            v_max=None,
            torque_step_switch=None,
            dt=dt,
            wall=wall,
            diverged=diverged,
            steps_tried=tried,
        )
        return row, None
    sw = switch_steps(traj)
    dtau = np.abs(np.diff(traj.tau, axis=0)).max(axis=(1, 2))
    at, between = lyapunov_rises(traj)
    row = Row(
        **common,
        final_error=float(traj.consensus_error()[-1]),
        time_to_tol=traj.time_to_consensus(TOL),
        peak_torque=float(np.abs(traj.tau).max()),
        consensus_value=tuple(float(x) for x in traj.consensus_value()),
        final_speed=float(traj.velocity_norm()[-1]),
        v_rise_switch=at,
        v_rise_between=between,
        v_max=float(np.abs(traj.lyapunov()).max()) if traj.has_lyapunov else None,
        torque_step_switch=float(dtau[sw].max()) if sw.any() else None,
        dt=dt,
        wall=wall,
        step_dq=dq,
        steps_tried=tried,
    )
    return row, traj


def _run_task(
    task: tuple[str, str, lagcons.Scenario, float, int],
) -> tuple[str, str, Row, lagcons.Trajectory | None]:
    setting, controller, scenario, tolerance, halvings = task
    row, traj = run_one(setting, controller, scenario, tolerance, halvings)
    return setting, controller, row, traj


def run_all(
    t_final: float | None,
    dt: float | None,
    tolerance: float = STEP_TOLERANCE,
    halvings: int = 4,
    workers: int | None = None,
) -> tuple[list[Row], Runs]:
    """Every setting under every controller, each at a converged step, on ``workers``
    processes (default: the cores; the static design's runs, which need the smallest
    steps, first); one line per run as it ends, the rows in table order."""
    tasks = []
    for setting in SETTINGS:
        for controller, scenario in load_setting(setting).items():
            if t_final is not None:
                scenario = scenario.with_t_final(t_final)
            if dt is not None:
                scenario = dataclasses.replace(scenario, dt=dt)
            tasks.append((setting, controller, scenario, tolerance, halvings))
    order = sorted(range(len(tasks)), key=lambda k: tasks[k][1] != "static")
    done: dict[tuple[str, str], tuple[Row, lagcons.Trajectory | None]] = {}
    workers = workers or os.cpu_count() or 1
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_run_task, tasks[k]) for k in order]
        for future in concurrent.futures.as_completed(futures):
            setting, controller, row, traj = future.result()
            done[(setting, controller)] = (row, traj)
            result = (
                f"diverged at t = {row.diverged:.4g} s"
                if traj is None
                else f"final error {row.final_error:.2e} rad"
            )
            print(
                f"{setting}_{controller:9s} {row.t_final:g} s at dt = {row.dt:g} s "
                f"(max |q(dt) - q(dt/2)|: {row.steps_tried}), {row.wall:5.1f} s wall: {result}",
                flush=True,
            )
    rows: list[Row] = []
    trajs: Runs = {}
    for setting, controller, *_ in tasks:
        row, traj = done[(setting, controller)]
        rows.append(row)
        if traj is not None:
            trajs[(setting, controller)] = traj
    return rows, trajs


# -- the table --------------------------------------------------------------------------
HEADER = (
    "setting",
    "controller",
    "k sent",
    "final error [rad]",
    f"below {TOL:g} rad from [s]",
    "peak torque [N m]",
    "consensus value [rad]",
    "final speed [rad/s]",
    "largest V_i rise at a switch",
    "largest V_i rise between switches",
    "largest torque step at a switch [N m]",
    "dt [ms]",
    "max abs(q(dt) - q(dt/2)) [rad]",
    "wall [s]",
)


def _number(x: float | None, fmt: str, none: str = "-") -> str:
    return none if x is None else format(x, fmt)


def _rise(rise: float | None, v_max: float | None) -> str:
    """A V_i rise, marked as rounding when it is within ROUNDING of the scale of V_i."""
    if rise is None or v_max is None:
        return "-"
    return f"{rise:.3g}" + (" (rounding)" if 0 < rise <= ROUNDING * v_max else "")


def table_cells(row: Row) -> list[str]:
    """One row as the table's text cells."""
    head = [SETTINGS[row.setting], CONTROLLERS[row.controller], str(row.k)]
    step = _number(row.step_dq, ".1e", "not converged" if row.diverged is None else "-")
    tail = [f"{row.dt * 1e3:g}", step, f"{row.wall:.1f}"]
    if row.diverged is not None:
        gap = ["-"] * (len(HEADER) - len(head) - len(tail) - 1)
        return [*head, f"diverged at t = {row.diverged:.4g} s", *gap, *tail]
    value = row.consensus_value or ()
    return [
        *head,
        _number(row.final_error, ".2e"),
        _number(row.time_to_tol, ".2f", "not reached"),
        _number(row.peak_torque, ".1f"),
        "[" + ", ".join(f"{x:.4f}" for x in value) + "]",
        _number(row.final_speed, ".1e"),
        _rise(row.v_rise_switch, row.v_max),
        _rise(row.v_rise_between, row.v_max),
        _number(row.torque_step_switch, ".1f"),
        *tail,
    ]


def markdown(rows: list[Row], notes: list[str]) -> str:
    """The table and its notes as markdown."""
    lines = [
        "| " + " | ".join(HEADER) + " |",
        "|" + "|".join("---" for _ in HEADER) + "|",
        *("| " + " | ".join(table_cells(r)) + " |" for r in rows),
    ]
    return "\n".join(lines) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def csv_text(rows: list[Row]) -> str:
    """The rows as CSV, full precision; an empty cell where a quantity does not apply."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    fields = [f.name for f in dataclasses.fields(Row)]
    writer.writerow(fields)
    for r in rows:
        cells = []
        for name in fields:
            v = getattr(r, name)
            cells.append(" ".join(repr(x) for x in v) if isinstance(v, tuple) else v)
        writer.writerow(["" if c is None else c for c in cells])
    return out.getvalue()


def parameter_offsets(setting: str) -> list[float]:
    """Per arm of a setting: |theta_i - theta_nominal_i| / |theta_nominal_i| (base params)."""
    robots = load_setting(setting)["dynamic"].build_robots()
    return [
        float(
            np.linalg.norm(r.parameters - r.nominal_parameters)
            / np.linalg.norm(r.nominal_parameters)
        )
        for r in robots
    ]


def notes_for(rows: list[Row]) -> list[str]:
    """What the columns mean, and the measured caveats (under-resolved or diverged runs)."""
    dts = sorted({r.dt for r in rows})
    offsets = parameter_offsets("perturbed")
    notes = [
        f"RK4 step dt = {', '.join(f'{d * 1e3:g}' for d in dts)} ms: each run's numbers come "
        "from the largest step, from the file's 1 ms down by halvings, whose step-doubling "
        "estimate max |q(dt) - q(dt/2)| over the whole run is within the tolerance "
        "(lagcons.sim.step_check; the column gives it: the dt run's error is about 16/15 of it). "
        "error = max over robots i, j "
        f"and joints of |q_i - q_j| at t_final; 'below' = the first time after which it stays "
        f"below {TOL:g} rad; peak torque = max over robots, joints and time of |tau|; "
        "consensus value = the mean q at t_final (a value only when the final speed, max_i "
        "|v_i|, is ~0); k = values each robot sends (m = 2 joints).",
        "V_i = s_i^T M_i s_i / 2 + (theta_hat_i - theta_i)^T Gamma^-1 (theta_hat_i - theta_i) "
        "/ 2 (the adaptive laws). A 'rise' is V_i(t_k) - V_i(t_k - dt) over one step, the max "
        "over robots and steps: across a switch it is the jump minus the decrease during that "
        "step (so at most the jump); between switches dV_i/dt = -s_i^T K s_i <= 0, so a "
        "positive value there is integration error. A negative value: V_i fell at every such "
        f"step; below {ROUNDING:.0e} max V_i: floating-point rounding.",
        "torque step = max over robots and joints of |tau(t_k) - tau(t_k - dt)| across a "
        "switch: every law's torque jumps there (e_i does).",
        "(d): the arms' base parameters are off their nominal values by "
        + ", ".join(f"{100 * x:.0f}" for x in offsets)
        + " % (norm, arms 0-5); PD compensates gravity with the nominal arms, the adaptive "
        "laws start from theta_hat(0) = 0 and use neither model.",
    ]
    for r in rows:
        where = f"{SETTINGS[r.setting]}, {CONTROLLERS[r.controller]}"
        if r.diverged is not None:
            notes.append(
                f"{where}: RK4 diverged at every step tried ({r.steps_tried}) "
                "(lagcons.SimulationDiverged); the stability check passed: "
                "lagcons.stability_step_limit accounts for K, not for this law's stiffness."
            )
            continue
        if r.step_dq is None or "diverged" in r.steps_tried or "; " in r.steps_tried:
            notes.append(f"{where}: steps tried, max |q(dt) - q(dt/2)|: {r.steps_tried}.")
        if r.v_rise_between is not None and r.v_max is not None:
            if r.v_rise_between > 1e-6 * r.v_max:
                notes.append(
                    f"{where}: V_i rises by {r.v_rise_between:.3g} between switches (max V_i "
                    f"= {r.v_max:.3g}): RK4 at dt = {r.dt:g} s does not resolve this run; its "
                    "peak torque and consensus value are approximate (a smaller --dt resolves it)."
                )
    return notes


# -- the figure -------------------------------------------------------------------------
def switch_times(traj: lagcons.Trajectory, window: tuple[float, float]) -> np.ndarray:
    """The recorded switch instants [s] inside ``window``."""
    t = np.asarray(traj.t)[1:][switch_steps(traj)]
    return t[(t >= window[0]) & (t <= window[1])]


def _mark_switches(ax: Any, times: np.ndarray) -> None:
    for k, ts in enumerate(times):
        ax.axvline(ts, color="0.55", lw=0.7, ls=":", label="switch" if k == 0 else None)


def _missing(ax: Any, row: Row | None) -> None:
    text = (
        "not run"
        if row is None or row.diverged is None
        else f"diverged at t = {row.diverged:.4g} s"
    )
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="tab:red")


def draw_figure(rows: list[Row], trajs: Runs, path: Path) -> None:
    """The comparison figure (PNG) at ``path``; examples/README.md says what each panel shows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_run = {(r.setting, r.controller): r for r in rows}
    fig = plt.figure(figsize=(18.0, 13.0))
    grid = fig.add_gridspec(3, 12, hspace=0.45, wspace=1.6)
    # row 1: consensus error, one panel per setting, one line per controller
    for col, (setting, label) in enumerate(SETTINGS.items()):
        ax = fig.add_subplot(grid[0, 3 * col : 3 * col + 3])
        for c, name in CONTROLLERS.items():
            traj = trajs.get((setting, c))
            if traj is None:
                row = by_run.get((setting, c))
                when = "not run" if row is None else f"diverged at {row.diverged:.4g} s"
                ax.plot([], [], color=COLOURS[c], label=f"{name}: {when}")
                continue
            err = np.maximum(traj.consensus_error(), 1e-16)
            ax.semilogy(traj.t, err, color=COLOURS[c], lw=1.1, label=name)
        ax.axhline(TOL, color="tab:red", lw=0.7, ls="--", label=f"{TOL:g} rad")
        ax.set_title(f"{label}: consensus error", fontsize=10)
        ax.set_xlabel("t [s]")
        if col == 0:
            ax.set_ylabel("max$_{i,j,k}$ |q$_{i,k}$ - q$_{j,k}$| [rad]")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    # row 2, setting (a): max |tau| over the run, then robot 0's torques in the window
    ax = fig.add_subplot(grid[1, 0:3])
    for c, name in CONTROLLERS.items():
        traj = trajs.get(("switching", c))
        if traj is not None:
            peak = np.abs(traj.tau).max(axis=(1, 2))
            ax.semilogy(traj.t, peak, color=COLOURS[c], lw=0.9, label=name)
    ax.axvspan(*ZOOM, color="0.88", zorder=0, label="close-ups")
    ax.set_title("(a) max over robots, joints of |$\\tau$| [N m]", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7)
    for col, (c, name) in enumerate(CONTROLLERS.items()):
        ax = fig.add_subplot(grid[1, 3 + 3 * col : 6 + 3 * col])
        ax.set_title(f"(a) {name}: robot 0, $\\tau_0$ [N m]", fontsize=10)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        traj = trajs.get(("switching", c))
        if traj is None:
            _missing(ax, by_run.get(("switching", c)))
            continue
        t = np.asarray(traj.t)
        inside = (t >= ZOOM[0]) & (t <= ZOOM[1])
        _mark_switches(ax, switch_times(traj, ZOOM))
        for j, ls in enumerate(("-", "--")):
            label = f"$\\tau_{{0,{j + 1}}}$"
            ax.plot(t[inside], traj.tau[inside, 0, j], color=COLOURS[c], ls=ls, lw=1.1, label=label)
        ax.legend(fontsize=7, loc="best")
    # row 3, setting (a): V_0 of the adaptive laws over the run and in the window, then
    # every robot's V_i rise at every switch
    ax = fig.add_subplot(grid[2, 0:3])
    for c in ADAPTIVE:
        traj = trajs.get(("switching", c))
        if traj is not None:
            V0 = np.maximum(traj.lyapunov()[:, 0], 1e-16)
            ax.semilogy(traj.t, V0, color=COLOURS[c], lw=1.0, label=CONTROLLERS[c])
    ax.axvspan(*ZOOM, color="0.88", zorder=0, label="close-ups")
    ax.set_title("(a) $V_0$ of robot 0", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7)
    for col, c in enumerate(ADAPTIVE):
        ax = fig.add_subplot(grid[2, 3 + 3 * col : 6 + 3 * col])
        ax.set_title(f"(a) {CONTROLLERS[c]}: $V_0$, close-up", fontsize=10)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        traj = trajs.get(("switching", c))
        if traj is None:
            _missing(ax, by_run.get(("switching", c)))
            continue
        t = np.asarray(traj.t)
        inside = (t >= ZOOM[0]) & (t <= ZOOM[1])
        _mark_switches(ax, switch_times(traj, ZOOM))
        ax.plot(t[inside], traj.lyapunov()[inside, 0], color=COLOURS[c], lw=1.2, label="$V_0$")
        ax.legend(fontsize=7)
    ax = fig.add_subplot(grid[2, 9:12])
    for c in ADAPTIVE:
        traj = trajs.get(("switching", c))
        if traj is None:
            continue
        V = traj.lyapunov()
        sw = switch_steps(traj)
        rise = np.diff(V, axis=0)[sw].ravel()  # (switches x robots,)
        ts = np.repeat(np.asarray(traj.t)[1:][sw], traj.n_robots)
        up = rise > ROUNDING * np.abs(V).max()
        label = f"{CONTROLLERS[c]}: {int(up.sum())} of {up.size} above rounding"
        if up.any():
            ax.scatter(ts[up], rise[up], s=4, color=COLOURS[c], label=label)
        else:
            ax.plot([], [], "o", ms=2, color=COLOURS[c], label=label)
    ax.set_yscale("log")
    ax.set_title("(a) $V_i$ rise over each switch step, all robots", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    dts = sorted({r.dt for r in rows})
    fig.suptitle(
        "Dynamic feedback (the paper) vs static feedback vs PD, the paper's six 2-link arms; "
        f"RK4 dt = {', '.join(f'{d * 1e3:g}' for d in dts)} ms",
        fontsize=12,
    )
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


# -- the script -------------------------------------------------------------------------
def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--t-final",
        type=_positive,
        default=None,
        help="horizon of every run [s] (default the files': 20 s, 40 s with delays); "
        "0.5 is the quick mode of the tests",
    )
    parser.add_argument(
        "--dt", type=_positive, default=None, help="first RK4 step tried [s] (files: 0.001)"
    )
    parser.add_argument(
        "--step-tolerance",
        type=_positive,
        default=STEP_TOLERANCE,
        help="max |q(dt) - q(dt/2)| [rad] a step must meet (default %(default)g)",
    )
    parser.add_argument(
        "--halvings", type=int, default=4, help="at most this many halvings of dt (default 4)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("controller-comparison"),
        help="output folder: new, empty or an earlier lagcons output (default %(default)s)",
    )
    parser.add_argument("--force", action="store_true", help="write into a non-lagcons folder")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="runs at once, one process each (default: the cores)",
    )
    args = parser.parse_args()
    try:
        # refuse a folder in the way before the runs, not after them
        folder = OutputFolder(
            args.out, force=args.force, hint="another --out", force_hint="--force"
        )
        wall0 = time.perf_counter()
        rows, trajs = run_all(
            args.t_final, args.dt, args.step_tolerance, args.halvings, args.workers
        )
        text = markdown(rows, notes_for(rows))
        print()
        print(text)
        writers: dict[str, Callable[[Path], Any]] = {
            FIGURE: lambda p: draw_figure(rows, trajs, p),
            TABLE: lambda p: p.write_text(text, encoding="utf-8"),
            CSV: lambda p: p.write_text(csv_text(rows), encoding="utf-8"),
        }
        for path in folder.write_files(writers):
            print("wrote", path)
    except lagcons.LagconsError as exc:  # a folder in the way, a bad file: one line, exit 1
        raise SystemExit(f"{Path(__file__).name}: {exc}") from None
    print(f"total wall time {time.perf_counter() - wall0:.1f} s")


if __name__ == "__main__":
    main()
