"""Test session settings: float64 for every test, XLA's backend optimisation, CPU fusion emitters and
HLO verifier off, the garbage collector less often, and compiled programs released before the
process nears the kernel's limit of memory mappings.

Each XLA CPU executable holds memory mappings for its code; a full run compiles thousands of
programs, and a process that reaches the kernel's limit of memory mappings (``vm.max_map_count``)
segfaults inside XLA. So jit caches are cleared (``jax.clear_caches``, then a garbage collection)
after a module once the process holds a third of that limit (``_release_compiled_programs``), and
no persistent compilation cache is used. Numbers are unchanged: only recompilation of programs a
later module needs again.

The suite's time is almost all compilation of distinct programs, so what shortens it is fewer
distinct programs (shared shapes, vehicles and speed grids across tests) and cheaper compilation
(the settings below), not caching. Whole modules run on two pytest-xdist workers, longest first
(``pytest_collection_modifyitems``). What each setting saved, and the suite's time, are measured
in benchmarks/RESULTS.md; docs/testing.md says how the suite runs.
"""

import gc
import os
import subprocess
import sys

# XLA's CPU fusion emitters off for the test session (must be in XLA_FLAGS before JAX creates its
# CPU client, hence before ``import jax``): XLA then emits each fusion by its classic elemental
# LLVM emitter instead of the newer MLIR-based pipeline, which costs most of the compile time of
# the package's small programs (about half of it on a 2-core machine; benchmarks/RESULTS.md).
# The numbers differ from the production build's only
# by rounding (2e-15 relative on that sweep: another summation order); test_trust compares the two
# in a fresh production-settings process (1e-12). A user's own XLA_FLAGS are kept.
# The second flag skips XLA's HLO verifier, the invariant check XLA runs after its HLO passes (it
# checks the compiler's own output and changes nothing): 15-20 % of the compile time of a tuning
# step. The production-settings
# check in test_trust runs without any of these flags, so the verifier still sees what it compiles.
# Both settings (this one and the backend optimisation below) are also put in the environment, so
# that the Python processes the tests start (CLI commands, a sharded run) compile the same way.
# XLA aborts the process on a flag it does not know, so the flags are first tried in a short child
# process (0.2 s, ``_PROBE`` below; a jaxlib that lacks one just runs the suite without them). Test
# workers started by pytest-xdist inherit the environment, so only the first process tries them.
# The third flag compiles each program's LLVM module in one piece: by default XLA:CPU splits it
# into parts that its thread pool compiles in parallel, which costs CPU time (splitting, a thread
# hand-off per part) and on two cores busy with two test workers gains no wall time (about 10 % of
# the suite's wall and CPU time; benchmarks/RESULTS.md). Like the emitter setting it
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
# thousands of distinct small programs, not by running them (one default kernel compiles in about
# half the time; benchmarks/RESULTS.md). ``TRACKRIDE_TEST_OPTIMIZED=1`` runs the suite with
# the production compiler settings; test_trust checks that both give the same numbers (1e-12).
if not PRODUCTION_SETTINGS:  # also when jax was imported before this file (a plugin) and missed the variable
    jax.config.update("jax_disable_most_optimizations", True)


# Python's cyclic garbage collector less often (a young-generation collection every 100 000 net
# allocations instead of 700): tracing and lowering allocate millions of short-lived objects, and
# the default thresholds spent about 4 % of the time in collections, these a few tenths of a
# second per module. A release of the compiled programs (below) ends with a full collection.
gc.set_threshold(100_000, 50, 1000)


# Compiled programs are released (``jax.clear_caches``, then a full collection) after a module once the
# process holds a third of the kernel's memory-mapping limit (``vm.max_map_count``, 65530 here), not
# after every module: the programs a module compiles - the eager operations' small ones above all, and kernels of
# the same vehicle and speed grid - are then reused by the next modules on the same worker
# (about 30 % fewer XLA compilations over five modules in one process). Over a full run a worker reached ~26 000 mappings at most and released once or twice; one module adds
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


# The modules that take longest first (by the sum of their test durations under pytest-xdist), the
# others after them in file order.
# pytest-xdist (pyproject.toml: whole modules per worker, ``--dist loadfile``, in this order) then
# starts the long modules first and fills in with the short ones, instead of leaving one worker
# alone with a long module at the end (the two workers then end within a second of each other).
# The order within a module is kept.
_LONGEST_FIRST = ("test_trust", "test_tuning", "test_readme", "test_covariance", "test_metrics", "test_iso8608",
                  "test_extensions", "test_cli_contract", "test_frequency", "test_gradients", "test_sensitivity",
                  "test_static_modal", "test_pareto", "test_mobility", "test_cli", "test_batch", "test_lyapunov",
                  "test_statespace", "test_paper_study")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}

    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: each module's own order is kept
