"""Gradient sensitivity reports: derivatives against finite differences, elasticities, ranking,
summary, report files and the ``sensitivity`` subcommand.

Cost: two reverse-mode Jacobians (paper vehicle: bounce and pitch; the 3-wheel vehicle: every
output of the registry) at three speeds, one per default band; everything else reuses them.
"""

import argparse
import csv
import functools
import importlib.util
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.figure import Figure

import trackride_jax as tr
from trackride_jax.analysis import _sensitivity as S
from trackride_jax import io as tio
from trackride_jax.cli._sensitivity import add_parser, heatmap_file_name
from trackride_jax.plotting._sensitivity import plot_elasticity_heatmap, plot_elasticity_heatmaps
from helpers import VEHICLES

SPEEDS = np.array([3.0, 9.0, 15.0])  # one speed in each default band (low, mid, high)
TERRAIN = tr.Terrain(0.01, 1.5)
# vehicle -> (outputs, station [m]); paper: explicit lags, n3: lags derived from wheel_x and c_s[2] = 0
CASES = {"paper": (("bounce", "pitch"), 0.0), "n3": (tuple(S.OUTPUTS), 0.5)}

# The finite-difference reference: the same outputs, jitted, through the modal solver instead of
# the Kronecker solver the Jacobian uses: an independent path, cheap enough to evaluate 4 x P
# times, and smooth to rounding level (the Kronecker and Bartels-Stewart values of the
# We-weighted output carry ~1e-11 relative rounding noise, which a 1e-4 step turns into ~1e-5).
FD_SOLVER = "modal"
_evaluate = jax.jit(S.evaluate_outputs, static_argnames=("station", "names", "formulation", "solver"))


@pytest.fixture(scope="module")
def results():
    out = {}
    for name, (outputs, station) in CASES.items():
        vehicle = VEHICLES[name]()
        out[name] = (vehicle, S.sensitivities(vehicle, TERRAIN, SPEEDS, outputs=outputs, station=station))
    return out


def _fd_jacobian(vehicle, terrain, names, station):
    """4th-order central differences of the jitted output function w.r.t. every flat parameter."""
    leaves, treedef = jax.tree_util.tree_flatten((vehicle, terrain))
    sizes = [np.size(leaf) for leaf in leaves]
    shapes = [np.shape(leaf) for leaf in leaves]
    flat = np.concatenate([np.ravel(np.asarray(leaf, dtype=float)) for leaf in leaves])
    # h = 1e-4 |p|, but at least 1e-5 x the largest |value| of the field: a parameter at 0 (c_s = 0,
    # lags[1] = 0) or near it (the paper's wheel_x[3] = 0.01 m, a position) gets a usable step
    leaf_scale = np.concatenate([np.full(n, np.max(np.abs(np.asarray(leaf, dtype=float)))) for n, leaf in
                                 zip(sizes, leaves)])
    speeds = jnp.asarray(SPEEDS)

    def f(x):
        parts = np.split(x, np.cumsum(sizes)[:-1])
        new = [jnp.asarray(p.reshape(s)) for p, s in zip(parts, shapes)]
        v, t = jax.tree_util.tree_unflatten(treedef, new)  # bypasses validation (c_s may go < 0)
        return np.asarray(_evaluate(v, t, speeds, station=station, names=names, solver=FD_SOLVER))

    cols = []
    for j in range(flat.size):
        h = 1e-4 * max(abs(flat[j]), 0.1 * leaf_scale[j])
        fx = {}
        for k in (-2, -1, 1, 2):
            x = flat.copy()
            x[j] += k * h
            fx[k] = f(x)
        cols.append((-fx[2] + 8 * fx[1] - 8 * fx[-1] + fx[-2]) / (12 * h))
    return np.stack(cols, axis=-1), f(flat)  # (O, S, P), values


