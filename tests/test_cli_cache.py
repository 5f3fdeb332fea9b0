"""The ``trackride`` command's turnaround: --help without JAX, the persistent compilation cache
(used, relocated, opted out, unwritable), the "computing ..." line on standard error."""

import os
import subprocess
import sys

import jax
import pytest

from trackride_jax.cli import _cache, main

# the console script's way in: sys.argv[0] is the `trackride` script, then console_main()
_CONSOLE = """
import sys
sys.argv = ["trackride", *sys.argv[1:]]
from trackride_jax.cli import console_main
try:
    console_main()
except SystemExit as exc:
    code = exc.code
print("imported: " + ",".join(m for m in ("jax", "jaxlib", "trackride_jax._api") if m in sys.modules), file=sys.stderr)
sys.exit(code)
"""


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["rms", "--help"], ["tune", "--help"],
                                  ["rms", "--k-s", "abc"]])
def test_help_version_and_argument_errors_do_not_import_jax(argv):
    """Answered from the parser alone: neither JAX nor the library is imported (it was: 1.5-5 s
    before the first line of `trackride --help`)."""
    proc = subprocess.run([sys.executable, "-c", _CONSOLE, *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == (2 if "abc" in argv else 0), proc.stderr
    assert proc.stderr.splitlines()[-1] == "imported: ", proc.stderr
    if argv == ["--version"]:
        assert proc.stdout.startswith("trackride_jax ")
    elif "abc" not in argv:
        assert "usage: trackride" in proc.stdout


def test_python_m_help_does_not_import_jax():
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "trackride_jax.cli", "sensitivity", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "--outputs" in proc.stdout
    assert "absorbed_power" in proc.stdout and "wk_vertical" in proc.stdout  # the registry's names, still listed
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time")}
    assert "trackride_jax.cli._sensitivity" in imported
    assert "trackride_jax._api" not in imported and "trackride_jax.analysis._sensitivity" not in imported


def test_cache_folder_from_the_environment(tmp_path):
    home = os.path.expanduser("~")
    assert _cache.cache_folder({}) == _cache.Path(home, ".cache", "trackride_jax", "jax")
    assert _cache.cache_folder({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "trackride_jax" / "jax"
    assert _cache.cache_folder({"TRACKRIDE_CACHE_DIR": str(tmp_path / "c"), "XDG_CACHE_HOME": "/x"}) == tmp_path / "c"
    for off in ("1", "yes", "true"):
        assert _cache.cache_folder({"TRACKRIDE_NO_CACHE": off, "TRACKRIDE_CACHE_DIR": str(tmp_path)}) is None
    assert _cache.cache_folder({"TRACKRIDE_NO_CACHE": "0", "TRACKRIDE_CACHE_DIR": str(tmp_path)}) == tmp_path


def test_the_command_writes_its_compiled_programs_into_the_cache_folder(tmp_path):
    """A `trackride modes` process with TRACKRIDE_CACHE_DIR: the folder fills with compiled programs;
    the table on standard output is the in-process command's."""
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != "TRACKRIDE_NO_CACHE"}
    env["TRACKRIDE_CACHE_DIR"] = str(cache)
    proc = subprocess.run([sys.executable, "-m", "trackride_jax.cli", "modes"], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len([p for p in cache.iterdir() if not p.name.startswith(".")]) >= 1
    assert proc.stdout.splitlines()[0].split() == ["mode", "kind", "f_n", "[Hz]", "f_d", "[Hz]", "zeta"]


def _as_command(argv, capsys):
    code = main(argv, as_command=True)
    return code, *capsys.readouterr()


def test_opted_out_or_unwritable_cache_leaves_no_folder_and_the_command_runs(tmp_path, monkeypatch, capsys):
    """TRACKRIDE_NO_CACHE=1: no folder, JAX's cache setting untouched. A folder that cannot be
    created (below a regular file): one note on standard error, the command runs as without it."""
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("TRACKRIDE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("TRACKRIDE_NO_CACHE", "1")
    code, out, err = _as_command(["modes"], capsys)
    assert code == 0 and not (tmp_path / "cache").exists() and "cannot write" not in err
    assert jax.config.jax_compilation_cache_dir == before
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("TRACKRIDE_CACHE_DIR", str(tmp_path / "file" / "cache"))
    monkeypatch.delenv("TRACKRIDE_NO_CACHE")
    code, out_bad, err = _as_command(["modes"], capsys)
    assert code == 0 and out_bad == out
    assert f"compilation cache off for this run: cannot write {tmp_path / 'file' / 'cache'}" in err
    assert jax.config.jax_compilation_cache_dir == before


def test_a_long_command_says_so_on_standard_error_only(monkeypatch, capsys):
    """The command process prints one 'computing ...' line on standard error once a command has
    worked for NOTICE_AFTER_S (2 s; here 0.05 s): standard output is the same as without it."""
    assert main(["rms", "--speeds", "5", "--out", "-"]) == 0
    plain = capsys.readouterr()
    assert plain.err == ""
    import time

    import trackride_jax.cli._rms as cli_rms

    compute = cli_rms.rms_hull_accelerations

    def slow(*args, **kwargs):  # a computation that outlasts the notice's delay
        time.sleep(0.3)
        return compute(*args, **kwargs)

    monkeypatch.setattr(cli_rms, "rms_hull_accelerations", slow)
    monkeypatch.setattr(_cache, "NOTICE_AFTER_S", 0.05)
    code, out, err = _as_command(["rms", "--speeds", "5", "--out", "-"], capsys)
    assert code == 0
    assert err == "trackride rms: computing (compiling its programs; the compilation cache is off) ...\n"
    strip = [line for line in out.splitlines() if not line.startswith("# created:")]
    assert strip == [line for line in plain.out.splitlines() if not line.startswith("# created:")]
