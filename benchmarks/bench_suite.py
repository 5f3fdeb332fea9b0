"""The test suite's wall time, read against the speed of the machine while it ran.

    python benchmarks/bench_suite.py [--runs 3] [-- extra pytest arguments]

Runs the README's test command (``python -m pytest -q``) ``--runs`` times and prints, per run, its
wall time, the CPU time of the processes it started (user + system) and a speed probe of the
machine: a fixed pure-Python loop (about 10 ms of CPU) timed by its own CPU time, before, during
(every 5 s, in a thread of this script: ~0.2 % of one core) and after the run. The loop does the
same work every time, so its CPU time varies only with the machine (a shared host, its clock, the
load of other guests), not with the test suite. Single probes are noisy (on the 2-core container
used here 6-12 ms for the same loop, benchmarks/RESULTS.md); the median of those during a run (~45)
is steadier, and with the run's CPU time it tells a slow machine from a slower suite: the same
code took 423-554 s of CPU here. Measurement only: it writes nothing and changes no setting.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import threading
import time

_LOOP = 150_000  # about 10 ms of CPU here


def probe() -> float:
    """CPU seconds of one fixed pure-Python loop (the same work on every call)."""
    start = time.process_time()
    total = 0
    for i in range(_LOOP):
        total += i * i % 7
    return time.process_time() - start


def probe_median(count: int = 21) -> float:
    return statistics.median(probe() for _ in range(count))


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_suite(pytest_args: list[str], interval: float = 5.0) -> dict:
    """One run of the test command: wall [s], children's CPU [s], probes before/during/after [s]."""
    before = probe_median()
    during: list[float] = []
    done = threading.Event()

    def sample() -> None:
        while not done.wait(interval):
            during.append(probe())

    sampler = threading.Thread(target=sample, daemon=True)
    cpu0, start = _children_cpu(), time.perf_counter()
    sampler.start()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", *pytest_args], capture_output=True, text=True)
    wall = time.perf_counter() - start
    done.set()
    sampler.join()
    cpu = _children_cpu() - cpu0
    tail = (proc.stdout.strip().splitlines() or [""])[-1]
    return {"wall": wall, "cpu": cpu, "before": before, "during": statistics.median(during) if during else before,
            "after": probe_median(), "returncode": proc.returncode, "summary": tail}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="how many runs of the suite (default 1)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be >= 1, got {args.runs}")
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))
    print(f"{'run':>3} {'wall [s]':>9} {'CPU [s]':>8} {'probe before/during/after [ms]':>31}  pytest")
    results = []
    for i in range(args.runs):
        r = run_suite(extra)
        results.append(r)
        print(f"{i + 1:>3} {r['wall']:9.1f} {r['cpu']:8.1f} "
              f"{r['before'] * 1e3:9.1f} {r['during'] * 1e3:9.1f} {r['after'] * 1e3:9.1f}  {r['summary']}", flush=True)
    if args.runs > 1:
        print(f"median over {args.runs} runs: wall {statistics.median(r['wall'] for r in results):.1f} s, "
              f"CPU {statistics.median(r['cpu'] for r in results):.1f} s")
    return max(r["returncode"] for r in results)


if __name__ == "__main__":
    raise SystemExit(main())
