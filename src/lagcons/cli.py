"""The ``lagcons`` command: run scenario files, the paper's demo, checks and 3D playback.

``main(argv)`` returns the exit code: 0 on success, 1 when a run or check
fails on a lagcons error (one line on stderr, no traceback), 2 on a command
line error (argparse), 130 on Ctrl-C (nothing half-written is left behind).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .errors import LagconsError

__all__ = ["main", "DEMO_SCENARIOS"]

DEMO_SCENARIOS = ("paper_switching", "paper_switching_delays")
"""The shipped scenarios ``lagcons demo`` runs: the paper's Simulations 1 and 2."""

_EPILOG = """\
conventions: robots are numbered from 0; an edge (i, j) means robot i receives
from robot j; SI units (rad, m, s, N m). Scenario format: see the docstring of
lagcons.scenario (python -c "import lagcons.scenario as s; help(s)") or the
shipped files in lagcons/scenarios/.

examples:
  lagcons demo                               # the paper's two simulations -> lagcons-demo/
  lagcons run my.toml --out runs/my --html   # a scenario, with a 3D playback page
  lagcons check my.toml                      # only the joint-connectivity check
  lagcons play runs/my                       # a finished run in the live MeshCat viewer
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lagcons",
        description=(
            "Consensus of networked Lagrangian systems (H. Wang, 'Dynamic Feedback for "
            "Consensus of Networked Lagrangian Systems'): simulate fleets of robot arms "
            "under directed, switching, delayed graphs and the dynamic-feedback adaptive "
            "controller; write trajectories, summaries, figures and 3D playback pages."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"lagcons {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser(
        "run",
        help="run a scenario file and write its outputs",
        description=(
            "Print the joint-connectivity check, simulate with a progress bar, and write "
            "into the output folder: trajectory.npz, summary.json, summary.txt, "
            "scenario.toml (a copy), graphs.png, positions.png, torques.png, "
            "convergence.png and, with --html, playback.html. Outputs are written into a "
            "temporary folder and moved into place only when complete; an existing output "
            "folder is replaced."
        ),
    )
    run.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: lagcons-runs/<scenario name>)",
    )
    _common_run_options(run)

    demo = sub.add_parser(
        "demo",
        help="the paper's Simulation 1 and Simulation 2 (shipped scenarios)",
        description=(
            "Run the shipped scenarios paper_switching (Simulation 1: six 2-link arms, "
            "random switching among three graphs every 50 ms) and paper_switching_delays "
            "(Simulation 2: the same with 1 s delays), each into its own subfolder of the "
            "output folder, with figures, summaries and playback pages."
        ),
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=Path("lagcons-demo"),
        help="output folder (default: ./lagcons-demo)",
    )
    demo.add_argument(
        "--no-html", dest="html", action="store_false", help="do not write playback.html"
    )
    demo.add_argument("--quiet", action="store_true", help="no progress bar, no tables")
    demo.add_argument(
        "--t-final",
        type=float,
        default=None,
        metavar="T",
        help="override the horizon of both simulations [s] (default: the files', 20 s and 40 s)",
    )

    check = sub.add_parser(
        "check",
        help="print the joint-connectivity check of a scenario (no simulation)",
        description=(
            "Validate a scenario file, load its robots and print the paper's "
            "joint-connectivity check of its topology on [0, t_final). Exit code 0 "
            "when the condition holds, 1 when it fails or the file is invalid."
        ),
    )
    check.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    check.add_argument("--t-final", type=float, default=None, metavar="T", help="horizon [s]")

    play = sub.add_parser(
        "play",
        help="open a finished run in the live MeshCat viewer",
        description=(
            "Load DIR/trajectory.npz and DIR/scenario.toml (written by 'lagcons run') and "
            "replay the run in a MeshCat viewer served on 127.0.0.1 only; Ctrl-C stops the "
            "server."
        ),
    )
    play.add_argument("dir", type=Path, help="a folder written by 'lagcons run' or 'lagcons demo'")
    play.add_argument("--fps", type=float, default=50.0, help="frames per second (default 50)")
    play.add_argument(
        "--no-browser", dest="browser", action="store_false", help="do not open a web browser"
    )
    play.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="stop the viewer after this many seconds (default: wait for Ctrl-C)",
    )
    return p


def _common_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--html", action="store_true", help="also write playback.html (offline MeshCat page)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no tables")
    p.add_argument(
        "--t-final", type=float, default=None, metavar="T", help="override the horizon [s]"
    )


def _load(path: Path, t_final: float | None):  # noqa: ANN202 - returns a Scenario
    from .scenario import load_scenario

    scenario = load_scenario(path)
    return scenario if t_final is None else scenario.with_t_final(t_final)


def _cmd_run(args: argparse.Namespace) -> int:
    from .scenario import run_scenario

    scenario = _load(args.scenario, args.t_final)
    out = args.out if args.out is not None else Path("lagcons-runs") / scenario.name
    run_scenario(scenario, out, html=args.html, quiet=args.quiet)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .scenario import load_scenario, run_scenario, shipped_scenario

    for name in DEMO_SCENARIOS:
        scenario = load_scenario(shipped_scenario(name))
        if args.t_final is not None:
            scenario = scenario.with_t_final(args.t_final)
        run_scenario(scenario, args.out / name, html=args.html, quiet=args.quiet)
    if not args.quiet:
        print(f"demo: both simulations written under {args.out.absolute()}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from .connectivity import check_joint_connectivity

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
    from .playback import play
    from .scenario import load_scenario
    from .trajectory import Trajectory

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
    viewer = play(
        traj,
        built.robots,
        fps=args.fps,
        base_placements=built.base_placements,
        open_browser=args.browser,
    )
    with viewer:
        print(f"lagcons play: {scenario.name} at {viewer.web_url} (Ctrl-C to stop)", flush=True)
        deadline = None if args.seconds is None else time.monotonic() + args.seconds
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    return 0


_COMMANDS = {"run": _cmd_run, "demo": _cmd_demo, "check": _cmd_check, "play": _cmd_play}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lagcons`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except LagconsError as exc:
        print(f"lagcons {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"lagcons {args.command}: interrupted; no partial output was kept", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
