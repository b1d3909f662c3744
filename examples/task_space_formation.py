"""UR5, panda and planar arms hold a task-space formation that follows a circling leader.

Runs ``task_space_formation.toml`` (the task-space tracking law) and, for comparison, the
task-space dynamic feedback (the paper's law through the Jacobian) and the
Jacobian-transpose PD with nominal gravity on the same fleet, network and leader; prints
their tracking and formation errors [m] over time; ``--out DIR`` writes the figure
(``task_space_formation.png``), the table (``.md``, ``.csv``), the tracking law's
trajectory and summary, and with ``--html`` its 3D playback page.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import lagcons
from lagcons._io import OutputFolder

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "task_space_formation.toml"
FIGURE, TABLE, CSV = (
    "task_space_formation.png",
    "task_space_formation.md",
    "task_space_formation.csv",
)
#: the times [s] at which the table reports the errors (those within the horizon)
MARKS = (1.0, 5.0, 10.0, 20.0, 30.0)


def laws(built: lagcons.BuiltScenario) -> dict[str, Any]:
    """The file's law and the two others on the same frames, offsets and gains."""
    tracking = built.controller
    frames, offsets = tracking.frames, tracking.offsets
    common = dict(theta_hat0="nominal", offsets=offsets)
    return {
        "task_tracking": tracking,
        "task_dynamic_feedback": lagcons.TaskSpaceDynamicFeedback(
            tracking.alpha, tracking.K, tracking.Gamma, frames, **common
        ),
        "task_pd": lagcons.TaskSpacePD(
            200.0, 10.0, frames, gravity_model=nominal_models(), offsets=offsets
        ),
    }


def nominal_models() -> list[Any]:
    """The file's robots without their perturbation (the gravity the PD compensates)."""
    scenario = lagcons.load_scenario(SCENARIO)
    specs = tuple(dataclasses.replace(s, perturb=None) for s in scenario.robots)
    return dataclasses.replace(scenario, robots=specs).build_robots()


def run(built: lagcons.BuiltScenario, law: Any) -> lagcons.Trajectory:
    """One run of ``law`` on the scenario's fleet, network and leader."""
    with warnings.catch_warnings():
        # the tracking law warns that switching directed delayed graphs void its guarantee
        warnings.simplefilter("ignore", lagcons.AssumptionWarning)
        return lagcons.simulate(
            built.robots, law, built.topology, progress=False, **built.simulate_kwargs
        )


def errors_at(traj: lagcons.Trajectory, marks: tuple[float, ...]) -> list[tuple[float, float]]:
    """(tracking, formation) error [m] at each mark (the sample at or just before it)."""
    track, form = traj.tracking_error(), traj.agreement_error()
    out = []
    for t in marks:
        k = max(int(np.searchsorted(traj.t, t, side="right")) - 1, 0)
        out.append((float(track[k]), float(form[k])))
    return out


def table(trajs: dict[str, lagcons.Trajectory], walls: dict[str, float]) -> str:
    """Markdown: tracking / formation error at each mark, peak torque, wall time."""
    t_end = min(float(tr.t[-1]) for tr in trajs.values())
    marks = tuple(m for m in MARKS if m <= t_end + 1e-9) or (t_end,)
    head = " | ".join(f"t = {m:g} s" for m in marks)
    lines = [
        "tracking error max_i |p_i - d_i - p_0| / formation error"
        " max_ij |(p_i - d_i) - (p_j - d_j)| [m]",
        "",
        f"| law | {head} | peak torque [N m] | wall [s] |",
        "|---" * (len(marks) + 3) + "|",
    ]
    for name, traj in trajs.items():
        cells = " | ".join(f"{a:.2e} / {b:.2e}" for a, b in errors_at(traj, marks))
        peak = float(np.abs(traj.tau).max())
        lines.append(f"| {name} | {cells} | {peak:.1f} | {walls[name]:.1f} |")
    return "\n".join(lines)


