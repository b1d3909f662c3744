"""Export time and page size of the paper-sized playback pages (prints a table)."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent / "src"), str(HERE.parent / "tests")]

import _playback_fixtures as fx  # noqa: E402
from lagcons.playback import export_html  # noqa: E402


def main() -> None:
    fleets = {
        "6 x 2-link": [fx.two_link(f"arm{i}") for i in range(6)],
        "6 x UR (3/5/10 x 2)": [
            fx.ur(k, f"{k}_{i}") for i in range(2) for k in ("ur3", "ur5", "ur10")
        ],
    }
    print(f"{'fleet':<22} {'duration':>9} {'fps':>5} {'export [s]':>11} {'page [MB]':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, robots in fleets.items():
            traj = fx.trajectory(len(robots), robots[0].dof, duration=20.0, dt=0.001)
            start = time.perf_counter()
            page = export_html(traj, robots, Path(tmp) / "p.html", fps=50.0)
            elapsed = time.perf_counter() - start
            size = page.stat().st_size / 1e6
            print(f"{label:<22} {'20 s':>9} {50:>5} {elapsed:>11.2f} {size:>10.2f}")


if __name__ == "__main__":
    main()
