"""Test session settings: float64, and one compilation cache shared by the whole session.

The cache is a fresh temporary directory per session (exported in the environment, so that the
subprocess tests and pytest-xdist workers share it) and is deleted at the end: identical programs
traced by different tests, by fresh ``jax.jit`` wrappers, after ``jax.clear_caches()`` or in a
fresh interpreter are compiled once. It changes no number (the same executables), only how often
XLA compiles them.
"""

import atexit
import os
import shutil
import tempfile

if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="trackride-jax-test-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

import trackride_jax  # noqa: E402,F401  (the package also enables x64 on import)
