"""Benchmark: batched design sweeps (trackride_jax) against an independent numpy/scipy baseline.

    python benchmarks/bench_sweeps.py            # full run (about 10 min on a 2-core CPU)
    python benchmarks/bench_sweeps.py --quick    # smaller batches, fewer repeats (about 2.5 min)
    python benchmarks/bench_sweeps.py --solvers modal --json out.json

Each figure is measured for each trackride_jax solver in ``--solvers`` (default ``auto,modal``:
the default path and the explicit modal one, side by side in one run), through the batched API.

The baseline is the paper's method written from the theory notes (sections 1-3) with numpy and
scipy only: per (design, speed) point it builds the full augmented F (3N+4 = 25 square for
seven wheels) from M, C, K, B, takes ``scipy.linalg.expm`` for every one of the N(N-1)/2 = 21
pair terms of the exact forcing, and solves ``scipy.linalg.solve_continuous_lyapunov`` once.
It does not import trackride_jax; it is checked against trackride_jax (to 1e-9 relative)
before anything is timed, and both are then timed in this process.

Measured (medians of repeats; the machine is shared, so repeats matter):
  (a) the paper sweep: 3 stiffnesses x 18 speeds (1..18 m/s), exact formulation, rms bounce and
      pitch acceleration. Floor: trackride_jax >= 100x faster than the baseline after compiling.
  (b) ``jax.value_and_grad`` of sum_speeds(bounce^2 + pitch^2) w.r.t. the 14 per-wheel k_s, c_s
      vs the forward cost alone. Floor: gradient <= 4x forward.
  (c) throughput for 1000 and 10000 random designs x 18 speeds (baseline: a sample of designs,
      extrapolated per design) and memory. Floor: >= 200x the baseline's design-sweeps/s.
  (d) first-call time (compile + run) of (a) and (b), each in a fresh interpreter. Floor: < 5 s.
plus a profile of where one design's 18-speed sweep spends its time.

BLAS threads: the script sets OPENBLAS_NUM_THREADS=1 (and the MKL/OMP equivalents) before
numpy is imported, for both implementations, unless ``--blas-threads`` says otherwise. On a
2-core machine that is shared with other work, multi-threaded OpenBLAS was measured to take
~160 ms instead of ~1.3 ms for one 324 x 324 LU (thread oversubscription); JAX's CPU LAPACK
kernels call the same OpenBLAS, so this setting matters for both sides.
"""

from __future__ import annotations

import os
import sys


def _early_blas_threads(argv):
    threads = "1"
    for i, arg in enumerate(argv):
        if arg == "--blas-threads" and i + 1 < len(argv):
            threads = argv[i + 1]
        elif arg.startswith("--blas-threads="):
            threads = arg.split("=", 1)[1]
    if threads != "default":
        for var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[var] = threads
    return threads


_BLAS_THREADS = _early_blas_threads(sys.argv[1:])

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

# ---------------------------------------------------------------------------------------------
# Independent baseline (numpy/scipy only; from the theory notes, not from trackride_jax)
# ---------------------------------------------------------------------------------------------

PAPER = dict(hull_mass=25000.0, hull_pitch_inertia=190890.0, wheel_mass=np.full(7, 450.0),
             wheel_x=np.array([-1.727, -0.859, 0.01, 0.835, 1.67, 2.48, 3.29]),
             k_s=np.full(7, 115675.0), c_s=np.full(7, 22520.0), k_w=np.full(7, 918000.0), k_tt=65672.0,
             lags=np.array([0.0, 0.848, 1.717, 2.542, 3.377, 4.187, 4.997]))
PAPER_STIFFNESSES = (85675.0, 115675.0, 145675.0)
SIGMA2, ALPHA = 0.01, 1.5
SPEEDS = np.arange(1.0, 19.0)  # 1 .. 18 m/s


