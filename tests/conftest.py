"""Test session settings: float64 for every test.

A persistent JAX compilation cache shared by the session (tried in the issue-12 session to
save recompilations of identical programs) segfaulted inside jax's cache write
(``compilation_cache.put_executable_and_time``) during a full CI run with jax/jaxlib 0.10.2, so
the tests compile without it: a red CI costs more than the minutes it saved. Set
``JAX_COMPILATION_CACHE_DIR`` yourself to try it again.
"""

import jax

jax.config.update("jax_enable_x64", True)

import trackride_jax  # noqa: E402,F401  (the package also enables x64 on import)
