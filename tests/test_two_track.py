"""The 3-D two-track model and the two-track terrain, each against an independent computation.

One small vehicle layout (3 stations a side) and one speed grid throughout, so that the tests
share their compiled programs (values differ, shapes do not).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import vehicle_n3
from scipy import integrate, special

import trackride_jax as tr
from trackride_jax.model._two_track import (
    TwoTrackVehicle,
    from_pitch_plane,
    hull_rate_rows,
    iso2631_vector_sum,
    roll_acceleration_row,
    station_lateral_acceleration_rows,
    station_longitudinal_acceleration_rows,
    station_vertical_acceleration_rows,
    two_track_deflection_rows,
    two_track_paper_vehicle,
    two_track_static_wheel_loads,
    two_track_wheel_load_rows,
)
from trackride_jax.model._two_track_terrain import (
    AmmonBormannCoherence,
    IsotropicCoherence,
    TwoTrackTerrain,
    single_track_psd,
)
from trackride_jax.outputs._registry import OUTPUTS
from trackride_jax.outputs._two_track import (
    WD,
    split_systems,
    two_track_output_variance,
)
from trackride_jax.verify._two_track import (
    two_track_frequency_variance,
    two_track_monte_carlo_rms,
)

SPEEDS = jnp.array([6.0, 14.0])
GAUGE = 2.5
DRIVER = [[-1.0, -0.5, 0.8]]  # (x, y, z) [m]: ahead of the C.G., left of the centre line, above it


def symmetric_vehicle(**changes):
    values = dict(hull_mass=16000.0, hull_pitch_inertia=60000.0, hull_roll_inertia=20000.0, gauge=GAUGE,
                  wheel_x=[-1.5, 0.0, 1.5], wheel_mass=400.0, k_s=[150000.0, 140000.0, 160000.0], c_s=20000.0,
                  k_w=900000.0, k_tt=60000.0)
    values.update(changes)
    return TwoTrackVehicle(**values)


def output_rows(v):
    """Hull rates (bounce, pitch, roll), driver's vertical, lateral, fore-aft; deflection and load per unit."""
    return jnp.concatenate([hull_rate_rows(v), station_vertical_acceleration_rows(v, DRIVER),
                            station_lateral_acceleration_rows(v, DRIVER),
                            station_longitudinal_acceleration_rows(v, DRIVER), two_track_deflection_rows(v),
                            two_track_wheel_load_rows(v)])


@pytest.fixture(scope="module")
def isotropic():
    return TwoTrackTerrain(tr.ISO8608Terrain("D"), "isotropic", gauge=GAUGE)


@pytest.fixture(scope="module")
def isotropic_general_and_split(isotropic):
    v = symmetric_vehicle()
    rows = output_rows(v)
    general = np.asarray(two_track_output_variance(v, isotropic, SPEEDS, rows, split=False))
    split = np.asarray(two_track_output_variance(v, isotropic, SPEEDS, rows, split=True))
    return v, rows, general, split


# -- layout and conventions ----------------------------------------------------------------------

def test_layout_labels_lags_and_sides():
    v = symmetric_vehicle()
    assert v.wheel_labels == ("L1", "R1", "L2", "R2", "L3", "R3")
    assert [c.track for c in v.contacts] == [0, 1, 0, 1, 0, 1]
    assert [c.coordinate for c in v.contacts] == [3, 4, 5, 6, 7, 8]
    assert v.hull_coordinates == (0, 1, 2)
    np.testing.assert_array_equal(v.lag_distances, [0.0, 0.0, 1.5, 1.5, 3.0, 3.0])
    np.testing.assert_array_equal(v.contact_positions()[:2], [[-1.5, -1.25], [-1.5, 1.25]])
    # hull point (x, y) moves by y_h + x theta + y phi: phi > 0 lifts the right side
    q = jnp.zeros(v.n_coordinates).at[2].set(0.01)
    np.testing.assert_allclose(v.station_vertical_rows([0.0, 0.0], [-1.0, 1.0]) @ q, [-0.01, 0.01])
    # under that roll the right units compress (+), the left ones extend (-)
    np.testing.assert_allclose(v.suspension_deflection_matrix() @ q, 0.01 * 1.25 * np.array([-1, 1] * 3))