# -- derivatives -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_every_derivative_matches_finite_differences(results, name):
    vehicle, res = results[name]
    outputs, station = CASES[name]
    fd, values = _fd_jacobian(vehicle, TERRAIN, outputs, res.station)
    np.testing.assert_allclose(res.values, values, rtol=1e-9)  # Kronecker (res) vs modal
    assert res.derivatives.shape == fd.shape == (len(res.outputs), SPEEDS.size, len(res.parameters))
    # relative to the largest |derivative| of each (output, parameter) over the speeds; a floor of
    # elasticity 1e-4 keeps parameters without influence from comparing rounding noise
    floor = 1e-4 * np.abs(res.values)[:, :, None] / np.maximum(np.abs(res.parameter_values), 1e-300)
    scale = np.maximum(np.max(np.abs(fd), axis=1, keepdims=True), floor)
    rel = np.abs(res.derivatives - fd) / scale
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    assert rel.max() < 1e-5, (f"{res.outputs[worst[0]]} at {SPEEDS[worst[1]]} m/s w.r.t. "
                              f"{res.parameters[worst[2]]}: AD {res.derivatives[worst]!r}, FD {fd[worst]!r}")
    # every field was checked, with a real (non-negligible) sensitivity somewhere
    for field in set(res.parameter_fields):
        cols = [j for j, f in enumerate(res.parameter_fields) if f == field]
        assert np.max(np.abs(res.elasticities[:, :, cols])) > 1e-3, field


def test_values_match_the_public_metrics(results):
    """The assembled outputs are the package's public metrics (modal solver: another code path)."""
    vehicle, res = results["paper"]
    ref = tr.rms_hull_accelerations(vehicle, TERRAIN, SPEEDS, solver="modal")
    np.testing.assert_allclose(res.values[0], ref.bounce, rtol=1e-9)
    np.testing.assert_allclose(res.values[1], ref.pitch, rtol=1e-9)

    # the per-wheel outputs, sliced out of one stacked rms_outputs call (the pass-through outputs
    # wk_vertical, we_pitch, absorbed_power are the public functions themselves)
    vehicle, res = results["n3"]
    kw = dict(solver="modal")

    def rows(prefix):
        return res.values[[i for i, o in enumerate(res.outputs) if re.fullmatch(prefix + r"\[\d\]", o)]].T

    defl = tr.rms_suspension_deflection(vehicle, TERRAIN, SPEEDS, **kw)
    np.testing.assert_allclose(rows("deflection"), defl, rtol=1e-9)
    np.testing.assert_allclose(res.values[res.output_index("max_deflection")], defl.max(axis=1), rtol=1e-9)
    ratio = tr.wheel_load(vehicle, TERRAIN, SPEEDS, **kw).ratio
    np.testing.assert_allclose(rows("wheel_load_ratio"), ratio, rtol=1e-9)
    np.testing.assert_allclose(res.values[res.output_index("max_wheel_load_ratio")], ratio.max(axis=1), rtol=1e-9)


def test_one_reverse_pass(results, monkeypatch):
    """All outputs x speeds from one linearisation of the output function (one ``jax.vjp``, its
    pullback vmapped over the outputs: what ``jax.jacrev`` does)."""
    calls = []
    real = jax.vjp

    def counting(fun, *args, **kwargs):
        if isinstance(fun, functools.partial) and fun.func is S.evaluate_outputs:
            calls.append(1)
        return real(fun, *args, **kwargs)

    monkeypatch.setattr(jax, "vjp", counting)
    vehicle, res = results["paper"]
    again = S.sensitivities(vehicle, TERRAIN, SPEEDS, outputs=CASES["paper"][0])
    assert len(calls) == 1
    np.testing.assert_array_equal(again.derivatives, res.derivatives)


# -- elasticities and labels -------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_elasticity_is_derivative_times_p_over_y(results, name):
    _, res = results[name]
    p = res.parameter_values
    expected = res.derivatives * p[None, None, :] / res.values[:, :, None]
    expected[:, :, p == 0] = 0.0
    np.testing.assert_allclose(res.elasticities, expected, rtol=1e-14, atol=0)
    # responses are linear in the terrain's standard deviation: elasticity w.r.t. sigma2 is exactly
    # 1/2 for every rms output and 1 for absorbed power (a mean square)
    j = res.parameter_index("sigma2")
    for o, out in enumerate(res.output_names):
        np.testing.assert_allclose(res.elasticities[o, :, j], 1.0 if out == "absorbed_power" else 0.5, rtol=1e-10)


