"""A pytest plugin that says where the test suite's time goes: JAX tracing, lowering, XLA compilation.

The suite's wall time is mostly compilation of distinct programs, so a timing per
test is not enough to see what to change: this plugin records, per test and per module, the
seconds JAX spends tracing to a jaxpr, lowering to MLIR and compiling with XLA (from
``jax.monitoring`` duration events), the number of XLA compilations, and which jitted functions
were compiled how often (from ``jax_log_compiles``).

Usage (from the repository root)::

    PYTHONPATH=benchmarks python -m pytest -q -n 0 -p pytest_compile_profile [tests/...]

(``-n 0``: one process; the suite otherwise runs on pytest-xdist workers, whose figures this
plugin does not collect.)

A summary (per module, then the 15 most expensive compiled functions) is printed at the end;
``COMPILE_PROFILE=path.json`` also writes the raw figures. Measurement only: it changes no
setting that affects the numbers (it turns on ``jax_log_compiles``, which only logs).
"""

from __future__ import annotations

import collections
import json
import logging
import os
import re
import time

import jax
import pytest

_PER_TEST: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
_COUNT: collections.Counter = collections.Counter()
_SECONDS: collections.Counter = collections.Counter()
_BY_TEST: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
_CURRENT: dict[str, str | None] = {"test": None}
_EVENTS = (("backend_compile", "compile_s"), ("jaxpr_trace", "trace_s"), ("to_mlir", "lower_s"))


def _on_duration(event: str, seconds: float, **_: object) -> None:
    test = _CURRENT["test"]
    if test is None:
        return
    for key, name in _EVENTS:
        if key in event:
            _PER_TEST[test][name] += seconds
            if name == "compile_s":
                _PER_TEST[test]["compiles"] += 1
            return


class _CompileLog(logging.Handler):
    """Counts 'Finished XLA compilation of <name> in <s> sec' records per function name."""

    _pattern = re.compile(r"Finished XLA compilation of (.*) in ([0-9.e+-]+) sec")

    def emit(self, record: logging.LogRecord) -> None:
        match = self._pattern.search(record.getMessage())
        if match:
            _COUNT[match.group(1)] += 1
            _SECONDS[match.group(1)] += float(match.group(2))
            test = _CURRENT["test"]
            if test is not None:  # which test compiled what (the JSON's "by_test")
                _BY_TEST[test][match.group(1)] += float(match.group(2))


def pytest_configure(config):
    jax.monitoring.register_event_duration_secs_listener(_on_duration)
    jax.config.update("jax_log_compiles", True)
    logger = logging.getLogger("jax")
    logger.addHandler(_CompileLog(level=logging.DEBUG))
    logger.setLevel(logging.WARNING)
    logger.propagate = False  # the compile log is for this plugin, not the terminal


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _CURRENT["test"] = item.nodeid
    start = time.perf_counter()
    yield
    _PER_TEST[item.nodeid]["wall_s"] += time.perf_counter() - start
    _CURRENT["test"] = None


def pytest_terminal_summary(terminalreporter):
    modules: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for test, figures in _PER_TEST.items():
        modules[test.split("::")[0]].update(figures)
    total = collections.Counter()
    for figures in modules.values():
        total.update(figures)
    write = terminalreporter.write_line
    write("")
    write("compile profile: wall [s], XLA compile [s], compilations, lowering [s], tracing [s]")
    for name, f in sorted(modules.items(), key=lambda kv: -kv[1]["wall_s"]):
        write(f"{f['wall_s']:8.1f} {f['compile_s']:8.1f} {f['compiles']:6d} {f['lower_s']:7.1f} "
              f"{f['trace_s']:7.1f}  {name}")
    write(f"{total['wall_s']:8.1f} {total['compile_s']:8.1f} {total['compiles']:6d} {total['lower_s']:7.1f} "
          f"{total['trace_s']:7.1f}  all")
    write("most expensive compiled functions: seconds, compilations, name")
    for name, seconds in _SECONDS.most_common(15):
        write(f"{seconds:8.1f} {_COUNT[name]:6d}  {name}")
    path = os.environ.get("COMPILE_PROFILE")
    if path:
        with open(path, "w") as fh:
            json.dump({"tests": {k: dict(v) for k, v in _PER_TEST.items()}, "compiles": dict(_COUNT),
                       "compile_seconds": dict(_SECONDS),
                       "by_test": {k: dict(v) for k, v in _BY_TEST.items()}}, fh, indent=1)
