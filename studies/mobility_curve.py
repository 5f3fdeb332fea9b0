"""The mobility curve of the paper vehicle: 6 W ride-limiting speed against rms roughness.

    python studies/mobility_curve.py [--out DIR]

Three dampings of the paper's vehicle (Table 1: c_s = 22520 N s/m; half and double) on the
paper's terrain shape (first-order, alpha = 1.5 rad/m; roughness = rms elevation over all
wavelengths), absorbed power at the C.G., 50 roughness values 0.1-5 in (2.54-127 mm), speeds
0.5-30 m/s. Writes mobility_paper.csv (roughness in m and in, speed in m/s) and mobility_paper.png
(roughness in mm, speed in m/s) in DIR (default docs/images, the figure docs/terrain.md shows). Each curve is one exact level set of one speed sweep (trackride_jax.mobility_curve).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import trackride_jax as tr
from trackride_jax import io as tio
from trackride_jax.plotting import plot_mobility_curves

DAMPINGS = {"c_s = 22520 N s/m (paper)": 22520.0, "c_s = 11260 N s/m": 11260.0, "c_s = 45040 N s/m": 45040.0}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "images"))
    args = parser.parse_args(argv)
    roughness = np.geomspace(0.1, 5.0, 50) * 0.0254  # m
    shape = tr.Terrain(1.0, 1.5)
    curves = [tr.mobility_curve(tr.paper_vehicle(c_s=c), shape, roughness) for c in DAMPINGS.values()]
    header = ["roughness_m", "roughness_in"] + [f"speed_m_per_s_c_s_{int(c)}" for c in DAMPINGS.values()]
    rows = [[float(r), float(r / 0.0254)] + [float(c.speed[i]) for c in curves] for i, r in enumerate(roughness)]
    out = Path(args.out)
    tio.write_csv(out / "mobility_paper.csv", header, rows)
    fig = plot_mobility_curves(curves, list(DAMPINGS),
                               title="Paper vehicle: 6 W absorbed power at the C.G., first-order terrain alpha = 1.5 rad/m")
    tio.save_figure(fig, out / "mobility_paper.png")
    print(f"written {out}/mobility_paper.csv and mobility_paper.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
