"""``python -m trackride_jax.cli``: the same as the ``trackride`` command."""

import sys

from ._main import main

sys.exit(main())
