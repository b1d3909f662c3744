"""The ``lagcons`` command's line: :func:`_parser` builds its argparse parser.

Its subcommands (run, demo, check, play, sweep, plot-study), their options
(shared ones through ``_*_option(s)`` helpers), the help's epilog, and the argparse
types of the options (:func:`_positive_float`, :func:`_positive_int`). Nothing
heavy is imported: ``lagcons --help`` stays light.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import __version__
from .loops.backends import BACKENDS

_EPILOG = """\
conventions: robots are numbered from 0; an edge (i, j) means robot i receives
from robot j; SI units (rad, m, s, N m). Scenario format: see the docstring of
lagcons.scenario (python -c "import lagcons.scenario as s; help(s)") or the
shipped files in lagcons/scenario/shipped/.

examples:
  lagcons demo                               # the paper's two simulations -> lagcons-demo/
  lagcons run my.toml --out runs/my --html   # a scenario, with a 3D playback page
  lagcons check my.toml                      # only the joint-connectivity check
  lagcons play runs/my                       # a finished run in the live MeshCat viewer
  lagcons sweep study.toml --out runs/study  # a parameter study on Dask (resumable)
  lagcons plot-study runs/study              # redraw a study's figures

output folders: --out must name a new folder, an empty one, or one lagcons
wrote (it keeps a manifest, .lagcons-manifest.json, of its files); only the
unchanged files lagcons wrote are replaced, your other files and folders are
kept, and a run that would replace one of yours is refused before it starts.
The new output replaces the old one at once (one rename). Any other folder is
refused unless --force (adds the outputs beside what is there).

