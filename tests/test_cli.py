import csv

import numpy as np
import pytest

import trackride_jax as tr
from trackride_jax import cli
from trackride_jax import io as tio
from helpers import VEHICLES


def _read(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_rms_command_writes_csv_equal_to_library(tmp_path, capsys):
    out = tmp_path / "rms.csv"
    assert cli.main(["rms", "--speeds", "2:10:4", "--sigma2", "0.02", "--out", str(out)]) == 0
    header, data = _read(out)
    assert header == ["speed_m_per_s", "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2"]
    np.testing.assert_array_equal(data[:, 0], [2.0, 6.0, 10.0])
    ref = tr.rms_hull_accelerations(tr.paper_vehicle(), tr.Terrain(0.02, 1.5), data[:, 0])
    np.testing.assert_allclose(data[:, 1], ref.bounce, rtol=1e-14)
    np.testing.assert_allclose(data[:, 2], ref.pitch, rtol=1e-14)
    assert "10.000" in capsys.readouterr().out


def test_vehicle_file_round_trip(tmp_path):
    v = VEHICLES["n3"]()
    path = tmp_path / "v.toml"
    tio.save_vehicle(path, v, name="three wheels")
    back = tio.load_vehicle(path)
    for field, value in v.to_dict().items():
        np.testing.assert_array_equal(getattr(back, field), value)
    out = tmp_path / "rms.csv"
    assert cli.main(["rms", "--vehicle", str(path), "--speeds", "4,8", "--out", str(out)]) == 0
    _, data = _read(out)
    np.testing.assert_allclose(data[:, 1], tr.rms_hull_accelerations(v, tr.Terrain(0.01, 1.5), [4.0, 8.0]).bounce,
                               rtol=1e-14)


@pytest.mark.parametrize("text,pattern", [
    ("hull_mass = [", "not valid TOML"),
    ("hull_mass = 1.0\n", "missing field"),
    ("spring = 1.0\n", "unknown field.*spring"),
])
def test_malformed_vehicle_file(tmp_path, text, pattern):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"bad.toml.*{pattern}"):
        tio.load_vehicle(path)


def test_bad_field_value_in_file_names_file_and_field(tmp_path, capsys):
    lines = tio.vehicle_to_toml(tr.paper_vehicle()).splitlines()
    good = "\n".join(line for line in lines if not line.startswith("k_s ")) + "\nk_s = 115675.0\n"
    path = tmp_path / "neg.toml"
    path.write_text(good.replace("k_s = 115675.0", "k_s = -1.0"))
    with pytest.raises(ValueError, match="neg.toml.*k_s must be non-negative"):
        tio.load_vehicle(path)
    path.write_text(good.replace("k_s = 115675.0", 'k_s = "soft"'))
    with pytest.raises(ValueError, match="neg.toml.*'k_s' must be a number"):
        tio.load_vehicle(path)
    assert cli.main(["rms", "--vehicle", str(path)]) == 2
    assert "k_s" in capsys.readouterr().err
    assert cli.main(["rms", "--speeds", "1:5:-1"]) == 2
    assert cli.main(["rms", "--speeds", "0,5"]) == 2


def test_atomic_write_keeps_previous_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "out.csv"
    tio.write_csv(path, ["a"], [[1.0]])
    before = path.read_text()

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tio.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        tio.write_csv(path, ["a"], [[2.0]])
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temporary left behind
