"""Mobility curve: the exact level set against the brute-force Monte-Carlo way.

    python benchmarks/bench_mobility.py [--quick]

1. ``mobility_curve`` of the paper vehicle (50 roughness values 0.1-5 in, 0.5-30 m/s, 6 W at
   the C.G.), after compilation: median wall time of 3 calls.
2. The brute-force way a simulation user gets the same curve: the package's Monte-Carlo
   simulator at each speed of a 60-point grid and each of the 50 courses, each point to 1 %
   (95 % confidence half-width of the rms). Running all 3000 points would take hours, so the
   cost is measured on sample points (one batch of runs at 3 speeds, timed after compilation)
   and scaled: runs needed per point from the measured scatter (n = (t s / (0.01 mean))^2 on the
   mean square), times the measured cost of one run, times 3000. The simulator gives the
   unweighted hull bounce (no absorbed-power filter), which costs the same to simulate.
Prints the figures for benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy import stats

import trackride_jax as tr


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer Monte-Carlo sample speeds")
    args = parser.parse_args(argv)
    vehicle, shape = tr.paper_vehicle(), tr.Terrain(1.0, 1.5)
    roughness = np.geomspace(0.1, 5.0, 50) * 0.0254
    tr.mobility_curve(vehicle, shape, roughness)  # compile
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        curve = tr.mobility_curve(vehicle, shape, roughness)
        times.append(time.perf_counter() - t0)
    exact = statistics.median(times)
    print(f"mobility_curve: 50 roughness values, {curve.speeds.size} sweep speeds, {exact * 1e3:.1f} ms "
          f"(median of 3, after compilation)")

    runs, duration, dt = 8, 30.0, 2e-3
    sample_speeds = (5.0, 15.0) if args.quick else (3.0, 10.0, 25.0)
    per_run, needed = [], []
    for v in sample_speeds:
        terrain = tr.Terrain(0.02**2, 1.5)
        tr.monte_carlo_rms(vehicle, terrain, v, runs=runs, duration=duration, dt=dt, seed=1)  # compile
        t0 = time.perf_counter()
        mc = tr.monte_carlo_rms(vehicle, terrain, v, runs=runs, duration=duration, dt=dt, seed=2)
        per_run.append((time.perf_counter() - t0) / runs)
        ms = np.asarray(mc.per_run_mean_square)[:, 0]
        t = stats.t.ppf(0.975, df=runs - 1)
        # 1 % on the rms is 2 % on the mean square
        needed.append(max(2, int(np.ceil((t * ms.std(ddof=1) / (0.02 * ms.mean())) ** 2))))
    cost_point = float(np.mean(per_run)) * float(np.mean(needed))
    brute = cost_point * 60 * 50
    print(f"Monte-Carlo: {duration:g} s runs at dt = {dt:g} s cost {np.mean(per_run) * 1e3:.0f} ms each; "
          f"{np.mean(needed):.0f} runs per point for 1 % (95 %) -> {cost_point:.1f} s per point, "
          f"{brute / 3600:.1f} h for 60 speeds x 50 courses (extrapolated)")
    print(f"ratio: {brute / exact:.3g}x")


if __name__ == "__main__":
    main()
