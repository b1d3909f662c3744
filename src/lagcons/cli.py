"""The ``lagcons`` command: run scenario files, the paper's demo, checks and 3D playback.

``main(argv)`` returns the exit code (:data:`EXIT_CODES`): 0 on success; 1 on
an error (one line on stderr, no traceback: a bad file or value, a refused
output folder, a failed ``check``, a diverged run); 2 on a command-line error
(argparse); 128 + the signal's number when stopped by SIGINT (130), SIGTERM
(143) or SIGHUP (129), whenever the signal comes: the line says which output
folders are complete (the new output, moved in whole) and that the others are
untouched; no temporary file is left. ``lagcons play`` exits 0 when stopped
with Ctrl-C, its documented way to stop. ``--debug`` shows the traceback of an
error. Everything printed goes through :func:`printable`: names and values
never reach the terminal as escape sequences.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

from . import __version__
from .errors import LagconsError
from .loops.backends import BACKENDS

__all__ = ["main", "printable", "DEMO_SCENARIOS", "EXIT_CODES"]

EXIT_CODES = {
    0: "success",
    1: "an error (one line on stderr): bad input, refused output, failed check, diverged run",
    2: "a command-line error",
    129: "stopped by SIGHUP",
    130: "stopped by SIGINT (Ctrl-C)",
    143: "stopped by SIGTERM",
}
"""What each exit code of ``lagcons`` means."""

DEMO_SCENARIOS = ("paper_switching", "paper_switching_delays")
"""The shipped scenarios ``lagcons demo`` runs: the paper's Simulations 1 and 2."""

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
    from .study.run import check_scheduler_address, silence_distributed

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


#: characters a terminal acts on: C0 controls but newline and tab, DEL, C1 controls, and
#: the bidirectional overrides and isolates that reorder what is shown
_UNPRINTABLE = re.compile(
    "[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]"
)


def printable(text: str) -> str:
    """``text`` with every character a terminal would act on (escape sequences, carriage
    returns, backspaces, bidirectional overrides) written as ``\\xNN`` / ``\\uNNNN``."""
    return _UNPRINTABLE.sub(
        lambda m: f"\\x{ord(m[0]):02x}" if ord(m[0]) < 0x100 else f"\\u{ord(m[0]):04x}", text
    )


class _TerminalText:
    """A text stream that shows names and values as text: :func:`printable` on every
    write, except a carriage return that starts one (lagcons's progress lines)."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        head = "\r" if text.startswith("\r") else ""
        self._stream.write(head + printable(text[len(head) :]))
        return len(text)

    def __getattr__(self, name: str) -> Any:  # flush, isatty, fileno, encoding, ...
        return getattr(self._stream, name)


@contextmanager
def _terminal_text() -> Iterator[None]:
    """sys.stdout and sys.stderr as :class:`_TerminalText` for the block (then restored)."""
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _TerminalText(out), _TerminalText(err)  # type: ignore[assignment]
    try:
        yield
    finally:
        sys.stdout, sys.stderr = out, err


class _Stopped(BaseException):
    """SIGTERM or SIGHUP, raised in the main thread so that cleanup code runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _Interrupted(KeyboardInterrupt):
    """SIGINT: a KeyboardInterrupt (code that stops on Ctrl-C keeps working)."""

    signum = signal.SIGINT


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class _Signals:
    """The stop signals of one command: each is recorded; the first is raised in the main
    thread (:class:`_Interrupted`, :class:`_Stopped`) so that clean-up code runs, and
    raised again only if that one was swallowed (an exception raised inside a finalizer
    or an import is lost or turned into another). Whatever the command then does, its
    exit code and line are the signal's: :meth:`received` is checked at the end."""

    def __init__(self) -> None:
        self.seen: list[int] = []
        self.raising = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        from . import _io

        self.seen.append(signum)
        if _io.deferring():  # moving outputs into place, starting a cluster: after that
            _io.defer(signum)
            return
        if self.raising:
            return  # the clean-up of the first one is under way
        self.raising = True
        raise _Interrupted() if signum == signal.SIGINT else _Stopped(signum)

    def unraisable(self, hook: Any) -> Any:
        """A sys.unraisablehook that drops (and re-arms for) a swallowed stop."""

        def unraisable(info: Any) -> None:
            if isinstance(info.exc_value, (_Stopped, _Interrupted)):
                self.raising = False  # lost in a finalizer: the next signal raises again
                return
            hook(info)

        return unraisable

    @contextmanager
    def installed(self, for_exit: bool) -> Iterator[None]:
        """Our handlers for the block; then the signals are blocked, those pending are
        collected, and the old handlers come back. With ``for_exit`` (the process exits
        next) they are ignored instead, in every thread, through the interpreter's
        finalization (which resets handlers to the default but keeps SIG_IGN): a signal
        once the command is done can no longer kill the process without its line."""
        old: dict[signal.Signals, Any] = {}
        for stop in _STOP_SIGNALS:
            try:
                old[stop] = signal.signal(stop, self.handler)
            except (ValueError, OSError):  # not the main thread, or no such signal
                pass
        hook = sys.unraisablehook
        sys.unraisablehook = self.unraisable(hook)
        from . import _early

        self.seen.extend(_early.received)  # while Python was importing lagcons
        _early.received.clear()
        try:
            yield
        finally:
            self.raising = True  # from here on a signal is only recorded
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
            while (info := signal.sigtimedwait(_STOP_SIGNALS, 0)) is not None:
                self.seen.append(info.si_signo)
            for stop, handler in old.items():
                signal.signal(stop, signal.SIG_IGN if for_exit else handler)
            sys.unraisablehook = hook
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def received(self) -> int | None:
        """The first stop signal of the command, or None."""
        return self.seen[0] if self.seen else None


