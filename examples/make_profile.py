"""Write examples/profile.csv: a measured-style elevation profile, 200 m sampled every 0.05 m.

The profile is drawn from the terrain of ``terrains/exponential.toml`` (two independent
first-order components, c = 0.004, 0.0005 m^2, a = 0.3, 2.5 rad/m), with what a real survey
adds: a 0.5 % grade and an elevation quantised to 0.1 mm. Each component is an
Ornstein-Uhlenbeck process in distance, sampled exactly (no discretisation error):
h[j+1] = rho h[j] + sqrt(c (1 - rho^2)) e[j], rho = exp(-a dx), e standard normal, h[0] drawn
from the stationary distribution. The normal deviates come from numpy's PCG64 bit stream (fixed
for a seed across numpy versions) by the Box-Muller transform, so the file is reproduced bit for
bit: ``python examples/make_profile.py`` rewrites it, ``--check`` compares instead.

Fit a terrain to it with ``trackride terrain fit examples/profile.csv`` (docs/walkthrough.md).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

SEED = 8608
LENGTH = 200.0  # m
STEP = 0.05  # m
COMPONENTS = ((0.004, 0.3), (0.0005, 2.5))  # (c [m^2], a [rad/m]), as terrains/exponential.toml
GRADE = 0.005  # m/m, a constant slope of the surveyed course
RESOLUTION = 1e-4  # m, elevation quantum (0.1 mm)
HERE = Path(__file__).resolve().parent


def _standard_normal(bits, n):
    """n standard normal deviates by Box-Muller from 2n raw 64-bit draws of a PCG64 stream."""
    raw = bits.random_raw(2 * n)
    u = ((raw >> np.uint64(11)).astype(float) + 1.0) * 2.0**-53  # uniform on (0, 1]
    return np.array([math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
                     for u1, u2 in zip(u[0::2], u[1::2])])


def profile(seed: int = SEED):
    """(distance [m], elevation [m]) of the example profile, before quantisation."""
    n = int(round(LENGTH / STEP)) + 1
    distance = np.arange(n) * STEP
    bits = np.random.PCG64(seed)
    elevation = GRADE * distance
    for c, a in COMPONENTS:
        rho = math.exp(-a * STEP)
        e = _standard_normal(bits, n)
        h = np.empty(n)
        h[0] = math.sqrt(c) * e[0]
        gain = math.sqrt(c * (1.0 - rho * rho))
        for j in range(1, n):
            h[j] = rho * h[j - 1] + gain * e[j]
        elevation = elevation + h
    return distance, elevation


def profile_csv(seed: int = SEED) -> str:
    """The CSV text: a header, then distance [m] and elevation [m] (0.1 mm resolution)."""
    distance, elevation = profile(seed)
    lines = ["distance_m,elevation_m"]
    lines += [f"{x:.2f},{round(z / RESOLUTION) * RESOLUTION:.4f}" for x, z in zip(distance, elevation)]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "profile.csv"), help="CSV file to write (default: %(default)s)")
    parser.add_argument("--check", action="store_true", help="compare with --out instead of writing it")
    args = parser.parse_args(argv)
    text = profile_csv()
    out = Path(args.out)
    if args.check:
        same = out.exists() and out.read_text() == text
        print(f"{out}: {'reproduced bit for bit' if same else 'DIFFERS from the generator'}")
        return 0 if same else 1
    out.write_text(text)
    print(f"wrote {out} ({text.count(chr(10)) - 1} points)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