def csv_text(trajs: dict[str, lagcons.Trajectory]) -> str:
    """t [s] and each law's tracking and formation errors [m], one row per sample."""
    names = list(trajs)
    cols = ["t"] + [f"{n}_{kind}" for n in names for kind in ("tracking", "formation")]
    series = [trajs[names[0]].t]
    for n in names:
        series += [trajs[n].tracking_error(), trajs[n].agreement_error()]
    rows = [",".join(cols)]
    rows += [",".join(f"{v:.6g}" for v in values) for values in zip(*series)]
    return "\n".join(rows) + "\n"


def draw_figure(trajs: dict[str, lagcons.Trajectory], path: Path, title: str) -> None:
    """Tracking and formation errors [m] of every law against time, log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True, constrained_layout=True)
    for name, traj in trajs.items():
        axes[0].semilogy(traj.t, traj.tracking_error(), label=name)
        axes[1].semilogy(traj.t, traj.agreement_error(), label=name)
    axes[0].set_title("tracking: max_i |p_i - d_i - p_0(t)|")
    axes[1].set_title("formation: max_ij |(p_i - d_i) - (p_j - d_j)|")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("error [m]")
    axes[0].legend()
    fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--t-final", type=_positive, default=None, help="horizon [s] (file: 30)")
    parser.add_argument("--dt", type=_positive, default=None, help="RK4 step [s] (file: 0.002)")
    parser.add_argument(
        "--delays", type=float, default=None, help="delay on every edge [s] (file: 0.2)"
    )
    parser.add_argument("--only-file-law", action="store_true", help="run the tracking law only")
    parser.add_argument("--out", type=Path, default=None, help="write the outputs into this folder")
    parser.add_argument("--html", action="store_true", help="with --out: the 3D playback page")
    parser.add_argument("--force", action="store_true", help="write into a non-lagcons folder")
    args = parser.parse_args()
    scenario = lagcons.load_scenario(SCENARIO)
    if args.t_final is not None:
        scenario = scenario.with_t_final(args.t_final)
    changes: dict[str, Any] = {}
    if args.dt is not None:
        changes["dt"] = args.dt
    if args.delays is not None:
        changes["delays"] = args.delays or None
    scenario = dataclasses.replace(scenario, **changes)
    try:
        folder = None
        if args.out is not None:
            folder = OutputFolder(
                args.out, force=args.force, hint="another --out", force_hint="--force"
            )
        built = scenario.build()
        chosen = laws(built)
        if args.only_file_law:
            chosen = {"task_tracking": chosen["task_tracking"]}
        trajs, walls = {}, {}
        for name, law in chosen.items():
            wall0 = time.perf_counter()
            trajs[name] = run(built, law)
            walls[name] = time.perf_counter() - wall0
            print(f"{name}: {walls[name]:.1f} s wall", flush=True)
        text = table(trajs, walls)
        delays = "no delays" if scenario.delays is None else f"{scenario.delays:g} s delays"
        title = (
            f"{scenario.name}: 2 UR5, 2 panda, 2 planar arms; circling leader; paper's "
            f"switching; {delays}; dt = {1e3 * scenario.dt:g} ms"
        )
        print(title)
        print(text)
        if folder is not None:
            main_traj = trajs["task_tracking"]
            summary = lagcons.summarize(main_traj)
            summary["scenario"] = scenario.name
            writers: dict[str, Callable[[Path], Any]] = {
                FIGURE: lambda p: draw_figure(trajs, p, title),
                TABLE: lambda p: p.write_text(title + "\n\n" + text + "\n", encoding="utf-8"),
                CSV: lambda p: p.write_text(csv_text(trajs), encoding="utf-8"),
                "trajectory.npz": lambda p: main_traj.save(p),
                "summary.txt": lambda p: p.write_text(
                    lagcons.format_summary(summary) + "\n", encoding="utf-8"
                ),
            }
            if args.html:
                writers["playback.html"] = lambda p: lagcons.export_html(
                    main_traj,
                    built.robots,
                    p,
                    base_placements=built.base_placements,
                    title=f"lagcons: {scenario.name}",
                )
            for path in folder.write_files(writers):
                print("wrote", path)
    except lagcons.LagconsError as exc:  # a folder in the way, a bad file: one line, exit 1
        raise SystemExit(f"{Path(__file__).name}: {exc}") from None


if __name__ == "__main__":
    main()