def _after_stop(command: str) -> str:
    """What a stopped command leaves, for its line: which outputs are complete."""
    from . import _phase

    if command == "play":
        return "the viewer is closed"
    if command == "sweep":
        return "the finished runs' rows are kept: rerun the command to continue"
    done = _phase.written()
    if not done:
        return "no output folder was changed (no partial output was kept)"
    where = ", ".join(repr(str(p)) for p in done)
    rest = (
        "; the other is untouched" if command == "demo" and len(done) < len(DEMO_SCENARIOS) else ""
    )
    return f"the new output is complete in {where}{rest}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lagcons`` console script; returns the exit code (:data:`EXIT_CODES`).

    Called without ``argv`` (the console script, ``python -m lagcons.cli``), the stop
    signals are ignored once the command is done and its line decided: the process
    exits with that code, never killed silently on its way out.
    """
    with _terminal_text():
        return _main(argv, for_exit=argv is None)


def _main(argv: Sequence[str] | None, *, for_exit: bool) -> int:
    from . import _phase

    args = _parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    name = f"lagcons {args.command}"
    signals = _Signals()
    _phase.start()

    def fail(text: str) -> int:
        if debug:
            traceback.print_exc()
        print(f"{name}: error: {text}", file=sys.stderr, flush=True)
        return 1

    try:
        with signals.installed(for_exit):
            try:
                code = None if signals.seen else _COMMANDS[args.command](args)
            except (_Stopped, _Interrupted):
                code = None
            except BaseException as exc:  # caused by a stop signal inside an import, ...
                if not signals.seen and not isinstance(exc, KeyboardInterrupt):
                    raise
                code = None
    except LagconsError as exc:
        return fail(" ".join(str(exc).split()))
    except KeyboardInterrupt:  # a SIGINT raised outside our handler
        signals.seen.append(signal.SIGINT)
        code = None
    except MemoryError:
        return fail(
            "out of memory; record fewer samples (record_every), shorten t_final or run "
            "fewer robots"
        )
    except OSError as exc:
        where = f" {exc.filename!r}" if exc.filename else ""
        return fail(f"{exc.strerror or exc}{where}")
    except Exception as exc:  # a bug: still one line, with a way to see more
        return fail(
            f"internal error {type(exc).__name__}: {exc} (a bug in lagcons; rerun with "
            "--debug for the traceback)"
        )
    sig = signals.received()
    if sig is None:
        assert code is not None
        return code
    if args.command == "play" and sig == signal.SIGINT:  # its documented way to stop
        print("lagcons play: stopped; the viewer is closed", file=sys.stderr, flush=True)
        return 0
    what = (
        "interrupted (SIGINT)" if sig == signal.SIGINT else f"stopped by {signal.Signals(sig).name}"
    )
    print(f"{name}: {what}; {_after_stop(args.command)}", file=sys.stderr, flush=True)
    return 128 + sig


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