def baseline_mck(p):
    """M (diagonal), C, K, B of M q'' + C q' + K q = B h, q = [y_h, theta_h, y_1 .. y_N]."""
    n = len(p["wheel_x"])
    t = np.hstack([np.ones((n, 1)), np.asarray(p["wheel_x"])[:, None], -np.eye(n)])  # d = T q
    m = np.concatenate([[p["hull_mass"], p["hull_pitch_inertia"]], p["wheel_mass"]])
    c = t.T @ np.diag(p["c_s"]) @ t
    chain = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    chain[0, 0] = chain[-1, -1] = 1.0  # track-tension springs between adjacent wheels (eq. 4)
    k = t.T @ np.diag(p["k_s"]) @ t
    k[2:, 2:] += np.diag(p["k_w"]) + p["k_tt"] * chain
    b = np.vstack([np.zeros((2, n)), np.diag(p["k_w"])])
    return m, c, k, b


def baseline_point(p, sigma2, alpha, speed, timers=None):
    """rms (bounce [m/s^2], pitch [rad/s^2]) at one speed: F, 21 expm, one Lyapunov solve."""
    t0 = time.perf_counter()
    m, c, k, b = baseline_mck(p)
    n = len(p["wheel_x"])
    nq = n + 2
    size = 2 * nq + n  # state [q; q'; h]
    beta = alpha * speed
    f = np.zeros((size, size))
    f[:nq, nq:2 * nq] = np.eye(nq)
    f[nq:2 * nq, :nq] = -k / m[:, None]
    f[nq:2 * nq, nq:2 * nq] = -c / m[:, None]
    f[nq:2 * nq, 2 * nq:] = b / m[:, None]
    f[2 * nq:, 2 * nq:] = -beta * np.eye(n)
    q = 2.0 * sigma2 * alpha * speed  # white-noise intensity
    tau = np.asarray(p["lags"]) / speed
    h = 2 * nq  # index of h_1
    g = np.zeros((size, size))
    for i in range(n):
        g[h + i, h + i] += q  # D_i Q D_i^T
    t1 = time.perf_counter()
    for j in range(n):
        for kk in range(j + 1, n):
            e = sla.expm(f * (tau[kk] - tau[j]))
            term = np.zeros((size, size))
            term[:, h + kk] = q * e[:, h + j]  # e^{F dtau} D_j Q D_k^T
            g += term + term.T
    t2 = time.perf_counter()
    z = sla.solve_continuous_lyapunov(f, -g)  # F Z + Z F^T + G = 0
    t3 = time.perf_counter()
    rows = f[[nq, nq + 1], :]  # hull bounce and pitch accelerations (eqs. 13-14)
    var = np.einsum("oi,ij,oj->o", rows, z, rows)
    if timers is not None:
        timers["assemble"] += t1 - t0
        timers["expm (21 pairs)"] += t2 - t1
        timers["lyapunov"] += t3 - t2
    return np.sqrt(var)


def baseline_sweep(designs, sigma2, alpha, speeds, timers=None):
    """(designs, speeds, 2) rms accelerations, one point at a time."""
    return np.array([[baseline_point(p, sigma2, alpha, v, timers) for v in speeds] for p in designs])


def random_designs(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = dict(PAPER)
        p["k_s"] = rng.uniform(6.0e4, 1.8e5, 7)
        p["c_s"] = rng.uniform(1.0e4, 3.5e4, 7)
        out.append(p)
    return out


def paper_designs():
    return [dict(PAPER, k_s=np.full(7, ks)) for ks in PAPER_STIFFNESSES]


# ---------------------------------------------------------------------------------------------
# Measurement helpers
# ---------------------------------------------------------------------------------------------

def median_time(fn, repeats, warmup=1):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), times


def interleaved_medians(fns, repeats, warmup=1):
    """Median time of each function, the functions timed in turn (round-robin) so that a load
    change on a shared machine hits all of them alike rather than one of them."""
    for fn in fns:
        for _ in range(warmup):
            fn()
    times = [[] for _ in fns]
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in times], times


def _rss_bytes():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakRSS:
    """Samples this process's resident set size every 5 ms in a thread (JAX releases the GIL)."""

    def __enter__(self):
        self.start = _rss_bytes()
        self.peak = self.start
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self):
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, _rss_bytes())

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_bytes())


def cpu_name():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def to_vehicle(tr, p):
    return tr.Vehicle(hull_mass=p["hull_mass"], hull_pitch_inertia=p["hull_pitch_inertia"],
                      wheel_mass=p["wheel_mass"], wheel_x=p["wheel_x"], k_s=p["k_s"], c_s=p["c_s"],
                      k_w=p["k_w"], k_tt=p["k_tt"], lags=p["lags"])


