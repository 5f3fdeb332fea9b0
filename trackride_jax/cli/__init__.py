"""The ``trackride`` command line: one module per command, shared helpers in ``_common``.

Only this package parses arguments, prints and (through :mod:`trackride_jax.io`) writes files.
"""

from ._main import build_parser as build_parser
from ._main import console_main as console_main
from ._main import main as main
from ._main import parse_speeds as parse_speeds
from ._main import run_reproduce as run_reproduce
