"""Reproduce the paper's study (Figures 2-3), its Monte-Carlo check and the claims check.

    python studies/paper_study.py [--out DIR] [--quick] [--seed N]

A thin wrapper around ``trackride reproduce`` (same function, same files): figure2_bounce.png,
figure3_pitch.png, time_history.png, paper_study.csv, monte_carlo.csv and report.md in DIR.
"""

from __future__ import annotations

import argparse
import sys

from trackride_jax.cli import main


def _parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="paper_study", help="output directory (default: paper_study)")
    parser.add_argument("--quick", action="store_true", help="reduced grid and Monte-Carlo")
    parser.add_argument("--seed", type=int, default=0, help="seed of the Monte-Carlo simulations (default 0)")
    return parser.parse_args(argv)


if __name__ == "__main__":
    args = _parse()
    sys.exit(main(["reproduce", "--out", args.out, "--seed", str(args.seed)] + (["--quick"] if args.quick else [])))
