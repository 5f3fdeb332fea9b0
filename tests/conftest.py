"""Test session settings: float64 for every test, XLA's backend optimisation, CPU fusion emitters and
HLO verifier off, the garbage collector less often, and compiled programs released before the
process nears the kernel's limit of memory mappings.

Each XLA CPU executable holds memory mappings for its code; a full run compiles thousands of
programs, and two full CI runs segfaulted inside XLA (one in the persistent cache write, one in
``backend_compile_and_load``) at ~85 % of the suite - consistent with the process reaching the
kernel's limit of memory mappings (``vm.max_map_count`` = 65530 here; two test modules alone
reach ~9000 mappings). So jit caches are cleared (``jax.clear_caches``, then a garbage collection)
after a module once the process holds a third of that limit (``_release_compiled_programs``; until
stop 28: after every module), and no persistent compilation cache is used. Numbers are unchanged:
only recompilation of programs a later module needs again.

Measured (2-core machine, 377 tests, ~30 min; almost all of it compiling distinct programs):
JAX's persistent compilation cache in a per-session folder (every program, small ones too,
reloaded after the clear) gave no gain (72 % of the suite after 27 min), and pytest-xdist with
two workers (``-n auto --dist loadfile``) none either (95 % after 27 min, then one worker alone
on the largest modules): each worker ran at about one core, while the serial run already uses
about 1.3 (user / wall time, measured on two modules). What would shorten the suite is fewer
distinct programs (shared shapes, vehicles and speed grids across tests), not caching or
parallel workers. Compiling each program faster does: XLA's backend optimisation is off for the
session (below). Measured 2026-12-20, full suite: clearing only once the process holds a third of
the mapping limit (every 8-10 modules) cut the compilations 2412 -> 1956 but not the time (1261 s
against 1126 s; the same 132 compilations of test_tuning took 125 s instead of 79 s), so every
module then ended with a clear (a single run each, serial, with the collector's default thresholds;
stop 29 measured it again with today's settings: fewer compilations and less time, see
``_release_compiled_programs``). Later the same day, with each compilation several times cheaper
(the settings below) the serial run kept only ~1.1 of the two cores busy, and pytest-xdist with two
workers (whole modules, longest first: ``pytest_collection_modifyitems`` below) took 479-665 s (three runs)
against 702 s serial, so the suite now runs that way (pyproject.toml). With the HLO verifier and the
collector settings below, and fewer distinct programs (package: no modal branch where filters repeat
a mode; tests: problems that share a compiled tuning step), 319-444 s (three runs, 2026-12-20; this
machine's speed varies by tens of percent between runs: the same tree took 224 s and 313 s in two
runs an hour apart at stop 29, with 404 s and 571 s of user time).
"""

import gc
import os
import subprocess
import sys

# XLA's CPU fusion emitters off for the test session (must be in XLA_FLAGS before JAX creates its
# CPU client, hence before ``import jax``): XLA then emits each fusion by its classic elemental
# LLVM emitter instead of the newer MLIR-based pipeline, which costs most of the compile time of
# the package's small programs. Measured on this 2-core machine (2026-12-20; with the backend
# optimisation off as below): the jitted value_and_grad of a default 18-speed sweep compiles in
# 2.0-3.0 s instead of 5.1 s, one ``ride_response`` in 0.4-0.5 s instead of 1.3 s; test_covariance
# + test_gradients 136 -> 61 s back to back. The numbers differ from the production build's only
# by rounding (2e-15 relative on that sweep: another summation order); test_trust compares the two
# in a fresh production-settings process (1e-12). A user's own XLA_FLAGS are kept.
# The second flag skips XLA's HLO verifier, the invariant check XLA runs after its HLO passes (it
# checks the compiler's own output and changes nothing): 15-20 % of the compile time of a tuning
# step (7.8-8.2 s -> 6.0-6.9 s, four alternating runs each, 2026-12-20). The production-settings
# check in test_trust runs without any of these flags, so the verifier still sees what it compiles.
# Both settings (this one and the backend optimisation below) are also put in the environment, so
# that the Python processes the tests start (CLI commands, a sharded run) compile the same way.
# XLA aborts the process on a flag it does not know, so the flags are first tried in a short child
# process (0.2 s, ``_PROBE`` below; a jaxlib that lacks one just runs the suite without them). Test
# workers started by pytest-xdist inherit the environment, so only the first process tries them.
# The third flag compiles each program's LLVM module in one piece: by default XLA:CPU splits it
# into parts that its thread pool compiles in parallel, which costs CPU time (splitting, a thread
# hand-off per part) and on two cores busy with two test workers gains no wall time. Measured
# 2026-12-20 (stop 31), back to back on this 2-core machine: test_covariance + test_gradients +
# test_static_modal serially 72 / 74 s -> 64 / 59 s wall (user 79 / 81 -> 67 / 62 s); the full
# suite under pytest-xdist 288 s -> 262 s wall, 520 s -> 466 s user. Like the emitter setting it
# moves results by rounding only (the production-settings check in test_trust runs without it).
TEST_XLA_FLAGS = ("--xla_cpu_use_fusion_emitters=false --xla_disable_hlo_passes=hlo-verifier "
                  "--xla_cpu_parallel_codegen_split_count=1")


def _with_test_flags(flags: str) -> str:
    return f"{flags} {TEST_XLA_FLAGS}".strip()