def test_parameter_at_zero_keeps_derivative(results):
    _, res = results["n3"]
    assert res.parameter_values[res.parameter_index("c_s[2]")] == 0.0
    assert np.all(res.elasticities[:, :, res.parameter_index("c_s[2]")] == 0.0)
    assert np.max(np.abs(res.derivatives[:, :, res.parameter_index("c_s[2]")])) > 0
    _, res = results["paper"]
    j = res.parameter_index("lags[1]")
    assert res.parameter_values[j] == 0.0 and np.all(res.elasticities[:, :, j] == 0.0)


def test_labels_and_units(results):
    _, res = results["paper"]
    n = 7
    expected = (["hull_mass", "hull_pitch_inertia"] + [f"wheel_mass[{i}]" for i in range(1, n + 1)]
                + [f"wheel_x[{i}]" for i in range(1, n + 1)] + [f"k_s[{i}]" for i in range(1, n + 1)]
                + [f"c_s[{i}]" for i in range(1, n + 1)] + [f"k_w[{i}]" for i in range(1, n + 1)] + ["k_tt"]
                + [f"lags[{i}]" for i in range(1, n + 1)] + ["sigma2", "alpha"])
    assert list(res.parameters) == expected
    assert res.parameter_units[res.parameter_index("k_s[3]")] == "N/m"
    assert res.parameter_units[res.parameter_index("c_s[3]")] == "N s/m"
    assert res.parameter_units[res.parameter_index("hull_pitch_inertia")] == "kg m^2"
    assert res.parameter_units[res.parameter_index("sigma2")] == "m^2"
    assert res.parameter_wheels[res.parameter_index("k_s[3]")] == 3
    assert res.parameter_values[res.parameter_index("k_s[3]")] == 115675.0
    assert res.output_units == ("m/s^2", "rad/s^2")
    _, res3 = results["n3"]
    assert "lags[1]" not in res3.parameters and len(res3.parameters) == 2 + 5 * 3 + 1 + 2
    assert res3.outputs[6:9] == ("deflection[1]", "deflection[2]", "deflection[3]")
    assert res3.output_wheels[7] == 2 and res3.output_names[7] == "deflection"
    assert res3.values.shape == (len(res3.outputs), SPEEDS.size)
    assert res3.station == 0.5
    np.testing.assert_array_equal(res3.elasticity("pitch", "k_s[2]"),
                                  res3.elasticities[1, :, res3.parameter_index("k_s[2]")])
    np.testing.assert_array_equal(res3.field_elasticities("pitch", "c_s"),
                                  res3.elasticities[1][:, [res3.parameter_index(f"c_s[{i}]") for i in (1, 2, 3)]].T)


# -- ranking and summary -----------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_ranking_is_mean_abs_elasticity_over_the_band(results, name):
    _, res = results[name]
    # geometry (wheel positions, lags) is ranked only on request: it is not a tuning knob
    design = [j for j, f in enumerate(res.parameter_fields)
              if f not in S.TERRAIN_PARAMETERS and f not in ("wheel_x", "lags")]
    with_geometry = [j for j, f in enumerate(res.parameter_fields) if f not in S.TERRAIN_PARAMETERS]
    for output in res.outputs:
        o = res.output_index(output)
        for band, lo, hi in res.bands:
            mask = (res.speeds >= lo) & (res.speeds <= hi)
            key = np.mean(np.abs(res.elasticities[o][mask][:, design]), axis=0)
            ranked = res.rank(output, band, top=4)
            assert [r.rank for r in ranked] == [1, 2, 3, 4]
            assert [r.parameter for r in ranked] == [res.parameters[design[k]] for k in np.argsort(-key)[:4]]
            key_g = np.mean(np.abs(res.elasticities[o][mask][:, with_geometry]), axis=0)
            assert [r.parameter for r in res.rank(output, band, top=4, include_geometry=True)] == [
                res.parameters[with_geometry[k]] for k in np.argsort(-key_g)[:4]]
            top = ranked[0]
            np.testing.assert_allclose(top.mean_abs_elasticity, key.max(), rtol=1e-14)
            e = res.elasticity(output, top.parameter)[mask]
            assert (top.mean_elasticity, top.min_elasticity, top.max_elasticity) == pytest.approx(
                (e.mean(), e.min(), e.max()), rel=1e-14)
    # a custom (lo, hi) band, terrain included, and a field filter
    ranked = res.rank(res.outputs[0], (0.0, 100.0), top=len(res.parameters), include_terrain=True,
                      include_geometry=True)
    assert {r.parameter for r in ranked} == set(res.parameters)
    assert {r.field for r in res.rank(res.outputs[0], "high", top=50, fields=("k_s", "c_s"))} == {"k_s", "c_s"}
    assert {r.field for r in res.rank(res.outputs[0], "high", top=50, fields=("wheel_x",))} == {"wheel_x"}


