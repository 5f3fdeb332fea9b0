"""Terrain files (TOML) and the CLI's --terrain option; the CLI's exits on a closed pipe."""

import subprocess
import sys

import numpy as np
import pytest

import trackride_jax as tr
from trackride_jax.cli import main


@pytest.mark.parametrize("terrain", [tr.Terrain(0.004, 0.9), tr.ISO8608Terrain("E", (1.7, 1.9), band=(0.05, 3.0),
                                                                               tolerance=0.02),
                                     tr.ExponentialTerrain([0.004, 0.0005], [0.3, 2.5]),
                                     tr.ISO8608Terrain("D", 3.0, band=(0.05, 3.0)),
                                     tr.ExponentialTerrain(None, [0.3, 0.9], [[0.5, -0.5], [-0.5, 0.5]])])
def test_terrain_file_round_trip(tmp_path, terrain):
    path = tmp_path / "t.toml"
    tr.save_terrain(path, terrain, name="course")
    back = tr.load_terrain(path)
    assert type(back) is type(terrain)
    for x, y in zip(terrain.exponential_components(), back.exponential_components()):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    q, q_back = terrain.noise_intensity(), back.noise_intensity()
    assert (q is None) == (q_back is None)
    if q is not None:
        np.testing.assert_array_equal(np.asarray(q), np.asarray(q_back))


