"""Benchmark: suspension tuning of the paper vehicle, 14 parameters, 18 speeds, 500 Adam steps.

    python benchmarks/bench_tuning.py [--steps 500] [--repeats 1] [--measure hull] [--optimizer adam]

Independent parametrisation (7 k_s + 7 c_s), mission 1-18 m/s (uniform), the paper's terrain
(sigma2 = 0.01 m^2, alpha = 1.5 rad/m), travel limit 0.4 m. Prints the set-up time (problem
construction: validation and the compiled baseline evaluation), the compile time of the step
function, and the wall time of the optimisation after compilation (best of ``--repeats``), per
step taken (no tolerance stops the run: gtol = ftol = 0; ``--optimizer lbfgs`` for tune's default,
whose steps include line-search trials); it divides by the steps actually taken. Target: 500
steps in under 10 s on a 2-core CPU (measure "hull"). A plain script, not a test.

``--solver kronecker`` on a CPU whose cores are shared: jax's LU of the 324 x 324 Kronecker
operator runs through scipy's multi-threaded OpenBLAS and can be several times slower; run it
with OPENBLAS_NUM_THREADS=1 (the default solver, "auto", decides per design inside the compiled cost).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import numpy as np

import trackride_jax as tr
from trackride_jax import MissionProfile, TuningProblem, tune


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--measure", default="hull", choices=["hull", "iso", "absorbed_power"])
    parser.add_argument("--solver", default="auto", choices=["auto", "modal", "kronecker", "bartels-stewart"])
    parser.add_argument("--optimizer", default="adam", choices=["adam", "lbfgs"])
    args = parser.parse_args(argv)

    vehicle = tr.paper_vehicle()
    t0 = time.perf_counter()
    problem = TuningProblem(vehicle, tr.Terrain(0.01, 1.5), MissionProfile(np.arange(1.0, 19.0)),
                            measure=args.measure, iso_pitch_factor=0.4 if args.measure == "iso" else None,
                            travel_limit=0.4, parametrisation="independent", solver=args.solver)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    tune(problem, args.optimizer, max_steps=0)  # compiles the step function (one evaluation)
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(max(1, args.repeats)):
        t0 = time.perf_counter()
        result = tune(problem, args.optimizer, max_steps=args.steps, gtol=0.0, ftol=0.0)
        runs.append(time.perf_counter() - t0)
    best = min(runs)
    print(f"# bench_tuning: {problem.n_params} parameters ({problem.parametrisation}), "
          f"{problem.mission.speeds.size} speeds, {args.steps} {args.optimizer} steps, measure {args.measure}, "
          f"solver {args.solver} ({problem.solver.name})")
    print(f"# machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"jax {jax.__version__} on {jax.default_backend()}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"setup (validation + baseline evaluation, incl. its compile): {setup:.2f} s")
    print(f"compile of the step function (+1 evaluation):              {compile_s:.2f} s")
    steps = max(result.steps, 1)
    print(f"{result.steps} steps after compilation: best {best:.2f} s of {len(runs)} "
          f"({1e3 * best / steps:.1f} ms/step); all: {', '.join(f'{r:.2f}' for r in runs)} s")
    print(f"cost {result.baseline_cost:.4f} -> {result.cost:.4f} (comfort {result.metrics.comfort_cost:.4f}), "
          f"stopped by {result.stopped_by}, constraints {'met' if result.constraints.all_met else 'VIOLATED'}")
    floor = 10.0
    print(f"floor {floor:g} s for 500 steps: {'OK' if best * 500 / steps < floor else 'NOT MET'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