def test_top_parameters_and_default_bands(results):
    _, res = results["paper"]
    assert res.bands == S.DEFAULT_BANDS == (("low", 1.0, 6.0), ("mid", 6.0, 12.0), ("high", 12.0, 18.0))
    # speeds outside 1-18 m/s: up to three groups of the computed speeds, each band holding a speed
    assert S.default_bands([20.0, 25.0]) == (("low", 20.0, 22.5), ("high", 22.5, 25.0))
    assert S.default_bands(np.arange(20.0, 31.0)) == (("low", 20.0, 23.5), ("mid", 23.5, 27.5), ("high", 27.5, 30.0))
    assert S.default_bands([22.0]) == (("all", 21.5, 22.5),)
    assert S.default_bands([1.0, 18.0]) == S.DEFAULT_BANDS
    table = S.top_parameters(res, top=3)
    assert set(table) == {"bounce", "pitch"} and set(table["pitch"]) == {"low", "mid", "high"}
    assert table["pitch"]["high"] == res.rank("pitch", "high", top=3)
    # bands without computed speeds are left out
    table = S.top_parameters(res, top=2, bands={"slow": (0.5, 2.0), "fast": (14.0, 16.0)})
    assert set(table["bounce"]) == {"fast"}


@pytest.mark.parametrize("name", list(CASES))
def test_summary_sentences_follow_the_numbers(results, name):
    _, res = results[name]
    sentences = S.summary_sentences(res)
    assert len(sentences) == 1 + len(res.outputs) * len(res.bands)
    assert all(s.endswith(".") for s in sentences)
    k = 1
    for o, output in enumerate(res.outputs):
        for band, lo, hi in res.bands:
            s = sentences[k]
            k += 1
            top = res.rank(output, band, top=1)[0]
            assert s.startswith(f"In the {lo:g}-{hi:g} m/s ({band}) band, {res.output_descriptions[o]} is most "
                                f"sensitive to {S.parameter_phrase(top.field, top.wheel)} "
                                f"(elasticity {top.mean_elasticity:+.2f}: ")
            if top.min_elasticity > 0:
                assert "raising it increases the output" in s.split(";")[0]
            elif top.max_elasticity < 0:
                assert "raising it decreases the output" in s.split(";")[0]
            if top.field not in ("k_s", "c_s"):
                susp = res.rank(output, band, top=1, fields=("k_s", "c_s"))[0]
                assert (f"of the suspension settings, {S.parameter_phrase(susp.field, susp.wheel)} matters most "
                        f"(elasticity {susp.mean_elasticity:+.2f}") in s
            else:
                assert ";" not in s


def test_summary_of_a_constructed_result(results):
    """A result whose only sensitivity is k_s at wheel 7 in the high band reads as such."""
    _, res = results["paper"]
    e = np.zeros_like(res.elasticities)
    e[1, 2, res.parameter_index("k_s[7]")] = 0.41  # pitch, 15 m/s (high band)
    e[1, 2, res.parameter_index("c_s[2]")] = -0.2
    e[1, 1, res.parameter_index("hull_mass")] = -0.7  # pitch, 9 m/s (mid band)
    s = S.summary_sentences(res._replace(elasticities=e))
    assert s[6] == ("In the 12-18 m/s (high) band, rms hull pitch acceleration is most sensitive to the "
                    "suspension stiffness k_s at wheel 7 (elasticity +0.41: raising it increases the output).")
    assert s[5] == ("In the 6-12 m/s (mid) band, rms hull pitch acceleration is most sensitive to the "
                    "hull mass (elasticity -0.70: raising it decreases the output).")  # no suspension effect
    assert s[1] == "In the 1-6 m/s (low) band, rms hull bounce acceleration at the C.G. does not depend on any " \
                   "ranked parameter."
    s = S.summary_sentences(res._replace(elasticities=e), bands=[("top", 14.0, 20.0), ("crawl", 0.1, 0.5)])
    assert "suspension stiffness k_s at wheel 7" in s[2]
    assert s[-1] == "No speeds were computed in the 0.1-0.5 m/s (crawl) band."


