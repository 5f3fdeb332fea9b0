"""Figures read as they should: the labels a reader needs (wheel numbers, station positions with
their unit, what a PSD is of, the design's name, SI units unless asked otherwise), titles and
legends that leave the plot its room, and a trade-off line through the designs that meet their
limit only. Built from small synthetic results (no solve) and measured on the drawn figure."""

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import trackride_jax as tr
from trackride_jax import io as tio
from trackride_jax.analysis._mobility import MobilityCurve
from trackride_jax.outputs._registry import get_output
from trackride_jax.plotting import (
    plot_metric_vs_speed,
    plot_mobility_curves,
    plot_pareto_curve,
    plot_psd,
    plot_rms_before_after,
)

# the terrain words the metrics command put under each title for a terrain file (its repr)
LONG_TERRAIN = ("terrain courses/belgian_block.toml: ExponentialTerrain(sigma2=[0.004, 0.0004, 2.5e-05] m^2, "
                "alpha=[0.15, 2.0, 9.0] rad/m, components=3, a long description of the terrain model)")


def _drawn(fig):
    """The figure drawn by Agg; returns its renderer and the bounding box a tight save keeps [in]."""
    FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    return renderer, fig.get_tightbbox(renderer)


def test_station_labels_carry_their_unit():
    from trackride_jax.plotting._figures import station_label

    assert station_label(-1.5) == "x = -1.5 m" and station_label("-1.5") == "x = -1.5 m"
    assert station_label("cg") == "the C.G." and station_label("leading_wheel") == "the leading wheel"
    assert station_label([0.0, "trailing_wheel"]) == "x = 0 m, the trailing wheel"


def test_long_titles_are_wrapped_inside_the_figure():
    """A title as long as the metrics command's (a terrain file's description under it) widened the
    saved PNG to about 1600 px and shrank the plot in it."""
    title = ("Absorbed power; absorbed power at the station reaches 6 W at 9.123 m/s (32.84 km/h)\n"
             f"vehicle.toml; at x = -1.5 m; {LONG_TERRAIN}")
    for fig in (plot_metric_vs_speed([2.0, 4.0, 8.0], [1.0, 2.0, 3.0], "absorbed power [W]", title=title),
                plot_psd(np.linspace(0.0, 60.0, 50), np.ones(50), "one-sided PSD [W/Hz]", title=title)):
        renderer, tight = _drawn(fig)
        text = fig.axes[0].title
        assert text.get_window_extent(renderer).width <= fig.bbox.width
        assert tight.width <= fig.get_figwidth() + 1e-9  # the saved PNG keeps the figure's width
        # every word is still there, only line breaks were added
        assert text.get_text().split() == title.split()


def _metrics(scale, n_t=2):
    s = np.array([2.0, 6.0, 10.0])
    values = scale * np.outer(np.arange(1, n_t + 1), s / 10)
    return SimpleNamespace(speeds=s, comfort=values, bounce=values, pitch=values / 3)


def test_tuning_rms_panels_keep_their_size_whatever_the_terrain_labels():
    """The command gave each terrain's full description as its legend label: the legend in the first
    panel was wider than the figure, and the tight layout squeezed the three panels to slivers."""
    fig = plot_rms_before_after(_metrics(1.0), _metrics(0.5), "hull", [LONG_TERRAIN, "rough course"])
    renderer, tight = _drawn(fig)
    assert len(fig.axes) == 3
    for ax in fig.axes:
        box = ax.get_window_extent(renderer)
        assert box.width / fig.dpi > 0.25 * tight.width and box.height / fig.dpi > 0.5 * tight.height
    legend = fig.legends[0]
    assert legend.get_window_extent(renderer).width / fig.dpi < tight.width <= fig.get_figwidth() + 1e-9
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts[1:] == ["rough course", "baseline", "tuned"] and texts[0].split() == LONG_TERRAIN.split()
    # the default labels count from 1
    fig = plot_rms_before_after(_metrics(1.0), _metrics(0.5))
    assert [t.get_text() for t in fig.legends[0].get_texts()][:2] == ["terrain 1", "terrain 2"]


def test_tune_command_labels_terrains_by_their_short_names(tmp_path):
    from trackride_jax.cli._tune import terrain_labels

    named, plain = tmp_path / "a.toml", tmp_path / "belgian_block.toml"
    tio.save_terrain(named, tr.Terrain(0.01, 1.5), name="gravel road")
    tio.save_terrain(plain, tr.Terrain(0.02, 0.5))
    args = SimpleNamespace(terrain=[str(named), str(plain)])
    assert terrain_labels(args, None) == ["gravel road", "belgian_block"]
    problem = SimpleNamespace(terrains=[tr.Terrain(0.01, 1.5), tr.Terrain(0.004, 0.8)])
    labels = terrain_labels(SimpleNamespace(terrain=None), problem)
    assert labels == ["$\\sigma^2$ = 0.01 m$^2$, $\\alpha$ = 1.5 rad/m", "$\\sigma^2$ = 0.004 m$^2$, $\\alpha$ = 0.8 rad/m"]


