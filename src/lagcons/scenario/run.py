"""Running a scenario into an output folder (the ``lagcons run`` command)."""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import OutputError
from .parse import Scenario

__all__ = ["RunResult", "run_scenario", "run_outputs"]

#: The files every run writes (beside the figures and the page).
RUN_FILES = ("trajectory.npz", "summary.json", "summary.txt", "scenario.toml")
PAGE = "playback.html"


def run_outputs(*, html: bool, figures: bool = True, link: bool = False) -> tuple[str, ...]:
    """The names of the files :func:`run_scenario` writes into its folder (``link``: the
    link figure of a run with delays or sampled links)."""
    names = list(RUN_FILES)
    if figures:
        from ..viz.link_plot import LINK_FIGURE
        from ..viz.plots import RUN_FIGURES

        names += RUN_FIGURES
        names += [LINK_FIGURE] if link else []
    return (*names, *((PAGE,) if html else ()))


@dataclass(frozen=True)
class RunResult:
    """What :func:`run_scenario` produced: the output folder, trajectory, summary and files."""

    out_dir: Path
    trajectory: Any
    summary: dict[str, Any]
    files: tuple[str, ...]


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, flush=True)


def run_scenario(
    scenario: Scenario,
    out_dir: str | os.PathLike[str],
    *,
    html: bool = False,
    quiet: bool = False,
    figures: bool = True,
    force: bool = False,
    loop: bool = False,
    autoplay: bool = True,
    view: str = "auto",
    orthographic: bool = False,
    backend: str = "auto",
    threads: int | None = None,
    check_step: bool | float | None = None,
    allow_outside_meshes: bool = False,
) -> RunResult:
    """Run a scenario and write its outputs into the folder ``out_dir``.

    Prints the joint-connectivity check, runs with a progress bar (unless
    ``quiet``), then writes ``trajectory.npz``, ``summary.json``,
    ``summary.txt``, ``scenario.toml`` (the scenario as it ran:
    :meth:`~lagcons.Scenario.record_text`), the PNG figures (unless
    ``figures=False``) and, with ``html``, ``playback.html``, plus the folder's
    manifest (:mod:`lagcons._io`); ``loop``, ``autoplay``, ``view`` and
    ``orthographic`` are the playback page's options (:func:`lagcons.export_html`;
    checked before the run); ``backend`` and ``threads`` go to
    :func:`lagcons.simulate` (the summary says what ran). ``check_step``
    (default: the scenario's ``check_step`` key) runs the scenario again at dt/2
    (True: the whole run; a number: the window [0, check_step] s) and adds the
    step-doubling estimate to the summary (:mod:`lagcons.sim.step_check`); when it
    exceeds its tolerance a warning goes to stderr even with ``quiet``. With
    ``html``, the mesh files the page will embed are checked before the run (one from
    outside a robot's folders is refused unless ``allow_outside_meshes``:
    :mod:`lagcons.viz.playback.meshes`) and listed in the summary. When the
    joint-connectivity condition fails, a warning goes to stderr even with
    ``quiet`` (the run still proceeds: a failing network is a legitimate
    experiment).

    ``out_dir`` must be new, empty, or an earlier lagcons output (its manifest
    lists what lagcons wrote): then only the files lagcons wrote are replaced,
    and anything else in it is kept. Any other folder, a file, a link or a path
    under a file is refused before the run (:class:`~lagcons.errors.OutputError`)
    unless ``force=True``, which adds the outputs beside what is there
    (replacing only files of the same names). Everything is written into a
    temporary folder beside ``out_dir`` and moved into place only when
    complete: on any error, Ctrl-C or SIGTERM, ``out_dir`` is left as it was
    and no temporary file remains.
    """
    from .. import _phase
    from .._io import OutputFolder
    from ..network.connectivity import check_joint_connectivity
    from ..sim.simulate import simulate
    from ..sim.summary import format_summary, summarize

    if html:
        from ..viz.playback.page import _page_options

        _page_options(loop, autoplay, view, orthographic)  # bad options fail before the run
    _phase.enter("run.setup")
    record = scenario.record_text()
    has_link = scenario.delays is not None or scenario.communication is not None
    folder = OutputFolder(
        out_dir,
        force=force,
        names=run_outputs(html=html, figures=figures, link=has_link),
        known=run_outputs(html=True, link=True),
        hint="another folder (--out NEW)",
        force_hint="--force",
    )
    staging = folder.staging()  # claims the folder, proves the location writable
    try:
        built = scenario.build()
        meshes = None
        if html:  # before the run: a mesh the page may not carry is refused now
            from ..viz.playback.meshes import mesh_files

            meshes = mesh_files(built.robots, allow_outside=allow_outside_meshes)
        report = check_joint_connectivity(built.topology, scenario.t_final)
        robots_word = "robot" if scenario.n_robots == 1 else "robots"
        _say(
            quiet,
            f"{scenario.name}: {scenario.n_robots} {robots_word}, t_final = {scenario.t_final:g} s",
        )
        _say(quiet, str(report))
        if not report.ok:
            print(
                f"warning: {scenario.name}: the joint-connectivity condition of Theorem 1 fails "
                f"on [0, {scenario.t_final:g}) s: consensus is not guaranteed (running anyway)",
                file=sys.stderr,
                flush=True,
            )
        _phase.enter("run.integrate")
        wall0 = time.perf_counter()
        traj = simulate(
            built.robots,
            built.controller,
            built.topology,
            progress=False if quiet else None,
            backend=backend,  # type: ignore[arg-type]  # simulate checks it
            threads=threads,
            **built.simulate_kwargs,
        )
        wall = time.perf_counter() - wall0
        step = _check_step(scenario, built, traj, check_step, quiet, backend, threads)
        summary = summarize(traj, wall_time=wall, step_check=step)
        summary["scenario"] = scenario.name
        summary["scenario_dir"] = str(scenario.path.parent.resolve())
        summary["connectivity_ok"] = bool(report.ok)
        summary["parameter_basis"] = [
            "structural" if r.basis is None else r.basis.name for r in built.robots
        ]
        if scenario.overrides:
            summary["overrides"] = dict(scenario.overrides)
        if meshes is not None:
            summary["meshes"] = meshes  # the files the page embeds
        text = format_summary(summary)

        _phase.enter("run.write")
        try:
            traj.save(staging / "trajectory.npz")
            (staging / "summary.json").write_text(
                json.dumps(summary, indent=2) + "\n", encoding="utf-8"
            )
            (staging / "summary.txt").write_text(text + "\n", encoding="utf-8")
            (staging / "scenario.toml").write_text(record, encoding="utf-8")
            if figures:
                from ..viz.plots import save_run_figures

                _say(quiet, "writing figures ...")
                save_run_figures(  # force: our own staging folder
                    traj,
                    staging,
                    title=scenario.name,
                    force=True,
                    base_placements=built.base_placements,
                    link=has_link,
                )
            if html:
                from ..viz.playback import export_html

                _say(quiet, "writing playback.html ...")
                export_html(
                    traj,
                    built.robots,
                    staging / PAGE,
                    base_placements=built.base_placements,
                    title=f"lagcons: {scenario.name}",
                    loop=loop,
                    autoplay=autoplay,
                    view=view,
                    orthographic=orthographic,
                    allow_outside_meshes=allow_outside_meshes,
                )
        except OutputError as exc:  # a writer's own error for a file of the staging folder
            if isinstance(exc.__cause__, OSError):
                raise exc.__cause__ from exc  # (a full disk): said as the outputs' below
            raise
        files = folder.commit(staging)
    except OSError as exc:
        folder.discard(staging)
        raise OutputError(
            f"cannot write the outputs of {scenario.name!r} beside {str(folder.path)!r}: "
            f"{exc.strerror or exc}; the folder is untouched",
            value=str(folder.path),
            valid="a writable folder with free space",
        ) from exc
    except BaseException:
        folder.discard(staging)
        raise
    for warning in folder.warnings:
        print(f"warning: {warning}", file=sys.stderr, flush=True)
    _say(quiet, text)
    _say(quiet, f"wrote {folder.path}")
    return RunResult(folder.path, traj, summary, tuple(files))


def _check_step(
    scenario: Scenario,
    built: Any,
    traj: Any,
    check: bool | float | None,
    quiet: bool,
    backend: str,
    threads: int | None,
) -> Any:
    """The step-doubling check of a finished run (None when off); a warning on stderr."""
    from ..sim.step_check import check_step

    wanted = scenario.check_step if check is None else check
    if wanted is False:
        return None
    _say(quiet, "step check: the same run at dt/2 ...")
    kwargs = {**built.simulate_kwargs, "backend": backend, "threads": threads}
    result = check_step(
        built.robots,
        built.controller,
        built.topology,
        window=None if wanted is True else float(wanted),
        trajectory=traj,
        warn=False,
        progress=False if quiet else None,
        **kwargs,
    )
    if result.ok:
        _say(quiet, result.message())
    else:
        print(f"warning: {scenario.name}: {result.message()}", file=sys.stderr, flush=True)
    return result
