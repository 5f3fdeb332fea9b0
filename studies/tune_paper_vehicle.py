"""Tune the paper vehicle's seven torsion bars and dampers for ride comfort over 1-18 m/s.

    python studies/tune_paper_vehicle.py [--out DIR] [--steps N] [any other ``trackride tune`` option]

A thin wrapper around ``trackride tune`` (same function, same files): the paper's vehicle and
terrain (sigma2 = 0.01 m^2, alpha = 1.5 rad/m), the hull measure, one k_s and one c_s per wheel,
3-sigma suspension travel <= 0.4 m, 500 Adam steps. Output in DIR (default
``tuning_paper_vehicle``): tuned_vehicle.toml, history.csv, metrics.csv, summary.txt, figures and
the checkpoint (Ctrl-C keeps the best so far; rerun with --resume to continue).
"""

from __future__ import annotations

import sys

from trackride_jax.cli import main as cli_main

DEFAULTS = ["--out", "tuning_paper_vehicle", "--steps", "500", "--travel-limit", "0.4", "--measure", "hull",
            "--parametrisation", "independent", "--speeds", "1:18:1", "--sigma2", "0.01", "--alpha", "1.5"]

if __name__ == "__main__":
    sys.exit(cli_main(["tune"] + DEFAULTS + sys.argv[1:]))  # later options override the defaults
