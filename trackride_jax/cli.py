"""The ``trackride`` command line. Parses arguments, calls the library, writes files.

    trackride rms [--vehicle FILE] [--speeds 1:18:1] [--sigma2 0.01] [--alpha 1.5]
                  [--k-s N/m] [--c-s Ns/m] [--formulation exact|paper] [--out FILE.csv]
    trackride reproduce [--out DIR] [--quick] [--seed N]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from . import io as tio
from ._errors import InvalidParameterError
from ._response import rms_hull_accelerations
from ._terrain import Terrain
from ._vehicle import paper_vehicle


def parse_speeds(text: str) -> np.ndarray:
    """Speeds [m/s] from ``"start:stop:step"`` (stop included) or ``"v1,v2,..."``."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if not step > 0:
                raise ValueError
            return np.arange(start, stop + 0.5 * step, step)
        return np.array([float(p) for p in text.split(",")])
    except ValueError:
        raise InvalidParameterError(
            f"--speeds must be 'start:stop:step' (step > 0) or a comma list of speeds in m/s, got {text!r}") from None


def _vehicle_from_args(args):
    if args.vehicle:
        vehicle = tio.load_vehicle(args.vehicle)
    else:
        vehicle = paper_vehicle()
    changes = {}
    if args.k_s is not None:
        changes["k_s"] = args.k_s
    if args.c_s is not None:
        changes["c_s"] = args.c_s
    return vehicle.replace(**changes) if changes else vehicle


def _add_common(p):
    p.add_argument("--vehicle", help="vehicle TOML file (default: the paper's vehicle)")
    p.add_argument("--k-s", type=float, help="override suspension stiffness for all wheels [N/m]")
    p.add_argument("--c-s", type=float, help="override suspension damping for all wheels [N s/m]")
    p.add_argument("--sigma2", type=float, default=0.01, help="terrain variance [m^2] (default 0.01)")
    p.add_argument("--alpha", type=float, default=1.5, help="terrain coefficient [rad/m] (default 1.5)")
    p.add_argument("--formulation", default="exact", help="exact (default) or paper (eq. 12 as printed)")


def cmd_rms(args) -> int:
    vehicle = _vehicle_from_args(args)
    terrain = Terrain(args.sigma2, args.alpha)
    speeds = parse_speeds(args.speeds)
    res = rms_hull_accelerations(vehicle, terrain, speeds, formulation=args.formulation)
    bounce, pitch = np.asarray(res.bounce), np.asarray(res.pitch)
    header = ["speed_m_per_s", "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2"]
    rows = list(zip(speeds, bounce, pitch))
    if args.out:
        tio.write_csv(args.out, header, rows)
    print(f"# rms hull accelerations, {args.formulation} formulation, sigma2={args.sigma2} m^2, alpha={args.alpha} rad/m")
    print(f"{'speed [m/s]':>12} {'bounce [m/s^2]':>15} {'pitch [rad/s^2]':>16}")
    for v, b, p in rows:
        print(f"{v:12.3f} {b:15.6f} {p:16.6f}")
    if args.out:
        print(f"# written to {args.out}")
    return 0


REPRODUCE_FILES = ("figure2_bounce.png", "figure3_pitch.png", "time_history.png", "paper_study.csv",
                   "monte_carlo.csv", "report.md")


def run_reproduce(out_dir="paper_study", quick: bool = False, seed: int = 0):
    """Run the paper study and write its files into ``out_dir`` (each atomically).

    Files: figure2_bounce.png, figure3_pitch.png, time_history.png, paper_study.csv (sigma2
    [m^2], k_s [N/m], speed [m/s], formulation, rms bounce [m/s^2], rms pitch [rad/s^2]),
    monte_carlo.csv and report.md. ``quick`` uses the reduced grid ``QUICK_SETTINGS``.

    Returns:
        (PaperStudy result, dict file name -> Path).
    """
    from pathlib import Path

    from ._paper_study import QUANTITIES, QUICK_SETTINGS, UNITS, paper_study, paper_study_report
    from .plotting import plot_paper_figure, plot_time_history

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"--out must be a directory, but {str(out)!r} is a file")
    result = paper_study(seed=seed, **(QUICK_SETTINGS if quick else {}))
    paths = {name: out / name for name in REPRODUCE_FILES}

    rows = []
    for i, s2 in enumerate(result.sigma2s):
        for k, ks in enumerate(result.stiffnesses):
            for formulation in ("exact", "paper"):
                res = getattr(result, formulation)
                for j, v in enumerate(result.speeds):
                    rows.append([float(s2), float(ks), float(v), formulation,
                                 float(res.bounce[i, k, j]), float(res.pitch[i, k, j])])
    tio.write_csv(paths["paper_study.csv"], ["sigma2_m2", "k_s_N_per_m", "speed_m_per_s", "formulation",
                                            "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2"], rows)

    mc = result.monte_carlo
    mc_rows = []
    if mc is not None:
        for m, v in enumerate(mc.speeds):
            for q, quantity in enumerate(QUANTITIES):
                mc_rows.append([float(v), float(mc.sigma2), float(mc.k_s), quantity, UNITS[quantity],
                                float(mc.rms[m, q]), float(mc.ci_low[m, q]), float(mc.ci_high[m, q]),
                                float(mc.confidence), mc.runs, float(mc.duration), mc.seed,
                                float(mc.exact[m, q]), float(mc.paper[m, q]),
                                int(mc.covers_exact[m, q]), int(mc.covers_paper[m, q]),
                                " ".join(repr(float(x)) for x in mc.lags_used[m])])
    tio.write_csv(paths["monte_carlo.csv"],
                  ["speed_m_per_s", "sigma2_m2", "k_s_N_per_m", "quantity", "unit", "mc_rms", "ci_low", "ci_high",
                   "confidence", "runs", "duration_s", "seed", "exact_rms_at_lags_used", "paper_rms_at_lags_used",
                   "ci_covers_exact", "ci_covers_paper", "lags_used_m"], mc_rows)

    tio.save_figure(plot_paper_figure(result, "bounce"), paths["figure2_bounce.png"])
    tio.save_figure(plot_paper_figure(result, "pitch"), paths["figure3_pitch.png"])
    if result.history is not None:
        tio.save_figure(plot_time_history(result.history, speed=result.history_speed), paths["time_history.png"])
    else:  # pragma: no cover - paper_study always simulates a history here
        del paths["time_history.png"]
    tio.atomic_write_text(paths["report.md"], paper_study_report(result))
    return result, paths


def cmd_reproduce(args) -> int:
    from ._paper_study import claims_headline

    result, paths = run_reproduce(args.out, quick=args.quick, seed=args.seed)
    print(f"# paper study{' (quick grid)' if args.quick else ''}: claims check")
    print(claims_headline(result))
    print("# written:")
    for path in paths.values():
        print(f"  {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="trackride", description="Stationary ride response of tracked vehicles.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rms", help="rms hull bounce and pitch accelerations over a speed range")
    _add_common(p)
    p.add_argument("--speeds", default="1:18:1", help="'start:stop:step' or 'v1,v2,...' [m/s] (default 1:18:1)")
    p.add_argument("--out", help="write the table as CSV to this file")
    p.set_defaults(func=cmd_rms)
    p = sub.add_parser("reproduce", help="reproduce the paper's study (Figures 2-3) and check its claims")
    p.add_argument("--out", default="paper_study", help="output directory (default: paper_study)")
    p.add_argument("--quick", action="store_true", help="reduced grid and Monte-Carlo (for tests)")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte-Carlo simulations (default 0)")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (InvalidParameterError, ValueError) as exc:
        print(f"trackride: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