def test_per_side_values_and_validation():
    v = symmetric_vehicle(k_s=[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_array_equal(v.k_s, [1.0, 4.0, 2.0, 5.0, 3.0, 6.0])
    np.testing.assert_array_equal(v.side_values("k_s"), [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    assert not v.is_symmetric() and symmetric_vehicle().is_symmetric()
    assert v.replace(c_s=1.0).k_s.shape == (6,)
    for name, bad in (("gauge", -1.0), ("hull_roll_inertia", 0.0), ("k_s", [1.0, 2.0]), ("k_tt", [1.0, 2.0, 3.0])):
        with pytest.raises(ValueError, match=name):
            symmetric_vehicle(**{name: bad})


def test_static_loads_carry_the_weight():
    v = two_track_paper_vehicle()
    loads = np.asarray(two_track_static_wheel_loads(v))
    weight = (float(v.hull_mass) + float(np.sum(v.wheel_mass))) * 9.80665
    np.testing.assert_allclose(loads.sum(), weight, rtol=1e-12)
    np.testing.assert_allclose(loads[0::2], np.asarray(tr.static_wheel_loads(tr.paper_vehicle())), rtol=1e-12)
    np.testing.assert_allclose(loads[0::2], loads[1::2], rtol=1e-14)


def test_station_rows_by_finite_motion():
    """Rows against the kinematics of a small rigid rotation (independent: a rotation matrix)."""
    v = symmetric_vehicle()
    x, y, z = DRIVER[0]
    theta, phi, g = 1e-7, 2e-7, 9.80665
    q = jnp.zeros(v.n_coordinates).at[1].set(theta).at[2].set(phi)
    state = jnp.zeros(v.augmented_size).at[0:v.n_states:2].set(q)
    def rot(theta, phi):  # about the rearward x axis by phi (right-handed), then about y by -theta (rear up)
        rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
        ry = np.array([[np.cos(theta), 0, -np.sin(theta)], [0, 1, 0], [np.sin(theta), 0, np.cos(theta)]])
        return ry @ rx

    r = np.array([x, y, z])
    moved = rot(theta, phi) @ r
    np.testing.assert_allclose(float(v.station_vertical_rows(x, y)[0] @ q), moved[2] - z, rtol=1e-6)
    # hull-fixed accelerometer: (d moved / d angle) angle'' plus gravity's share on its tilted axes
    theta_dd, phi_dd = (float(hull_rate_rows(v)[k] @ state) for k in (1, 2))
    eps = 1e-6
    d_phi = (rot(theta, phi + eps) @ r - rot(theta, phi - eps) @ r) / (2 * eps)
    d_theta = (rot(theta + eps, phi) @ r - rot(theta - eps, phi) @ r) / (2 * eps)
    f_body = rot(theta, phi).T @ np.array([0.0, 0.0, g])
    lat = float(station_lateral_acceleration_rows(v, DRIVER)[0] @ state)
    lon = float(station_longitudinal_acceleration_rows(v, DRIVER)[0] @ state)
    np.testing.assert_allclose(lat, d_phi[1] * phi_dd + f_body[1], rtol=1e-5)
    np.testing.assert_allclose(lon, d_theta[0] * theta_dd + f_body[0], rtol=1e-5)
    np.testing.assert_allclose(roll_acceleration_row(v), hull_rate_rows(v)[2:3])


# -- the terrain ---------------------------------------------------------------------------------

def test_isotropic_coherence_against_quadrature_of_the_surface():
    """rho = 2 (u/2)^nu K_nu(u) / Gamma(nu) against the isotropic 2-D spectrum integrated along the
    lateral wave-number (S_LR / S_LL, scipy quad; Dodds & Robson 1973)."""
    for w in (2.0, 2.5, 3.0):
        coh = IsotropicCoherence(w)
        for omega in (0.05, 0.3, 1.0):
            s2 = lambda kappa: (omega**2 + kappa**2) ** (-(w + 1) / 2)  # noqa: E731
            s_ll = 2 * integrate.quad(s2, 0, np.inf)[0]
            s_lr = 2 * integrate.quad(s2, 0, np.inf, weight="cos", wvar=GAUGE)[0]
            np.testing.assert_allclose(coh(np.array([omega]), GAUGE), s_lr / s_ll, rtol=1e-6, atol=1e-9)
    u = np.array([0.3, 1.0, 3.0])
    np.testing.assert_allclose(IsotropicCoherence(2.0)(u / GAUGE, GAUGE), u * special.k1(u), rtol=1e-13)


def test_fits_follow_mean_and_difference_spectra_within_a_percent(isotropic):
    n1, n2 = isotropic.fit_band
    n = np.geomspace(n1, n2, 3001)
    g = single_track_psd(isotropic.terrain, n)
    rho = special.k1(2 * np.pi * n * GAUGE) * 2 * np.pi * n * GAUGE  # w = 2, independent of the model's code
    g_m = single_track_psd(isotropic.mean_terrain(), n)
    g_d = single_track_psd(isotropic.difference_terrain(), n)
    assert max(isotropic.fit_errors) <= 0.01
    np.testing.assert_allclose(g_m, g * (1 + rho) / 2, rtol=0.01)
    np.testing.assert_allclose(g_d, g * (1 - rho) / 2, rtol=0.01)
    ab = TwoTrackTerrain(tr.ISO8608Terrain("D"), AmmonBormannCoherence(3.0, 1.3, 2.0), gauge=GAUGE)
    assert max(ab.fit_errors) <= 0.01


def test_scale_of_the_single_track_scales_the_profiles(isotropic):
    double = TwoTrackTerrain(tr.ISO8608Terrain(2 * float(tr.ISO8608Terrain("D").gd_n0)), "isotropic", gauge=GAUGE)
    c1, c2 = isotropic.difference_terrain().c, double.difference_terrain().c
    np.testing.assert_allclose(c2, 2 * c1, rtol=1e-13)


# -- the covariance ------------------------------------------------------------------------------

def test_identical_tracks_reproduce_the_pitch_plane_model():
    """Coherence 1: bounce, pitch and every per-wheel quantity of both sides equal the 2+N model's, no roll."""
    side = vehicle_n3()
    v = from_pitch_plane(side, GAUGE, 20000.0)
    terrain = tr.paper_terrain()
    rows2 = jnp.concatenate([OUTPUTS["bounce"].rows(side, None), OUTPUTS["pitch"].rows(side, None),
                             OUTPUTS["deflection"].rows(side, None), OUTPUTS["wheel_load"].rows(side, None)])
    ref = np.asarray(tr.rms_outputs(side, terrain, SPEEDS, rows2))
    rows = output_rows(v)
    for split in (False, True):
        rms = np.sqrt(np.asarray(two_track_output_variance(v, TwoTrackTerrain(terrain, "identical"), SPEEDS, rows,
                                                           split=split)))
        defl, load = rms[:, 6:12], rms[:, 12:18]
        for side_slice in (slice(0, None, 2), slice(1, None, 2)):
            got = np.concatenate([rms[:, :2], defl[:, side_slice], load[:, side_slice]], axis=1)
            np.testing.assert_allclose(got, ref, rtol=1e-12)
        assert np.all(rms[:, 2] <= 1e-12 * rms[:, 1])  # roll acceleration
        assert np.all(rms[:, 4] <= 1e-12 * rms[:, 1])  # lateral at the driver (roll only)


def test_symmetric_split_matches_general_solve(isotropic_general_and_split):
    _, _, general, split = isotropic_general_and_split
    np.testing.assert_allclose(split, general, rtol=1e-10)
    assert np.all(general[:, 2] > 0)  # the difference profile rolls the hull


def test_split_halves_are_the_pitch_plane_model_and_a_roll_problem():
    v = from_pitch_plane(vehicle_n3(), GAUGE, 20000.0)
    (fs, ds), (fa, da), lags = split_systems(v)
    ss = tr.linear_system(vehicle_n3())
    np.testing.assert_allclose(fs, ss.F_X, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(ds, ss.D_X, rtol=1e-13)
    np.testing.assert_array_equal(lags, ss.lags)
    assert fa.shape == (2 * (1 + 3),) * 2 and da.shape == (8, 3)


def test_isotropic_against_frequency_integral_with_true_coherence(isotropic, isotropic_general_and_split):
    v, rows, general, _ = isotropic_general_and_split
    for i, speed in enumerate(np.asarray(SPEEDS)):
        ref = two_track_frequency_variance(v, isotropic, float(speed), rows)
        np.testing.assert_allclose(np.sqrt(general[i]), np.sqrt(ref), rtol=0.01)


def test_isotropic_wheel_loads_at_walking_pace_against_frequency_integral_with_true_coherence(isotropic):
    """At 1 m/s a wheel's load reads the terrain up to tens of cycles/m, far above the single track's
    3 cycles/m: the fits keep G_m + G_d = G there (their default band reaches 100 cycles/m), so the
    wheel loads, deflections and hull rates agree with the integral of the true coherence (1 %)."""
    v = symmetric_vehicle()
    rows = jnp.concatenate([hull_rate_rows(v), two_track_deflection_rows(v), two_track_wheel_load_rows(v)])
    var = np.asarray(two_track_output_variance(v, isotropic, jnp.array([1.0]), rows))[0]
    ref = two_track_frequency_variance(v, isotropic, 1.0, rows)
    np.testing.assert_allclose(np.sqrt(var), np.sqrt(ref), rtol=0.01)


def test_independent_tracks_asymmetric_vehicle_against_frequency_integral():
    """An asymmetric vehicle through the general solve (auto), independent tracks: no fit, so the
    integral agrees to its quadrature accuracy."""
    v = symmetric_vehicle(k_s=[[150000.0] * 3, [130000.0, 150000.0, 170000.0]], c_s=[[20000.0] * 3, [18000.0] * 3])
    terrain = TwoTrackTerrain(tr.paper_terrain(), "independent")
    rows = output_rows(v)
    var = np.asarray(two_track_output_variance(v, terrain, SPEEDS, rows))
    for i, speed in enumerate(np.asarray(SPEEDS)):
        ref = two_track_frequency_variance(v, terrain, float(speed), rows)
        np.testing.assert_allclose(var[i], ref, rtol=1e-5)


def test_monte_carlo_with_correlated_profiles(isotropic, isotropic_general_and_split):
    v, rows, general, _ = isotropic_general_and_split
    pick = [0, 2, 3, 4, 6]  # bounce, roll, driver vertical, driver lateral, deflection L1
    mean, se = two_track_monte_carlo_rms(v, isotropic, float(SPEEDS[0]), rows[np.array(pick)], runs=8,
                                         duration=100.0, dt=2e-3, seed=3)
    exact = np.sqrt(general[0, pick])
    assert np.all(np.abs(mean - exact) <= 3.5 * se + 0.005 * exact), (mean, exact, se)


def test_gradient_against_finite_differences(isotropic):
    """d/d(roll inertia, damping) of the roll and lateral rms through the split (modal halves)."""
    def f(params):
        v = symmetric_vehicle(hull_roll_inertia=params[0], c_s=params[1])
        rows = output_rows(v)[jnp.array([2, 4])]
        return jnp.sum(jnp.sqrt(two_track_output_variance(v, isotropic, SPEEDS, rows, split=True, solver="modal")))

    p = jnp.array([20000.0, 20000.0])
    grad = np.asarray(jax.grad(f)(p))
    for k in range(2):
        h = 1e-4 * float(p[k])
        fd = (float(f(p.at[k].add(h))) - float(f(p.at[k].add(-h)))) / (2 * h)
        np.testing.assert_allclose(grad[k], fd, rtol=1e-6)


def test_undamped_vehicle_is_refused_eagerly_and_nan_under_jit():
    v = from_pitch_plane(vehicle_n3(), GAUGE, 20000.0).replace(c_s=0.0)
    terrain = TwoTrackTerrain(tr.paper_terrain(), "identical")
    rows = output_rows(v)
    with pytest.raises(tr.NotStationaryError):
        two_track_output_variance(v, terrain, SPEEDS, rows, split=True)
    traced = jax.jit(lambda veh: two_track_output_variance(veh, terrain, SPEEDS, output_rows(veh), split=True,
                                                           solver="modal"))(v)
    assert np.all(np.isnan(np.asarray(traced)))
    # the public entry point: throw=False gives NaN and the status per speed instead of raising
    solution = tr.rms_outputs(v, terrain, SPEEDS, rows, throw=False)
    assert np.all(np.isnan(np.asarray(solution.value)))
    assert np.all(np.asarray(solution.status) == int(tr.Status.NOT_STATIONARY))
    with pytest.raises(tr.NotStationaryError):
        tr.rms_outputs(v, terrain, SPEEDS, rows)
    good = v.replace(c_s=20000.0)
    solution = tr.rms_outputs(good, terrain, SPEEDS, rows, throw=False)
    assert np.all(np.asarray(solution.status) == int(tr.Status.OK))
    np.testing.assert_allclose(np.asarray(solution.value) ** 2,
                               np.asarray(two_track_output_variance(good, terrain, SPEEDS, rows)), rtol=1e-12)
    # the registry functions too (they raised whatever throw said)
    metric = tr.ride_metric(v, terrain, SPEEDS, "bounce", throw=False)
    assert np.all(np.isnan(np.asarray(metric.value)))
    assert np.all(np.asarray(metric.status) == int(tr.Status.NOT_STATIONARY))
    with pytest.raises(tr.NotStationaryError):
        tr.ride_metric(v, terrain, SPEEDS, "bounce")


def test_short_wave_terrain_components_in_the_modal_form_against_block_elimination():
    """Isotropic tracks fitted to 30 cycles/m: steep components of decay rates up to 600 rad/m, so
    e^{-alpha (lag step)} underflows while e^{(lambda + beta) delta} overflows (0 x inf: the modal
    form's step factors take the direct form there). The modal closed form, the default and
    Bartels-Stewart (block elimination, no step factors) give the same variances, values and
    gradients."""
    v = from_pitch_plane(vehicle_n3(), GAUGE, 20000.0)
    terrain = TwoTrackTerrain(tr.ISO8608Terrain("D"), "isotropic", gauge=GAUGE, band=(0.01, 30.0))
    alpha = float(np.max(np.asarray(terrain.mean_terrain().exponential_components()[1])))
    assert alpha * float(np.max(np.asarray(v.lag_distances))) > 745.0  # e^{-alpha lag} underflows
    rows = output_rows(v)
    reference = np.asarray(two_track_output_variance(v, terrain, SPEEDS, rows, solver="bartels-stewart"))
    for solver in ("modal", "auto"):
        got = two_track_output_variance(v, terrain, SPEEDS, rows, solver=solver, throw=False)
        assert np.all(np.asarray(got.status) == int(tr.Status.OK))
        np.testing.assert_allclose(np.asarray(got.value), reference, rtol=1e-10)

    def bounce(k):
        return two_track_output_variance(v.replace(k_s=k * v.k_s), terrain, SPEEDS, rows[:1], solver="modal")[1, 0]

    h = 1e-6
    fd = (float(bounce(1.0 + h)) - float(bounce(1.0 - h))) / (2 * h)
    assert float(jax.grad(bounce)(1.0)) == pytest.approx(fd, rel=1e-6)


def test_split_refuses_an_asymmetric_vehicle():
    v = symmetric_vehicle(k_s=[[1.5e5] * 3, [1.4e5] * 3])
    with pytest.raises(ValueError, match="split"):
        two_track_output_variance(v, TwoTrackTerrain(tr.paper_terrain(), "independent"), SPEEDS, output_rows(v),
                                  split=True)


def test_wd_weighting_follows_the_standard_and_weights_the_lateral_output(isotropic, isotropic_general_and_split):
    # ISO 2631-1 (1997) Table 3, Wd at 0.5, 1, 2, 4 Hz
    np.testing.assert_allclose(np.abs(WD.response(2 * np.pi * np.array([0.5, 1.0, 2.0, 4.0]))),
                               [0.853, 1.011, 0.890, 0.512], rtol=2e-3)
    v, rows, _, _ = isotropic_general_and_split
    lateral = rows[4:5]
    var = np.asarray(two_track_output_variance(v, isotropic, SPEEDS, lateral, filter="wd"))
    ref = two_track_frequency_variance(v, isotropic, float(SPEEDS[1]), lateral, weighting=WD)
    np.testing.assert_allclose(np.sqrt(var[1]), np.sqrt(ref), rtol=0.01)
    health = iso2631_vector_sum(1.0, 2.0, 3.0)
    np.testing.assert_allclose([health, iso2631_vector_sum(1.0, 2.0, 3.0, "comfort")],
                               [np.sqrt(1.96 + 4 * 1.96 + 9), np.sqrt(14.0)])


def test_critically_damped_mode_through_auto():
    """A 3-D design with a mode at critical damping (no eigenbasis: the modal form is refused) against
    the frequency-domain integral, through the default solver."""
    from trackride_jax.model._protocol import state_space_of

    def n_complex(c):
        fx = np.asarray(state_space_of(symmetric_vehicle(c_s=c)).F_X)
        return int(np.sum(np.abs(np.linalg.eigvals(fx).imag) > 0))

    lo, hi = 1000.0, 200000.0
    n_lo = n_complex(lo)
    assert n_complex(hi) != n_lo
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if n_complex(mid) == n_lo else (lo, mid)
        if hi - lo <= 4e-16 * hi:
            break
    v = symmetric_vehicle(c_s=hi)
    from trackride_jax.solvers._auto import mode_diagnostics
    assert not bool(mode_diagnostics(state_space_of(v).F_X)[4])  # the modal form is refused: the fallback runs
    terrain = TwoTrackTerrain(tr.paper_terrain(), "independent")
    rows = output_rows(v)
    var = np.asarray(two_track_output_variance(v, terrain, SPEEDS, rows, split=False))
    ref = two_track_frequency_variance(v, terrain, float(SPEEDS[0]), rows)
    np.testing.assert_allclose(var[0], ref, rtol=1e-5)