def test_pareto_line_joins_the_feasible_optima_only():
    curve = SimpleNamespace(kind="travel", limits=np.array([0.10, 0.15, 0.20, 0.25, 0.30]),
                            comfort_cost=np.array([0.2, 0.5, 0.8, 0.7, 0.65]),
                            feasible=np.array([False, False, True, True, True]))
    ax = plot_pareto_curve(curve).axes[0]
    joined = [line for line in ax.get_lines() if line.get_linestyle() not in ("None", "none", "")]
    assert len(joined) == 1
    np.testing.assert_array_equal(joined[0].get_xdata(), [0.20, 0.25, 0.30])
    np.testing.assert_array_equal(joined[0].get_ydata(), [0.8, 0.7, 0.65])
    apart = [line for line in ax.get_lines() if line not in joined]
    assert len(apart) == 1 and apart[0].get_marker() == "x" and apart[0].get_color() == "tab:red"
    np.testing.assert_array_equal(apart[0].get_xdata(), [0.10, 0.15])
    assert ax.get_xlabel().endswith("[m]")


def test_ride_response_plot_legends_name_wheels_and_stations():
    speeds = np.array([4.0, 12.0])
    names = ("deflection", "station_acceleration", "bounce")
    k = {"deflection": 3, "station_acceleration": 2, "bounce": 1}
    specs = {n: get_output(n) for n in names}
    res = tr.RideResponse(speeds, {n: np.ones((2, k[n])) * np.arange(1, k[n] + 1) for n in names},
                          {n: specs[n].unit for n in names}, {n: specs[n].description for n in names},
                          {n: specs[n].columns(3, k[n]) for n in names}, [-1.5, "cg"], ())
    axes = res.plot().axes
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["wheel 1", "wheel 2", "wheel 3"]
    assert [t.get_text() for t in axes[1].get_legend().get_texts()] == ["x = -1.5 m", "the C.G."]
    assert axes[2].get_legend() is None
    assert axes[0].get_ylabel().endswith("[m]") and axes[1].get_ylabel().endswith("[m/s^2]")
    assert axes[-1].get_xlabel() == "vehicle speed V [m/s]"


def _curve(speed, reached, station=-1.5):
    r = np.array([0.0025, 0.01, 0.05])  # m
    return MobilityCurve(roughness=r, speed=speed, reached=reached, at_lowest_speed=np.zeros(3, bool), threshold=6.0,
                         unit="W", output="absorbed_power", station=station, speed_range=(0.5, 30.0), band=None,
                         shape_roughness=0.01, speeds=np.array([0.5, 30.0]), unit_quantity=np.array([1.0, 2.0]))


def test_mobility_plot_is_in_si_units_unless_asked():
    curve = _curve(np.array([20.0, 8.0, np.nan]), np.array([True, True, False]))
    ax = plot_mobility_curves([curve], ["M113"]).axes[0]
    assert ax.get_xlabel() == "rms roughness [mm]" and ax.get_ylabel() == "ride-limiting speed [m/s]"
    design, cap = ax.get_lines()[:2]
    np.testing.assert_allclose(design.get_xdata(), [2.5, 10.0, 50.0], rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(design.get_ydata(), float)[:2], [20.0, 8.0])
    assert np.asarray(cap.get_ydata(), float)[2] == 30.0
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["M113", "limit not reached below 30 m/s"]
    assert ax.get_title() == "6 W absorbed power at x = -1.5 m"
    ax = curve.plot(label="M113", units="classic").axes[0]
    assert ax.get_xlabel() == "rms roughness [in]" and ax.get_ylabel() == "ride-limiting speed [km/h]"
    design, cap = ax.get_lines()[:2]
    np.testing.assert_allclose(design.get_xdata(), np.array([0.0025, 0.01, 0.05]) / 0.0254, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(design.get_ydata(), float)[:2], [72.0, 28.8], rtol=1e-15)
    assert ax.get_legend().get_texts()[1].get_text() == "limit not reached below 108 km/h"
    with pytest.raises(ValueError, match="units must be one of .*'imperial'"):
        plot_mobility_curves([curve], units="imperial")