# -- report, CSV and figures -------------------------------------------------------------------

def test_jacobian_rows_and_markdown(results):
    _, res = results["n3"]
    rows = S.jacobian_rows(res)
    assert len(rows) == len(res.outputs) * SPEEDS.size * len(res.parameters)
    assert all(len(r) == len(S.JACOBIAN_HEADER) for r in rows)
    o, s, j = 7, 2, res.parameter_index("c_s[3]")
    row = rows[(o * SPEEDS.size + s) * len(res.parameters) + j]
    assert row == [res.outputs[o], "m", 15.0, "c_s[3]", "N s/m", res.values[o, s], res.parameter_values[j],
                   res.derivatives[o, s, j], "m per N s/m", res.elasticities[o, s, j]]

    md = S.sensitivity_report_markdown(res, top=3)
    for o, output in enumerate(res.outputs):
        assert f"## {output}: {res.output_descriptions[o]}" in md
    # the rank-1 row of the pitch table lists the rank-1 parameter of every band
    section = md.split("## pitch:")[1].split("\n## ")[0]
    first = [line for line in section.splitlines() if line.startswith("| 1 |")][0]
    cells = [c.strip() for c in first.strip("|").split("|")][1:]
    assert cells == [f"{r.parameter} ({r.mean_elasticity:+.3f})" for r in
                     (res.rank("pitch", b, top=1)[0] for b, _, _ in res.bands)]
    for sentence in S.summary_sentences(res):
        assert f"- {sentence}" in md


def test_heatmaps(results):
    _, res = results["paper"]
    fig = plot_elasticity_heatmaps(res, "pitch")
    assert isinstance(fig, Figure)
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"][:2]
    for ax, field in zip(panels, ("k_s", "c_s")):
        mesh = ax.collections[0]
        np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(7, 3),
                                      res.field_elasticities("pitch", field))
    assert isinstance(plot_elasticity_heatmap(res, "bounce", "lags"), Figure)
    with pytest.raises(ValueError, match="per-wheel"):
        plot_elasticity_heatmaps(res, "pitch", ("k_tt",))
    with pytest.raises(ValueError, match="not in this result"):
        plot_elasticity_heatmaps(res, "absorbed_power")
    # a station output names its station, with the unit
    fig = plot_elasticity_heatmaps(results["n3"][1], "station_acceleration")
    assert fig.get_suptitle().endswith("vertical hull acceleration at x = 0.5 m")


# -- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs,pattern", [
    (dict(outputs=("bounce", "comfort")), r"unknown output 'comfort'.*valid names are \['bounce', 'pitch'"),
    (dict(outputs=()), "outputs must name at least one"),
    (dict(outputs=("pitch", "pitch")), "more than once"),
    (dict(speeds=[]), "speeds must contain at least one"),
    (dict(speeds=[5.0, -1.0]), "speeds must be positive"),
    (dict(speeds=[[1.0, 2.0]]), "speeds must be a scalar or a 1-D"),
    (dict(bands=[("low", 6.0, 1.0)]), "bands: band .* 0 <= lo < hi"),
    (dict(bands=[("a", 1.0, 2.0), ("a", 2.0, 3.0)]), "band names must be unique"),
    (dict(bands=[("a", "x", 2.0)]), "bands: band .* numeric"),
    (dict(bands=[]), "bands must contain at least one"),
    (dict(bands=7), "bands must be a mapping"),
    (dict(station="roof"), "station: unknown station name 'roof'"),
    (dict(station=[0.0, 1.0]), "station must be one station"),
    (dict(formulation="approx"), "formulation"),
])
def test_bad_inputs_raise(kwargs, pattern):
    args = dict(vehicle=tr.paper_vehicle(), terrain=TERRAIN, speeds=SPEEDS)
    args.update(kwargs)
    with pytest.raises(ValueError, match=pattern):
        S.sensitivities(**args)