# The probe creates an XLA CPU client, which parses XLA_FLAGS: jaxlib's own client factory (0.2 s), or
# where a jaxlib lacks it, through jax (1.3 s: the import of jax).
_PROBE = """
try:
    from jaxlib import xla_client
    make_client = xla_client.make_cpu_client
except (ImportError, AttributeError):
    import jax.numpy as jnp
    jnp.zeros(1).block_until_ready()
else:
    make_client()
"""


def _xla_accepts_test_flags() -> bool:
    env = dict(os.environ, XLA_FLAGS=_with_test_flags(os.environ.get("XLA_FLAGS", "")), JAX_PLATFORMS="cpu")
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=120)
    except (OSError, subprocess.SubprocessError):
        return False
    return proc.returncode == 0


# The ``trackride`` processes the tests start keep no persistent compilation cache (the command's
# default is one in the user's cache folder, trackride_jax/cli/_cache.py): nothing is written into
# the home folder, and each test sees a first run. The cache's own tests set a folder of tmp_path.
os.environ["TRACKRIDE_NO_CACHE"] = "1"

PRODUCTION_SETTINGS = os.environ.get("TRACKRIDE_TEST_OPTIMIZED") == "1"
if not PRODUCTION_SETTINGS:
    if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "") and _xla_accepts_test_flags():
        os.environ["XLA_FLAGS"] = _with_test_flags(os.environ.get("XLA_FLAGS", ""))
    os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

import trackride_jax  # noqa: E402,F401  (the package also enables x64 on import)

# XLA's backend (LLVM) optimisation off for the test session: the same HLO programs, compiled
# faster (JAX's ``jax_disable_most_optimizations``: LLVM -O0 and no expensive LLVM passes; no
# fast-math either way; with the emitter setting above the rounding may differ from production's
# in the last bits, see there). The suite is dominated by compiling
# thousands of distinct small programs, not by running them. Measured on this 2-core machine
# (2026-12-20): one default kernel (both methods) 2.2 -> 1.25 s to compile; modules back to back
# test_frequency 54 -> 30 s, test_gradients 109 -> 41 s, test_montecarlo 17.5 -> 8.4 s; the whole
# suite 1126 s (XLA compilation 676 s) against 1345-1441 s (1018 s) before; with the emitter
# setting and two tracing savings in the package as well, 702 s (303 s compiling). Modules vary: this
# machine's timings spread by tens of percent. ``TRACKRIDE_TEST_OPTIMIZED=1`` runs the suite with
# the production compiler settings; test_trust checks that both give the same numbers (1e-12).
if not PRODUCTION_SETTINGS:  # also when jax was imported before this file (a plugin) and missed the variable
    jax.config.update("jax_disable_most_optimizations", True)


# Python's cyclic garbage collector less often (a young-generation collection every 100 000 net
# allocations instead of 700): tracing and lowering allocate millions of short-lived objects, and
# the default thresholds spent 1.6-1.8 s per 40 s of tests in ~1400 collections (gc.callbacks;
# test_static_modal + test_pareto, 2026-12-20), 0.25 s in 6 with these (wall 38.6 / 41.6 s
# -> 36.5 / 34.9 s, alternating runs). A release of the compiled programs (below) ends with a full collection.
gc.set_threshold(100_000, 50, 1000)


# Compiled programs are released (``jax.clear_caches``, then a full collection) after a module once the
# process holds a third of the kernel's memory-mapping limit (``vm.max_map_count``, 65530 here), not
# after every module: the programs a module compiles - the eager operations' small ones above all, and kernels of
# the same vehicle and speed grid - are then reused by the next modules on the same worker. Measured
# 2026-12-20 (stop 29), five modules in one process (tuning, readme, static_modal, pareto, metrics),
# back to back: 399 instead of 573 XLA compilations, 77 instead of 86 s compiling, 154 instead of 167 s.
# Over a full run a worker reached ~26 000 mappings at most and released once or twice; one module adds
# at most ~9000, so a process stays far below the limit. Where either count cannot be read (no /proc),
# every module ends with the release, as before.


def _read_count(path: str, lines: bool = False) -> int | None:
    """The integer in ``path`` (or its number of lines), None where it cannot be read."""
    try:
        with open(path, "rb") as f:
            return sum(1 for _ in f) if lines else int(f.read())
    except (OSError, ValueError):
        return None


_MAPPING_LIMIT = _read_count("/proc/sys/vm/max_map_count")


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    yield
    mappings = _read_count("/proc/self/maps", lines=True)
    if _MAPPING_LIMIT is not None and mappings is not None and mappings < _MAPPING_LIMIT // 3:
        return
    jax.clear_caches()
    gc.collect()


# The modules that take longest first (sum of their test durations under pytest-xdist, 2026-12-20:
# trust 117 s, tuning 80, readme 70, covariance 63, metrics 62, iso8608 60, extensions 59,
# cli_contract 53, frequency 48, gradients 45, ...), the others after them in file order.
# pytest-xdist (pyproject.toml: whole modules per worker, ``--dist loadfile``, in this order) then
# starts the long modules first and fills in with the short ones, instead of leaving one worker
# alone with a long module at the end (measured: the two workers' sums 438 s and 438 s).
# The order within a module is kept.
_LONGEST_FIRST = ("test_trust", "test_tuning", "test_readme", "test_covariance", "test_metrics", "test_iso8608",
                  "test_extensions", "test_cli_contract", "test_frequency", "test_gradients", "test_sensitivity",
                  "test_static_modal", "test_pareto", "test_mobility", "test_cli", "test_batch", "test_lyapunov",
                  "test_statespace", "test_paper_study")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}

    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: each module's own order is kept