@pytest.mark.parametrize("text, match", [
    ('model = "fractal"\n', "model must be one of"),
    ('model = "first_order"\nsigma2 = 0.01\n', r"missing field\(s\) \['alpha'\]"),
    ('model = "iso8608"\nclas = "E"\n', r"unknown field\(s\) \['clas'\]"),
    ('model = "iso8608"\nclass = "E"\ngd_n0 = 1e-3\n', "class or gd_n0"),
    ('model = "iso8608"\nclass = "E"\nwaviness = 4.0\n', "waviness must lie in"),
    ('model = "exponential"\nc = [0.1]\na = [1.0]\nnoise_intensity = [0.1]\n', "list of rows"),
    ('model = "exponential"\nc = [0.1]\na = [-1.0]\n', "a must be positive"),
    ('model = "first_order"\nsigma2 = \n', "not valid TOML"),
    # a value of the wrong type, and an empty list, named by the field
    ('model = "first_order"\nsigma2 = "x"\nalpha = 1.5\n', r"field 'sigma2' must be a number .*got 'x'"),
    ('model = "exponential"\nc = []\na = []\n', r"field 'c' must be a number or a non-empty list"),
    ('model = "iso8608"\nclass = "E"\nband = [0.05, "3"]\n', r"field 'band' must be"),
    ('model = "first_order"\nsigma2 = true\nalpha = 1.5\n', r"field 'sigma2' must be a number"),
])
def test_bad_terrain_files_name_file_and_field(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(tr.InvalidParameterError, match=match) as info:
        tr.load_terrain(path)
    assert str(path) in str(info.value)


def test_terrain_file_not_utf8_names_file_and_position(tmp_path, capsys):
    text = 'name = "piste d\u2019essai"\nmodel = "first_order"  # \u00ab gravier \u00bb\nsigma2 = 0.01\nalpha = 1.5\n'
    path = tmp_path / "cp1252.toml"
    path.write_bytes(text.encode("cp1252"))  # Windows-1252: the quote is 0x92, the guillemet 0xab
    with pytest.raises(tr.InvalidParameterError) as info:
        tr.load_terrain(path)
    # counted on the text above: 'name = "piste d' is 15 characters (and bytes) before the quote
    assert str(info.value) == (f"terrain file {path}: not UTF-8 text: byte 0x92 at byte offset 15 (line 1, column 16: "
                               "invalid start byte); save the file as UTF-8")
    assert main(["rms", "--terrain", str(path), "--speeds", "5"]) == 2
    assert capsys.readouterr().err == f"trackride: error: {info.value}\n"
    path.write_text(text, encoding="utf-8")
    back = tr.load_terrain(path)
    assert (float(back.sigma2), float(back.alpha)) == (0.01, 1.5)


def test_cli_terrain_option_equals_the_api(tmp_path, capsys):
    path = tmp_path / "iso.toml"
    path.write_text('model = "iso8608"\nclass = "E"\nwaviness = 1.8\nband = [0.05, 3.0]\n')
    assert main(["rms", "--terrain", str(path), "--speeds", "5,10", "--out", str(tmp_path / "rms.csv")]) == 0
    from helpers import csv_lines

    rows = np.loadtxt(csv_lines(tmp_path / "rms.csv")[1:], delimiter=",")
    ref = tr.rms_hull_accelerations(tr.paper_vehicle(), tr.ISO8608Terrain("E", 1.8, band=(0.05, 3.0)),
                                    np.array([5.0, 10.0]))
    np.testing.assert_allclose(rows[:, 1], ref.bounce, rtol=1e-12)
    assert "ISO8608Terrain" in capsys.readouterr().out
    assert main(["rms", "--terrain", str(tmp_path / "missing.toml")]) == 2


def test_closed_pipe_ends_quietly():
    proc = subprocess.Popen([sys.executable, "-m", "trackride_jax.cli", "rms", "--speeds", "1:18:1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader leaves before the first line is written (as `| head` does, earlier)
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode == 141


@pytest.mark.parametrize("layout", ["unbuffered", "buffered"])
@pytest.mark.parametrize("reader_leaves", [True, False])
def test_csv_to_standard_output_is_whole_or_ends_with_status_141(monkeypatch, reader_leaves, layout):
    """``trackride rms --out - | head -1``: the CSV (~190 kB) is one write to a pipe that holds 64 kB.
    Under ``PYTHONUNBUFFERED=1`` (``python -u``, common in containers) ``sys.stdout.buffer`` is the raw
    file, whose write returns the part the kernel took when the reader leaves in the middle (or a
    signal interrupts it), without an error: a single write ended the command with status 0 and half
    a CSV. Now the rest is written and the next write fails: 141, as for the table. A reader that
    stays gets every row, in either layout of standard output."""
    import io
    import os
    import threading

    read_fd, write_fd = os.pipe()
    got = bytearray()

    def reader():
        with os.fdopen(read_fd, "rb", buffering=0) as fh:
            while chunk := fh.read(4096):
                got.extend(chunk)
                if reader_leaves and b"\n" in got:
                    return  # like `head -1`: one line, then the pipe's read end is closed

    thread = threading.Thread(target=reader)
    thread.start()
    raw = io.FileIO(write_fd, "w", closefd=False)
    out = (io.TextIOWrapper(raw, write_through=True) if layout == "unbuffered"  # as Python builds it for -u
           else io.TextIOWrapper(io.BufferedWriter(raw)))
    monkeypatch.setattr(sys, "stdout", out)
    try:
        status = main(["rms", "--speeds", "0.05:200:0.05", "--out", "-"])
    finally:
        os.close(write_fd)
        thread.join(timeout=60)
    if reader_leaves:
        assert status == 141
    else:
        assert status == 0
        lines = [line for line in got.decode().splitlines() if not line.startswith("#")]
        assert lines[0].startswith("speed_m_per_s") and len(lines) == 1 + 4000
        assert float(lines[-1].split(",")[0]) == pytest.approx(200.0, rel=1e-12)


@pytest.mark.parametrize("argv,option", [(["rms", "--k-s", "abc"], "--k-s"), (["rms", "--solver", "lu"], "--solver"),
                                         (["terrain", "foo", "x.csv"], "action"), (["rms", "--bogus"], "--bogus")])
def test_argparse_errors_are_one_line_with_status_2(capsys, argv, option):
    """Bad input is one line naming the option and status 2 (docs/cli.md), argparse's own errors too."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and option in err and "usage" not in err, err


def test_exponential_terrain_file_keeps_its_band(tmp_path):
    """A fitted terrain's band is written and read back (also through a PyTree round trip); a file
    without one (as written before) still loads, with no band; a bad band is named."""
    import jax

    terrain = tr.ExponentialTerrain([0.004, 0.0005], [0.3, 2.5], band=(0.0195, 1.25))
    path = tmp_path / "fitted.toml"
    tr.save_terrain(path, terrain, name="fitted")
    assert "band = [0.0195, 1.25]" in path.read_text()
    back = tr.load_terrain(path)
    assert back.band == (0.0195, 1.25)
    np.testing.assert_array_equal(np.asarray(back.c), np.asarray(terrain.c))
    assert jax.tree_util.tree_map(lambda x: x, terrain).band == (0.0195, 1.25)
    old = tmp_path / "old.toml"
    old.write_text('model = "exponential"\nc = [0.004, 0.0005]\na = [0.3, 2.5]\n')
    assert tr.load_terrain(old).band is None
    old.write_text('model = "exponential"\nc = [0.004]\na = [0.3]\nband = [1.0, 0.5]\n')
    with pytest.raises(tr.TerrainFileError, match="band must be"):
        tr.load_terrain(old)
