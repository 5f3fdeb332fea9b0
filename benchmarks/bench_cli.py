"""Turnaround of the ``trackride`` command: wall and CPU time of each command, first and repeated run.

    python benchmarks/bench_cli.py --before /path/to/old/tree [--after .] [--only rms,modes] [--tune-steps 3]

For each command (``--help``, ``rms``, ``modes``, ``psd``, ``terrain fit``, ``metrics``,
``mobility``, ``sensitivity``, ``tune --steps N``) three runs, back to back so that the machine's
load is about the same for all three (interleaved, not one tree after the other):

1. before: ``python -m trackride_jax.cli`` from the ``--before`` tree (no persistent cache there);
2. after, cache cold: the ``--after`` tree with ``TRACKRIDE_CACHE_DIR`` a fresh empty folder;
3. after, cache warm: the same command again with that folder (the repeated run).

Each run is a fresh process with the production compiler settings (no test flags), one BLAS
thread, output into a temporary folder. Wall time and the CPU time (user + system) of the child
process are printed as a Markdown table for benchmarks/RESULTS.md; a run that fails is reported
with its exit status. The cache folders are removed at the end.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _profile(path: Path) -> Path:
    """A synthetic road profile CSV (distance [m], elevation [m]): a first-order process sampled
    every 0.1 m over 2 km (seeded), for ``trackride terrain fit``."""
    rng = np.random.default_rng(0)
    dx, n, alpha, sigma = 0.1, 20000, 1.5, 0.05
    phi = np.exp(-alpha * dx)
    z = np.empty(n)
    z[0] = 0.0
    noise = rng.standard_normal(n) * sigma * np.sqrt(1 - phi**2)
    for i in range(1, n):
        z[i] = phi * z[i - 1] + noise[i]
    path.write_text("distance_m,elevation_m\n" + "".join(f"{i * dx:.2f},{v:.6e}\n" for i, v in enumerate(z)))
    return path


def commands(work: Path, tune_steps: int) -> dict:
    profile = _profile(work / "profile.csv")
    return {
        "--help": ["--help"],
        "rms": ["rms", "--out", str(work / "rms.csv")],
        "modes": ["modes", "--out", str(work / "modes")],
        "psd": ["psd", "--speed", "10", "--out", str(work / "psd")],
        "terrain fit": ["terrain", "fit", str(profile), "--out", str(work / "terrain")],
        "metrics": ["metrics", "--out", str(work / "metrics")],
        "mobility": ["mobility", "--out", str(work / "mobility")],
        "sensitivity": ["sensitivity", "--out", str(work / "sensitivity")],
        "tune": ["tune", "--steps", str(tune_steps), "--overwrite", "--out", str(work / "tune")],
    }


def run(tree: Path, argv: list, env_extra: dict) -> tuple:
    """(wall s, CPU s, exit status, seconds to the first line on standard error or None)."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_DISABLE_MOST_OPTIMIZATIONS",
                                                             "TRACKRIDE_CACHE_DIR", "TRACKRIDE_NO_CACHE")}
    env.update(PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1", **env_extra)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "trackride_jax.cli", *argv], env=env, cwd=tree,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = None
    for line in proc.stderr:  # the first line a user sees on the terminal while waiting
        if first is None and line.strip():
            first = time.perf_counter() - t0
    code = proc.wait()
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, code, first


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--before", required=True, help="repository root of the tree before the change")
    parser.add_argument("--after", default=".", help="repository root of the tree after the change (default .)")
    parser.add_argument("--only", help="comma list of the commands to run (default all)")
    parser.add_argument("--tune-steps", type=int, default=3)
    args = parser.parse_args(argv)
    before, after = Path(args.before).resolve(), Path(args.after).resolve()
    work = Path(tempfile.mkdtemp(prefix="bench_cli_"))
    table = commands(work, args.tune_steps)
    names = [n.strip() for n in args.only.split(",")] if args.only else list(table)
    print(f"# {os.cpu_count()} cores; load average at start {os.getloadavg()[0]:.1f}", flush=True)
    print("| command | before: wall (CPU) s | after, cache cold: wall (CPU) s | after, cache warm: wall (CPU) s "
          "| first stderr line before / cold [s] | cache files |")
    print("|---|---|---|---|---|---|")
    try:
        for name in names:
            cache = work / f"cache_{name.replace(' ', '_').strip('-')}"
            results = [run(before, table[name], {}),
                       run(after, table[name], {"TRACKRIDE_CACHE_DIR": str(cache)}),
                       run(after, table[name], {"TRACKRIDE_CACHE_DIR": str(cache)})]
            files = len(list(cache.iterdir())) if cache.is_dir() else 0
            cells = [f"{w:.1f} ({c:.1f})" + ("" if code == 0 else f" exit {code}") for w, c, code, _ in results]
            firsts = " / ".join("-" if f is None else f"{f:.1f}" for _, _, _, f in results[:2])
            print(f"| {name} | " + " | ".join(cells) + f" | {firsts} | {files} |", flush=True)
    finally:
        print(f"# load average at end {os.getloadavg()[0]:.1f}")
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
