"""The ``trackride`` command's persistent compilation cache and its "computing ..." notice.

Almost all of a first ``trackride`` run is XLA compiling the package's programs (seconds to a
minute and more per command on a 2-core machine); the programs are the same from run to run. The
command (the process started as ``trackride`` or ``python -m trackride_jax.cli``, not
:func:`trackride_jax.cli.main` called in-process and not ``import trackride_jax``) therefore keeps
them in JAX's persistent compilation cache (``jax_compilation_cache_dir``), every program however
small or quickly compiled, so that a repeated command loads them instead of compiling them again.
The cache holds compiled programs only, keyed (by JAX) on the program, the jax/jaxlib version, the
compiler options and the XLA flags: a cached program gives the same numbers as a compiled one.

Where:
    ``$TRACKRIDE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/trackride_jax/jax``, else
    ``~/.cache/trackride_jax/jax``. The folder only grows (JAX evicts nothing without the
    ``filelock`` package); deleting it is always safe.
Off:
    ``TRACKRIDE_NO_CACHE=1`` (any value but empty or ``0``). A folder that cannot be created or
    written turns the cache off for that run with one note on standard error; the command runs
    on as without the cache.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

CACHE_DIR_ENV = "TRACKRIDE_CACHE_DIR"
NO_CACHE_ENV = "TRACKRIDE_NO_CACHE"
CACHE_DIR_WORDS = "~/.cache/trackride_jax/jax, or $XDG_CACHE_HOME/trackride_jax/jax where that is set"
NOTICE_AFTER_S = 2.0
"""A command still computing this long after it started prints one "computing ..." line [s]."""


def cache_folder(environ=None) -> Path | None:
    """The compilation cache folder of the command (module docstring), or None where it is off."""
    environ = os.environ if environ is None else environ
    if environ.get(NO_CACHE_ENV, "").strip() not in ("", "0"):
        return None
    if environ.get(CACHE_DIR_ENV):
        return Path(environ[CACHE_DIR_ENV]).expanduser()
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "trackride_jax" / "jax"


def _writable(folder: Path) -> str | None:
    """None where ``folder`` exists or was created and a file can be written in it, else why not."""
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def writable_cache_folder(environ=None, stream=None) -> Path | None:
    """:func:`cache_folder`, created where missing, or None where the cache is off or the folder
    cannot be written (then one note on ``stream``, default standard error). Never raises for the
    folder. Imports no JAX."""
    folder = cache_folder(environ)
    if folder is None:
        return None
    why = _writable(folder)
    if why is not None:
        print(f"trackride: note: compilation cache off for this run: cannot write {folder} ({why}); "
              f"set {CACHE_DIR_ENV} to another folder or {NO_CACHE_ENV}=1", file=stream or sys.stderr)
        return None
    return folder


def use_compilation_cache(folder: Path) -> None:
    """Point JAX's persistent compilation cache at ``folder`` for this process, every program
    cached (``jax_persistent_cache_min_compile_time_secs`` 0,
    ``jax_persistent_cache_min_entry_size_bytes`` -1: no size limit). A later read or write
    error is a warning of JAX's (``jax_raise_persistent_cache_errors`` is off), not a failure."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


def enable_compilation_cache(environ=None, stream=None) -> Path | None:
    """:func:`writable_cache_folder`, then :func:`use_compilation_cache` on it; returns the folder
    or None (cache off or not writable)."""
    folder = writable_cache_folder(environ, stream)
    if folder is not None:
        use_compilation_cache(folder)
    return folder


class SlowNotice:
    """One line on standard error when a command is still computing ``after`` seconds after it
    started (``after``, default :data:`NOTICE_AFTER_S`; a first run is mostly compiling), so that a
    long wait is never silent. Standard
    output (tables, CSV on ``--out -``) is untouched. Use as a context manager around the command."""

    def __init__(self, command: str, folder: Path | None, after: float | None = None, stream=None):
        self.stream = stream
        after = NOTICE_AFTER_S if after is None else after
        if folder is not None:
            why = f"a first run compiles its programs; repeated runs load them from {folder}"
        else:
            why = "compiling its programs; the compilation cache is off"
        self.text = f"trackride {command}: computing ({why}) ...\n"
        self.timer = threading.Timer(after, self._show)
        self.timer.daemon = True

    def _show(self):
        stream = self.stream or sys.stderr
        try:
            stream.write(self.text)
            stream.flush()
        except (OSError, ValueError):  # standard error closed: nothing to tell
            pass

    def __enter__(self):
        self.timer.start()
        return self

    def __exit__(self, *exc):
        self.timer.cancel()
        return False
