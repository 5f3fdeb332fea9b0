"""The ``trackride`` command line. Parses arguments, calls the library, writes files.

    trackride rms [--vehicle FILE] [--speeds 1:18:1] [--sigma2 0.01] [--alpha 1.5]
                  [--k-s N/m] [--c-s Ns/m] [--formulation exact|paper] [--out FILE.csv]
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="trackride", description="Stationary ride response of tracked vehicles.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rms", help="rms hull bounce and pitch accelerations over a speed range")
    _add_common(p)
    p.add_argument("--speeds", default="1:18:1", help="'start:stop:step' or 'v1,v2,...' [m/s] (default 1:18:1)")
    p.add_argument("--out", help="write the table as CSV to this file")
    p.set_defaults(func=cmd_rms)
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