exit codes: 0 success; 1 error (one line on stderr; --debug for the
traceback); 2 bad command line; 130/143/129 stopped by SIGINT/SIGTERM/SIGHUP
(the line says which outputs are complete; the others are untouched; no
temporary files left).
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
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser(
        "run",
        help="run a scenario file and write its outputs",
        description=(
            "Print the joint-connectivity check, simulate with a progress bar, and write "
            "into the output folder: trajectory.npz, summary.json, summary.txt, "
            "scenario.toml (the scenario as it ran), graphs.png, positions.png, torques.png, "
            "convergence.png and, with --html, playback.html. Outputs are written into a "
            "temporary folder and swapped into place at once, when complete. An existing "
            "output folder must be an earlier lagcons output (only its unchanged lagcons files "
            "are replaced; yours are kept) unless --force. When the topology fails the "
            "joint-connectivity condition a warning goes to stderr (even with --quiet) and the "
            "run proceeds. Exit codes: "
            "0 done, 1 error, 2 usage, 130/143/129 stopped by SIGINT/SIGTERM/SIGHUP."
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
            "Run the shipped scenarios paper_switching (Simulation 1 in the paper's form: six "
            "horizontal 2-link arms with 3 parameters each, random switching among three graphs "
            "every 50 ms) and paper_switching_delays "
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
    _force_option(demo)
    _debug_option(demo)
    _page_options(demo)
    _kernel_options(demo)
    _check_step_option(demo)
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
    _debug_option(check)

    play = sub.add_parser(
        "play",
        help="open a finished run in the live MeshCat viewer",
        description=(
            "Load DIR/trajectory.npz and DIR/scenario.toml (written by 'lagcons run') and "
            "replay the run in a MeshCat viewer served on 127.0.0.1 only. Ctrl-C stops the "
            "server (exit code 0); so do SIGTERM and SIGHUP (exit codes 143, 129) and the "
            "death of this process (the server watches it): no listener is left behind."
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
    _page_options(play)
    _debug_option(play)

    sweep = sub.add_parser(
        "sweep",
        help="run a study (grid, repeats, samples of a scenario) on a Dask cluster",
        description=(
            "Validate every run of a study file, then run those not finished yet in the "
            "study folder on Dask: a local cluster of single-threaded worker processes "
            "(one per core, or --workers) started and stopped here, listening on 127.0.0.1 "
            "only, with its scratch space in a private temporary folder and no dashboard "
            "unless --dashboard, or the cluster of --scheduler (tcp://HOST:PORT). Each "
            "finished run's row is written at once to DIR/runs/; a rerun "
            "skips finished runs; Ctrl-C or SIGTERM loses only the runs in flight. Then "
            "writes DIR/study.parquet and the figures. A folder of another (or a changed) "
            "study file is refused unless --force."
        ),
    )
    sweep.add_argument("study", type=Path, help="the study file (.toml)")
    sweep.add_argument("--out", type=Path, required=True, help="the study folder")
    sweep.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler, tcp://HOST:PORT"
    )
    sweep.add_argument(
        "--workers", type=int, default=None, metavar="N", help="local workers (default: cores)"
    )
    sweep.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the local cluster's Dask dashboard (on 127.0.0.1; its address is printed)",
    )
    sweep.add_argument("--quiet", action="store_true", help="no progress line, no summary")
    _force_option(sweep)
    _debug_option(sweep)

    plot_study = sub.add_parser(
        "plot-study",
        help="redraw a study's table and figures from its rows",
        description="Rewrite DIR/study.parquet and the figures of a study folder from DIR/runs/.",
    )
    plot_study.add_argument("dir", type=Path, help="a folder written by 'lagcons sweep'")
    _debug_option(plot_study)
    return p


def _debug_option(p: argparse.ArgumentParser) -> None:
    # SUPPRESS: `lagcons --debug run ...` and `lagcons run ... --debug` both work
    p.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
    )


def _force_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an output folder lagcons did not write (files of the same names "
        "are replaced; nothing else is touched)",
    )


# the page's preset views: lagcons.viz.playback.page._VIEWS (not imported: `lagcons --help`
# stays light; tests/test_cli.py holds the two equal)
_PAGE_VIEWS = ("auto", "iso", "front", "side", "top")


def _page_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--loop", action="store_true", help="the playback page replays in a loop")
    p.add_argument(
        "--allow-outside-meshes",
        action="store_true",
        help="embed mesh files a URDF names outside its folder and package directories "
        "(refused otherwise: the page is shared)",
    )
    p.add_argument(
        "--no-autoplay",
        dest="autoplay",
        action="store_false",
        help="the playback page opens paused at the start",
    )
    p.add_argument(
        "--view",
        choices=_PAGE_VIEWS,
        default="auto",
        help="the playback page's first camera view (default auto: top for arms moving in "
        "horizontal planes, else iso)",
    )
    p.add_argument(
        "--ortho",
        dest="orthographic",
        action="store_true",
        help="the playback page opens with an orthographic camera (no perspective)",
    )


def _common_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--html", action="store_true", help="also write playback.html (offline MeshCat page)"
    )
    _page_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar, no tables")
    p.add_argument(
        "--t-final", type=float, default=None, metavar="T", help="override the horizon [s]"
    )
    _kernel_options(p)
    _check_step_option(p)
    _force_option(p)
    _debug_option(p)


def _check_step_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--check-step",
        type=_positive_float,
        nargs="?",
        const=True,
        default=None,
        metavar="WINDOW",
        help="run again at dt/2 (the whole run, or [0, WINDOW] s) and add max |q(dt) - q(dt/2)| "
        "and the headline numbers at both steps to the summary; a warning on stderr when the "
        "difference exceeds 1e-4 (default: the scenario's check_step key)",
    )


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not a window > 0 [s]")
    return value


def _kernel_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend",
        choices=("auto", *BACKENDS),
        default="auto",
        help="the closed loop's path (default auto: the first the controller offers, in the "
        "order compiled (its C++ form, when the kernel is built), numpy (its fleet form), "
        "per_robot (its per-robot methods))",
    )
    p.add_argument(
        "--threads",
        type=_positive_int,
        default=None,
        metavar="N",
        help="threads of the compiled kernel (default: the machine's cores)",
    )


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer (1, 2, ...)") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive integer (1, 2, ...)")
    return value
