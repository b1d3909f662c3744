"""The ``lagcons`` command's subcommands: one ``_cmd_NAME(args) -> exit code`` each.

:data:`_COMMANDS` maps each subcommand's name to its function (run, demo, check,
play, sweep, plot-study); :data:`DEMO_SCENARIOS` are the scenarios ``lagcons demo``
runs. Each function imports what it needs when it runs, so that the command starts
fast; errors are raised (:class:`~lagcons.errors.LagconsError`) and said in one line
by :func:`lagcons.cli.main`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DEMO_SCENARIOS = ("paper_switching", "paper_switching_delays")
"""The shipped scenarios ``lagcons demo`` runs: the paper's Simulations 1 and 2."""


def _load(path: Path, t_final: float | None):  # noqa: ANN202 - returns a Scenario
    from .scenario import load_scenario

    scenario = load_scenario(path)
    return scenario if t_final is None else scenario.with_t_final(t_final)


def _cmd_run(args: argparse.Namespace) -> int:
    from .scenario import run_scenario

    scenario = _load(args.scenario, args.t_final)
    out = args.out if args.out is not None else Path("lagcons-runs") / scenario.name
    run_scenario(scenario, out, **_run_options(args))
    return 0


def _run_options(args: argparse.Namespace) -> dict:
    """The options of run and demo that go to run_scenario."""
    names = ("html", "quiet", "force", "loop", "autoplay", "view", "orthographic", "backend")
    return {
        name: getattr(args, name)
        for name in (*names, "threads", "check_step", "allow_outside_meshes")
    }


def _cmd_demo(args: argparse.Namespace) -> int:
    from ._io import OutputFolder
    from .scenario import load_scenario, run_scenario, shipped_scenario
    from .scenario.run import run_outputs

    scenarios = []
    for name in DEMO_SCENARIOS:
        scenario = load_scenario(shipped_scenario(name))
        if args.t_final is not None:
            scenario = scenario.with_t_final(args.t_final)
        # refuse a bad output folder before the first simulation, not after it
        OutputFolder(
            args.out / name,
            force=args.force,
            names=run_outputs(html=args.html),
            known=run_outputs(html=True),
            hint="another --out",
            force_hint="--force",
        )
        scenarios.append((name, scenario))
    for name, scenario in scenarios:
        run_scenario(scenario, args.out / name, **_run_options(args))
    if not args.quiet:
        print(f"demo: both simulations written under {args.out.absolute()}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from .network.connectivity import check_joint_connectivity

    scenario = _load(args.scenario, args.t_final)
    report = check_joint_connectivity(scenario.build_topology(), scenario.t_final)
    print(report)
    return 0 if report.ok else 1


def _recorded_scenario_dir(summary_path: Path) -> str | None:
    """The ``scenario_dir`` a run's summary.json records (None without a summary)."""
    import json

    from .errors import InvalidArgumentError

    if not summary_path.exists():
        return None
    valid = "a summary.json written by 'lagcons run'"
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    # UnicodeDecodeError and JSONDecodeError are ValueErrors
    except (OSError, ValueError, RecursionError) as exc:
        raise InvalidArgumentError(
            f"cannot read {str(summary_path)!r}: {exc}", value=str(summary_path), valid=valid
        ) from exc
    base_dir = summary.get("scenario_dir") if isinstance(summary, dict) else None
    if not isinstance(summary, dict) or not isinstance(base_dir, (str, type(None))):
        raise InvalidArgumentError(
            f"{str(summary_path)!r} is not a run summary (a JSON object whose scenario_dir "
            "is a folder)",
            value=str(summary_path),
            valid=valid,
        )
    return base_dir


def _cmd_play(args: argparse.Namespace) -> int:
    from .errors import ScenarioError
    from .scenario import load_scenario
    from .sim.trajectory import Trajectory
    from .viz.playback import LiveViewer, play

    # every file of the run is read and checked before the viewer starts
    folder: Path = args.dir
    traj = Trajectory.load(folder / "trajectory.npz")
    base_dir = _recorded_scenario_dir(folder / "summary.json")
    scenario_path = folder / "scenario.toml"
    try:
        scenario = load_scenario(scenario_path, base_dir=base_dir)
    except (OSError, UnicodeDecodeError) as exc:  # load_scenario lets these through
        raise ScenarioError(f"cannot read it: {exc}", file=str(scenario_path)) from exc
    built = scenario.build()
    from .viz.playback.meshes import mesh_files

    mesh_files(built.robots, allow_outside=args.allow_outside_meshes)  # before the server
    # the server first, its address printed at once; then the scene (seconds for big fleets)
    with LiveViewer() as viewer:
        try:
            # inside the try: a Ctrl-C as soon as the address shows is a stop, not an error
            print(f"lagcons play: {scenario.name} at {viewer.web_url} (Ctrl-C to stop)", flush=True)
            play(
                traj,
                built.robots,
                fps=args.fps,
                base_placements=built.base_placements,
                title=f"lagcons: {scenario.name}",
                loop=args.loop,
                autoplay=args.autoplay,
                view=args.view,
                orthographic=args.orthographic,
                open_browser=args.browser,
                viewer=viewer,
                allow_outside_meshes=args.allow_outside_meshes,
            )
            deadline = None if args.seconds is None else time.monotonic() + args.seconds
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass  # Ctrl-C is the documented way to stop the viewer (main says so): not an error
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .study import read_study, run_study
    from .study.cluster import check_scheduler_address, silence_distributed

    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)  # before anything is read
    silence_distributed()  # for the rest of the process: errors are said in one line
    study = read_study(args.study)
    if not args.quiet:
        print(f"study {study.name}: {len(study.runs)} runs over {', '.join(study.axes) or '-'}")
    res = run_study(
        study,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        force=args.force,
        progress=False if args.quiet else None,
        dashboard=args.dashboard,
        on_dashboard=lambda url: print(f"dask dashboard: {url}", flush=True),
    )
    if not args.quiet:
        print(
            f"study {study.name}: {res.total} runs: {res.ok} ok, {res.failed} failed, "
            f"{res.skipped} skipped as finished; {res.wall_time:.1f} s; wrote {res.out_dir}"
        )
    return 0


def _cmd_plot_study(args: argparse.Namespace) -> int:
    import warnings

    from .study.table import write_outputs

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        files = write_outputs(args.dir)
    for w in caught:  # rows left out: said on stderr, one line each
        print(f"lagcons plot-study: warning: {w.message}", file=sys.stderr, flush=True)
    print(f"wrote {', '.join(files)} in {args.dir}")
    return 0


_COMMANDS = {
    "run": _cmd_run,
    "demo": _cmd_demo,
    "check": _cmd_check,
    "play": _cmd_play,
    "sweep": _cmd_sweep,
    "plot-study": _cmd_plot_study,
}
