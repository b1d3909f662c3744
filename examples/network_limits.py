"""Where does the paper's guarantee stop? Four studies of the paper's delayed setting.

Simulation 2 (six arms, random switching every 50 ms, T_ij = 1 s: Theorem 3), under
(a) a sinusoidal delay T(t) = 1 + A sin(2 pi t / P) s of growing amplitude A and rate
2 pi A / P, and (b) links that send every `period` s and lose each message with
probability p; each for the paper's law and for PD consensus (exact gravity, y = q: the
P+d controller of the delayed Euler-Lagrange literature). The studies are the files in
examples/network_limits/ (each also runs alone with `lagcons sweep FILE --out DIR`);
this script runs those not yet finished (a run already in OUT is reused), prints one
table per study and draws the four median-time-to-consensus maps into one figure.

    python examples/network_limits.py --out runs/network_limits \\
        --figure docs/figures/network_limits.png

Times to consensus (1e-3 rad, and stay) are censored at the 40 s horizon: the cells give
their Kaplan-Meier median, never the median of the runs that converged. Every run is
repeated at dt/2 (check_step): the table gives the largest difference in q between the
two steps and how far the median time moves at dt/2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from lagcons.study import load_study, run_study
from lagcons.study.figures import draw_map, map_cells
from lagcons.study.spec import read_study
from lagcons.study.table import cell_statistics

HERE = Path(__file__).resolve().parent / "network_limits"
#: (file stem, grid keys (rows, columns), panel title)
STUDIES = (
    ("sinusoid_dynamic", "(a) paper's law: T(t) = 1 + A sin(2 pi t / P) s"),
    ("sinusoid_pd", "(a) PD (P+d): T(t) = 1 + A sin(2 pi t / P) s"),
    ("loss_dynamic", "(b) paper's law: sent every period, lost with p (T = 1 s)"),
    ("loss_pd", "(b) PD (P+d): sent every period, lost with p (T = 1 s)"),
)


def _cell_table(df, keys: list[str]) -> str:
    """A Markdown table: per cell, the median time (KM), runs failed / censored, the median
    final error, the largest dt vs dt/2 difference and the median time at dt/2."""
    cells = cell_statistics(df, keys)
    half = df.assign(time_to_consensus=df["time_to_consensus_half"])
    cells_half = cell_statistics(half, keys)
    lines = [
        f"| {keys[0]} | {keys[1]} | median time [s] | failed | > 40 s | final error (median) "
        "[rad] | max dq dt vs dt/2 [rad] | median time at dt/2 [s] |"
        + (
            " loss measured |"
            if "loss_fraction" in df and df["loss_fraction"].notna().any()
            else ""
        ),
        "|" + "---|" * (8 + ("loss_fraction" in df and df["loss_fraction"].notna().any())),
    ]
    for row, row_half in zip(cells.itertuples(index=False), cells_half.itertuples(index=False)):
        sel = np.ones(len(df), dtype=bool)
        for k, v in zip(keys, row[:2]):
            sel &= (df[k] == v).to_numpy()
        cell = df[sel]
        ok = cell[cell["status"].eq("ok")]
        err = float(np.median(ok["final_consensus_error"])) if len(ok) else math.nan
        dq = float(np.nanmax(ok["step_max_dq"])) if len(ok) else math.nan
        time = _time(row)
        line = (
            f"| {row[0]} | {row[1]} | {time} | {row.failed} | {row.censored} | {err:.3g} | "
            f"{dq:.2g} | {_time(row_half)} |"
        )
        if "loss_fraction" in df and df["loss_fraction"].notna().any():
            line += f" {float(np.nanmean(ok['loss_fraction'])):.3f} |" if len(ok) else " - |"
        lines.append(line)
    return "\n".join(lines)


def _study_file(stem: str, out: Path, t_final: float | None, seeds: int | None) -> Path:
    """The study file, or (with a shorter horizon or fewer seeds) a copy of it in OUT."""
    path = HERE / f"{stem}.toml"
    if t_final is None and seeds is None:
        return path
    import tomllib

    from lagcons.scenario._toml import dumps

    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    if doc["scenario"].endswith(".toml"):
        doc["scenario"] = str(HERE / doc["scenario"])
    if t_final is not None:
        doc["t_final"] = t_final
    if seeds is not None:
        doc["repeat"]["topology.seed"] = {"range": seeds}
    doc["name"] = f"{stem}_short"
    copy = out / "studies" / f"{stem}.toml"
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_text(dumps(doc), encoding="utf-8")
    return copy


def _time(row) -> str:
    if row.runs == row.failed:
        return "all failed"
    return f"{row.median_time:.1f}" if row.median_known else f">= {row.median_time:g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/network_limits"))
    parser.add_argument("--figure", type=Path, default=None, help="write the four maps here")
    parser.add_argument("--workers", type=int, default=None, help="Dask worker processes")
    parser.add_argument("--only", nargs="*", default=None, help="study stems to run")
    parser.add_argument("--t-final", type=float, default=None, help="a shorter horizon [s]")
    parser.add_argument("--seeds", type=int, default=None, help="switching seeds per cell")
    args = parser.parse_args()
    tables = {}
    for stem, title in STUDIES:
        if args.only and stem not in args.only:
            continue
        study = read_study(_study_file(stem, args.out, args.t_final, args.seeds))
        run_study(study, args.out / stem, workers=args.workers)
        df = load_study(args.out / stem)
        keys = list(study.grid)
        tables[stem] = (df, keys, title)
        print(f"\n## {stem}: {title}\n")
        print(_cell_table(df, keys))
    if args.figure is not None and len(tables) == len(STUDIES):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 2, figsize=(19, 14))
        for ax, (df, keys, title) in zip(axes.flat, tables.values()):
            draw_map(
                fig,
                ax,
                map_cells(df, keys[0], keys[1]),
                keys[0],
                keys[1],
                title=title,
                fontsize=6.5,
            )
        fig.suptitle(
            "Where the paper's guarantee stops: Simulation 2 (T = 1 s, 50 ms switching), median "
            "time to 1e-3 rad [quartiles] over 5 switching seeds\nruns that did not reach it by "
            "40 s count as longer; white hatch: only a lower bound; red hatch: a run failed or "
            "diverged; rate of (a): |T'| <= 2 pi A / P",
            fontsize=11,
        )
        fig.tight_layout()
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=110)
        print(f"\nwrote {args.figure}")


if __name__ == "__main__":
    main()