def stack_params(tr, jax, designs):
    """A stacked Vehicle straight from the parameter dicts (no per-design Vehicle objects)."""
    template = to_vehicle(tr, designs[0])
    _, treedef = jax.tree.flatten(template)
    names = [n for n in tr.VEHICLE_FIELDS if getattr(template, n) is not None]
    return jax.tree.unflatten(treedef, [np.stack([np.asarray(p[n], dtype=float) * np.ones_like(
        np.asarray(getattr(template, n))) for p in designs]) for n in names])


# Code run in a fresh interpreter for the first-call times (d).
_FIRST_CALL = r"""
import os, sys, time, json
t0 = time.perf_counter()
import numpy as np, jax, jax.numpy as jnp
import trackride_jax as tr
from trackride_jax import stack_vehicles, sweep_hull_accelerations
t_import = time.perf_counter() - t0
which, solver = sys.argv[1], sys.argv[2]
speeds = np.arange(1.0, 19.0)
terrain = tr.Terrain(0.01, 1.5)
if which == "a":
    stack = stack_vehicles([tr.paper_vehicle(k_s=k) for k in (85675.0, 115675.0, 145675.0)])
    t0 = time.perf_counter()
    out = sweep_hull_accelerations(stack, terrain, speeds, solver=solver)
    jax.block_until_ready(out)
else:
    base = tr.paper_vehicle()
    def cost(x):
        r = tr.rms_hull_accelerations(base.replace(k_s=x[:7], c_s=x[7:]), terrain, speeds, solver=solver)
        return jnp.sum(r.bounce ** 2 + r.pitch ** 2)
    x0 = jnp.concatenate([base.k_s, base.c_s])
    t0 = time.perf_counter()
    out = jax.jit(jax.value_and_grad(cost))(x0)
    jax.block_until_ready(out)
print(json.dumps({"import_s": t_import, "first_call_s": time.perf_counter() - t0}))
"""


def first_call(which, solver, repeats):
    """Median first-call time of case ``which`` ('a' or 'b'), each repeat a fresh interpreter."""
    runs = []
    for _ in range(repeats):
        proc = subprocess.run([sys.executable, "-c", _FIRST_CALL, which, solver], capture_output=True, text=True,
                              env=dict(os.environ), timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"first-call subprocess failed:\n{proc.stderr[-3000:]}")
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return (float(np.median([r["first_call_s"] for r in runs])),
            float(np.median([r["import_s"] for r in runs])), [r["first_call_s"] for r in runs])


def verdict(ok):
    return "MET" if ok else "NOT MET"


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------

