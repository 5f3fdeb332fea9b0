"""Gradient sensitivity report of a vehicle: which wheel, which parameter, at which speed.

    python studies/sensitivity_report.py [--out DIR] [--vehicle FILE] [--speeds 1:18:1]
                                         [--sigma2 0.01] [--alpha 1.5] [--outputs bounce,pitch,...]
                                         [--station X] [--scales c_s=15000] [--formulation exact]
                                         [--top 5]

A thin wrapper around ``trackride sensitivity`` (same options, same function, same files):
report.md, jacobian.csv and heatmap_<output>.png in DIR (default ``sensitivity``). Parameters are
ranked by their scaled effect (dy/dp) s / y, defined for a parameter at 0 too (an undamped wheel's
damping is stepped from the mean damper of the damped wheels); see ``trackride sensitivity --help``.
"""

from __future__ import annotations

import sys

from trackride_jax.cli import main as cli_main


def main(argv=None) -> int:
    return cli_main(["sensitivity", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