def test_bad_ranking_inputs(results):
    _, res = results["paper"]
    with pytest.raises(ValueError, match="unknown band 'fast'"):
        res.rank("pitch", "fast")
    with pytest.raises(ValueError, match="contains none of the speeds"):
        res.rank("pitch", (16.0, 18.0))
    with pytest.raises(ValueError, match="top must be an integer >= 1"):
        res.rank("pitch", "low", top=0)
    with pytest.raises(ValueError, match="output 'roll' is not in this result"):
        res.rank("roll", "low")
    with pytest.raises(ValueError, match="fields: unknown field"):
        res.rank("pitch", "low", fields=("spring",))
    with pytest.raises(ValueError, match="bands: band"):
        S.summary_sentences(res, bands=[(3.0, 3.0)])


# -- command line and study script -------------------------------------------------------------

def _parser():
    parser = argparse.ArgumentParser(prog="trackride")
    add_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def test_sensitivity_command_writes_files(results, tmp_path, capsys):
    vehicle, res = results["paper"]
    toml = tmp_path / "paper.toml"
    tio.save_vehicle(toml, vehicle, name="paper")
    out = tmp_path / "report"
    args = _parser().parse_args(["sensitivity", "--vehicle", str(toml), "--speeds", "3:15:6", "--outputs",
                                 "bounce,pitch", "--out", str(out)])
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir())
    assert names == ["heatmap_bounce.png", "heatmap_pitch.png", "jacobian.csv", "report.md"]
    for name in names:
        assert str(out / name) in printed
    assert S.summary_sentences(res)[1] in printed
    from helpers import csv_lines, provenance_of

    rows = list(csv.reader(csv_lines(out / "jacobian.csv")))
    assert tuple(rows[0]) == S.JACOBIAN_HEADER
    prov = provenance_of(out / "jacobian.csv")
    assert prov["vehicle"].startswith(f"{toml} (sha256 ") and prov["terrain"] == "Terrain(sigma2=0.01, alpha=1.5)"
    assert len(rows) - 1 == 2 * 3 * len(res.parameters)
    data = np.array([float(r[7]) for r in rows[1:]]).reshape(2, 3, len(res.parameters))
    np.testing.assert_allclose(data, res.derivatives, rtol=1e-12)
    report = (out / "report.md").read_text()
    assert report.startswith("# Ride sensitivity report\n\n> - trackride_jax: ")
    assert f"> - vehicle: {prov['vehicle']}" in report
    n_design = sum(f not in S.TERRAIN_PARAMETERS for f in res.parameter_fields)
    assert f"{len(res.parameters)} parameters ({n_design} design," in report  # one count in Setup and Summary
    assert f"to {len(res.parameters)} parameters ({n_design} design," in S.summary_sentences(res)[0]
    assert heatmap_file_name("deflection[3]") == "heatmap_deflection_3.png"

    bad = _parser().parse_args(["sensitivity", "--outputs", "bounce,roll", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="unknown output 'roll'"):
        bad.func(bad)
    bad = _parser().parse_args(["sensitivity", "--station", "roof", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="--station"):
        bad.func(bad)
    assert not (tmp_path / "x").exists()


def test_study_script(tmp_path, capsys):
    path = Path(__file__).resolve().parents[1] / "studies" / "sensitivity_report.py"
    spec = importlib.util.spec_from_file_location("sensitivity_report", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "study"
    assert module.main(["--out", str(out), "--speeds", "3,9,15", "--outputs", "bounce,pitch"]) == 0
    assert (out / "report.md").exists() and (out / "jacobian.csv").exists()
    assert module.main(["--out", str(out), "--speeds", "0:2:1"]) == 2
    assert "speeds must be positive" in capsys.readouterr().err
