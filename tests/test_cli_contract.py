"""The CLI's contract at its edges: --out targets checked before any work, '-' and special files,
Ctrl-C, single-speed metrics (issue 15 items 1, 3, 4, 5)."""

import os
import stat
import threading

import pytest

import trackride_jax.cli._rms as cli_rms
import trackride_jax.cli._sensitivity as cli_sensitivity
from trackride_jax.cli import main


def test_out_dash_is_standard_output_and_creates_no_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["rms", "--speeds", "5,10", "--out", "-"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "speed_m_per_s,rms_bounce_m_per_s2,rms_pitch_rad_per_s2" and len(out) == 3
    assert not (tmp_path / "-").exists()


def test_a_fifo_is_written_in_place_never_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    assert main(["rms", "--speeds", "5", "--out", str(fifo)]) == 0
    reader.join(timeout=60)
    assert got and got[0].startswith("speed_m_per_s,")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@pytest.mark.parametrize("argv, match", [
    (["rms", "--out", "{dir}"], "--out: .* is a directory"),
    (["metrics", "--out", "{file}"], "--out: .* is not a directory"),
    (["modes", "--out", "{file}"], "--out: .* is not a directory"),
    (["psd", "--out", "-"], "--out must be a directory"),
    (["rms", "--out", "{file}/sub/rms.csv"], "--out: cannot create directory"),
])
def test_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys, argv, match):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    argv = [x.format(dir=tmp_path, file=a_file) for x in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    import re

    assert re.search(match, err), err


def test_out_is_checked_before_any_work(tmp_path, monkeypatch, capsys):
    def no_work(*args, **kwargs):
        raise AssertionError("the computation ran before --out was checked")

    monkeypatch.setattr(cli_sensitivity, "run_sensitivity", no_work)
    a_file = tmp_path / "f"
    a_file.write_text("x")
    assert main(["sensitivity", "--out", str(a_file / "deeper")]) == 2
    assert "--out" in capsys.readouterr().err


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_rms, "rms_hull_accelerations", interrupted)
    assert main(["rms", "--speeds", "5"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "trackride rms: interrupted"


def test_metrics_at_one_speed(capsys):
    assert main(["metrics", "--speeds", "10"]) == 0
    out = capsys.readouterr().out
    assert "speed_range" not in out and "not searched" in out
