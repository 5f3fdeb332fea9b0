"""Gradient sensitivity report of a vehicle: which wheel, which parameter, at which speed.

    python studies/sensitivity_report.py [--out DIR] [--vehicle FILE] [--speeds 1:18:1]
                                         [--sigma2 0.01] [--alpha 1.5] [--outputs bounce,pitch,...]
                                         [--station X] [--formulation exact] [--top 5]

A thin wrapper around ``trackride sensitivity`` (same options, same function, same files):
report.md, jacobian.csv and heatmap_<output>.png in DIR (default ``sensitivity``).
"""

from __future__ import annotations

import argparse
import sys

from trackride_jax._cli_sensitivity import add_parser
from trackride_jax._errors import InvalidParameterError


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="sensitivity_report.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["sensitivity", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except (InvalidParameterError, ValueError) as exc:
        print(f"sensitivity_report.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
