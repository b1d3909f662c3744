"""The paper's Simulation 2 through the Python API: Simulation 1 plus a 1 s delay on every edge."""

from __future__ import annotations

import argparse
from pathlib import Path

from paper_switching import report, run  # the same fleet, gains and switching


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--t-final", type=float, default=40.0, help="horizon [s] (the delayed fleet is slower)"
    )
    parser.add_argument("--out", type=Path, default=None, help="folder for the figures")
    args = parser.parse_args()
    report(run(args.t_final, delays=1.0), args.out)  # T_ij = 1 s


if __name__ == "__main__":
    main()
