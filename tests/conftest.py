import jax

jax.config.update("jax_enable_x64", True)

import trackride_jax  # noqa: E402,F401  (the package also enables x64 on import)
