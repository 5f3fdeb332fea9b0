"""``python -m trackride_jax.cli``: the same as the ``trackride`` command."""

from ._main import console_main

console_main()