def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches and fewer repeats")
    parser.add_argument("--blas-threads", default="1",
                        help="OpenBLAS/MKL/OMP threads for both sides ('default': leave the environment)")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    parser.add_argument("--solvers", default="auto,modal",
                        help="comma-separated trackride_jax solvers to measure (default: auto,modal - the default "
                             "path beside the explicit modal one, in one run)")
    args = parser.parse_args(argv)
    quick = args.quick
    reps = 3 if quick else 7
    big_batches = (200, 1000) if quick else (1000, 10000)
    baseline_sample = 3 if quick else 8

    import jax
    import jax.numpy as jnp

    import trackride_jax as tr
    from trackride_jax import stack_vehicles, sweep_hull_accelerations

    fig = {"cpu": cpu_name(), "cores": os.cpu_count(), "blas_threads": _BLAS_THREADS,
           "jax": jax.__version__, "devices": [str(d) for d in jax.devices()], "quick": quick}
    print(f"CPU: {fig['cpu']} ({fig['cores']} cores), jax {jax.__version__}, devices {fig['devices']}, "
          f"BLAS threads {_BLAS_THREADS}")
    terrain = tr.Terrain(SIGMA2, ALPHA)

    # -- 0. the baseline agrees with trackride_jax --------------------------------------------
    check = paper_designs() + random_designs(2, seed=7)
    check_speeds = np.array([1.0, 6.5, 18.0])
    base = baseline_sweep(check, SIGMA2, ALPHA, check_speeds)
    ref = sweep_hull_accelerations(stack_vehicles([to_vehicle(tr, p) for p in check]), terrain, check_speeds)
    ref = np.stack([np.asarray(ref.bounce), np.asarray(ref.pitch)], axis=-1)
    agree = float(np.max(np.abs(base - ref) / np.abs(ref)))
    fig["baseline_vs_jax_max_rel"] = agree
    print(f"\n[0] baseline vs trackride_jax on {len(check)} designs x {len(check_speeds)} speeds: "
          f"max relative difference {agree:.2e}")
    assert agree < 1e-9, f"baseline and trackride_jax disagree: {agree:.3e}"

    for solver in args.solvers.split(","):
        fig[solver] = measure_solver(solver, args, quick, reps, big_batches, baseline_sample, terrain)

    # -- profile: where one design's 18-speed sweep spends its time -------------------------
    fig["profile"] = profile(tr, jax, jnp, reps)
    timers = {"assemble": 0.0, "expm (21 pairs)": 0.0, "lyapunov": 0.0}
    baseline_sweep(paper_designs()[:1], SIGMA2, ALPHA, SPEEDS, timers)
    fig["profile"]["baseline_one_design_ms"] = {k: v * 1e3 for k, v in timers.items()}
    print("    baseline, one design x 18 speeds: " +
          ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in timers.items()))

    print("\nSummary of floors (ratios against the baseline timed alongside):")
    for solver in args.solvers.split(","):
        f = fig[solver]
        fa, fb = f["d"]["a_first_call_s"], f["d"]["b_first_call_s"]
        print(f"  solver {solver:10s}: a {verdict(f['a']['ratio'] >= 100)} ({f['a']['ratio']:.1f}x of 100x), "
              f"b {verdict(f['b']['ratio'] <= 4)} ({f['b']['ratio']:.2f}x of <= 4x), "
              f"c {verdict(f['c']['best_ratio'] >= 200)} ({f['c']['best_ratio']:.1f}x of 200x), "
              f"d {verdict(fa < 5 and fb < 5)} ({fa:.2f} s, {fb:.2f} s of < 5 s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(fig, fh, indent=2)
    return 0


def measure_solver(solver, args, quick, reps, big_batches, baseline_sample, terrain):
    """Figures (a)-(d) for one Lyapunov solver of trackride_jax, each against the baseline."""
    import jax
    import jax.numpy as jnp

    import trackride_jax as tr
    from trackride_jax import sharded_sweep_hull_accelerations, stack_vehicles, sweep_hull_accelerations

    fig = {}
    print(f"\n===== trackride_jax solver={solver!r} =====")
    # -- (a) the paper sweep -------------------------------------------------------------------
    designs_a = paper_designs()
    stack_a = stack_vehicles([to_vehicle(tr, p) for p in designs_a])
    speeds_j = jnp.asarray(SPEEDS)
    # the compiled kernel alone: the public call inside jit (no eager checks; per-design method choice traced)
    kernel_a = jax.jit(lambda s, t, v: sweep_hull_accelerations(s, t, v, solver=solver))
    run_base_a = lambda: baseline_sweep(designs_a, SIGMA2, ALPHA, SPEEDS)  # noqa: E731
    run_a = lambda: jax.block_until_ready(  # noqa: E731
        sweep_hull_accelerations(stack_a, terrain, SPEEDS, solver=solver))
    kern_a = lambda: jax.block_until_ready(  # noqa: E731
        kernel_a(stack_a, terrain, speeds_j))
    (t_base_a, t_jax_a, t_kern_a), times_a = interleaved_medians([run_base_a, run_a, kern_a], reps * 2)
    fig["a"] = dict(baseline_s=t_base_a, jax_s=t_jax_a, jax_kernel_s=t_kern_a, ratio=t_base_a / t_jax_a,
                    ratio_kernel=t_base_a / t_kern_a, times=times_a)
    print(f"[a] paper sweep 3 x 18 (exact): baseline {t_base_a * 1e3:.1f} ms, trackride_jax "
          f"{t_jax_a * 1e3:.2f} ms (public call, with eager checks) / {t_kern_a * 1e3:.2f} ms (compiled "
          f"kernel only) -> {t_base_a / t_jax_a:.1f}x / {t_base_a / t_kern_a:.1f}x; floor 100x: "
          f"{verdict(t_base_a / t_jax_a >= 100)}")

    # -- (b) gradient vs forward ---------------------------------------------------------------
    base_v = tr.paper_vehicle()

    def cost(x):
        r = tr.rms_hull_accelerations(base_v.replace(k_s=x[:7], c_s=x[7:]), terrain, speeds_j, solver=solver)
        return jnp.sum(r.bounce ** 2 + r.pitch ** 2)

    x0 = jnp.concatenate([base_v.k_s, base_v.c_s])
    fwd = jax.jit(cost)
    vag = jax.jit(jax.value_and_grad(cost))
    (t_fwd, t_vag), times_b = interleaved_medians(
        [lambda: jax.block_until_ready(fwd(x0)), lambda: jax.block_until_ready(vag(x0))], reps * 4)
    val, grad = vag(x0)
    fd_x = np.asarray(x0).copy()
    h = 1e-4 * fd_x[0]
    fd_x[0] += h
    fd = (float(fwd(jnp.asarray(fd_x))) - float(val)) / h
    fig["b"] = dict(forward_s=t_fwd, value_and_grad_s=t_vag, ratio=t_vag / t_fwd, times=times_b,
                    grad_check_rel=abs(fd - float(grad[0])) / abs(float(grad[0])))
    print(f"[b] cost sum_v(bounce^2 + pitch^2), 18 speeds, 14 parameters: forward {t_fwd * 1e3:.2f} ms, "
          f"value_and_grad {t_vag * 1e3:.2f} ms -> {t_vag / t_fwd:.2f}x; floor <= 4x: "
          f"{verdict(t_vag / t_fwd <= 4)} (d cost/d k_s[0] vs forward difference: rel "
          f"{fig['b']['grad_check_rel']:.1e}); a finite-difference gradient would cost 15 forwards")

    # -- (c) throughput and memory ------------------------------------------------------------
    sample = random_designs(baseline_sample, seed=1)

    def base_sample():
        t0 = time.perf_counter()
        baseline_sweep(sample, SIGMA2, ALPHA, SPEEDS)
        return (time.perf_counter() - t0) / baseline_sample

    base_all = [base_sample() for _ in range(3)]
    base_per_design = float(np.median(base_all))
    tracemalloc.start()  # separately: tracemalloc slows numpy down several-fold
    baseline_sweep(sample[:1], SIGMA2, ALPHA, SPEEDS)
    _, base_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    fig["c"] = dict(baseline_per_design_s=base_per_design, baseline_sweeps_per_s=1.0 / base_per_design,
                    baseline_tracemalloc_peak_bytes=base_peak, runs={})
    print(f"[c] baseline: {base_per_design * 1e3:.1f} ms per design x 18 speeds (sample of {baseline_sample}) "
          f"-> {1.0 / base_per_design:.1f} design-sweeps/s; numpy peak (tracemalloc) {base_peak / 1e6:.2f} MB")
    for n in big_batches:
        designs = random_designs(n, seed=3)
        stack = stack_params(tr, jax, designs)
        # The unsharded call compiles per batch size, so it is warmed up with one full call (not
        # timed) and run only for the smaller batch; the sharded call compiles per chunk, so a
        # warm-up on one chunk's worth of designs is enough.
        cases = [("sharded", lambda s: sharded_sweep_hull_accelerations(s, terrain, SPEEDS, solver=solver,
                                                                        chunk_size=256))]
        if n == big_batches[0]:
            cases.insert(0, ("sweep", lambda s: sweep_hull_accelerations(s, terrain, SPEEDS, solver=solver)))
        for name, fn in cases:
            if name == "sweep":
                jax.block_until_ready(fn(stack))
            else:
                fn(stack_params(tr, jax, designs[:min(n, 256)]))
            n_rep = 1 if n >= 10000 and solver != "modal" else 2
            times, base_times = [], [base_sample()]
            with PeakRSS() as mem:
                for _ in range(n_rep):
                    t0 = time.perf_counter()
                    jax.block_until_ready(fn(stack))
                    times.append(time.perf_counter() - t0)
            base_times.append(base_sample())  # the baseline sample again, right after (load drifts)
            base_here = float(np.median(base_times))
            base_all.extend(base_times)
            t = float(np.median(times))
            rate = n / t
            fig["c"]["runs"][f"{name}_{n}"] = dict(designs=n, seconds=t, times=times, sweeps_per_s=rate,
                                                   baseline_per_design_s=base_here,
                                                   ratio=rate * base_here,
                                                   rss_start_bytes=mem.start, rss_peak_bytes=mem.peak)
            print(f"    {name:8s} {n:6d} designs x 18 speeds: {t:.2f} s ({n_rep} run(s), median) -> "
                  f"{rate:.0f} design-sweeps/s = {rate * base_here:.1f}x baseline (baseline around this run "
                  f"{base_here * 1e3:.1f} ms/design); RSS "
                  f"{mem.start / 1e6:.0f} -> peak {mem.peak / 1e6:.0f} MB (+{(mem.peak - mem.start) / 1e6:.0f} MB)",
                  flush=True)
        del stack
    fig["c"]["baseline_per_design_all_s"] = base_all
    best = max(r["ratio"] for r in fig["c"]["runs"].values())
    fig["c"]["best_ratio"] = best
    fig["c"]["ru_maxrss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"    floor 200x baseline design-sweeps/s: {verdict(best >= 200)} (best {best:.1f}x); process "
          f"ru_maxrss so far {fig['c']['ru_maxrss_bytes'] / 1e6:.0f} MB")

    # -- (d) first-call times --------------------------------------------------------------
    n_first = 1 if quick else 3
    fa, ia, fa_runs = first_call("a", solver, n_first)
    fb, ib, fb_runs = first_call("b", solver, n_first)
    fig["d"] = dict(a_first_call_s=fa, b_first_call_s=fb, import_s=float(np.median([ia, ib])),
                    a_runs=fa_runs, b_runs=fb_runs)
    print(f"[d] first call in a fresh interpreter (median of {n_first}; import {fig['d']['import_s']:.1f} s "
          f"not included): (a) {fa:.2f} s, (b) {fb:.2f} s; floor < 5 s each: (a) {verdict(fa < 5)}, "
          f"(b) {verdict(fb < 5)}")
    return fig


def profile(tr, jax, jnp, reps):
    """Median time of each stage of one design's exact 18-speed sweep, each stage a public call jitted alone."""
    v = tr.paper_vehicle()
    terrain = tr.Terrain(SIGMA2, ALPHA)
    speeds = jnp.asarray(SPEEDS)
    fx = tr.vehicle_state_space(v).F_X
    nx = fx.shape[0]
    rhs = jnp.broadcast_to(jnp.eye(nx), (speeds.shape[0], nx, nx))

    def rms(solver):
        return jax.jit(lambda veh: tr.rms_hull_accelerations(veh, terrain, speeds, solver=solver))

    stages = {
        "F_X, D_X assembly": (jax.jit(lambda veh: tr.vehicle_state_space(veh)), (v,)),
        "Kronecker factor + 18 Lyapunov solves": (
            jax.jit(lambda a, q: tr.solve_continuous_lyapunov(a, q, solver="kronecker")), (fx, rhs)),
        "whole covariance (18 speeds, Kronecker)": (
            jax.jit(lambda veh: tr.stationary_covariance(veh, terrain, speeds, solver="kronecker")), (v,)),
        "whole rms sweep (18 speeds, Kronecker)": (rms("kronecker"), (v,)),
        "modal: whole rms sweep (18 speeds)": (rms("modal"), (v,)),
        "auto: whole rms sweep (18 speeds)": (rms("auto"), (v,)),
    }
    out = {}
    print("\n[profile] one design x 18 speeds, exact (each stage a public call compiled alone):")
    for name, (fn, fargs) in stages.items():
        t, _ = median_time(lambda: jax.block_until_ready(fn(*fargs)), reps * 3)
        out[name] = t * 1e3
        print(f"    {name:42s} {t * 1e3:7.2f} ms")
    return out


if __name__ == "__main__":
    sys.exit(main())
