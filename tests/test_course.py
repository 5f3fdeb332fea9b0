"""Ride over a measured course: the simulation against scipy's lsim on the same model and input,
a long Gaussian profile against the exact stationary covariance (within the record's statistical
error), VDV against the Gaussian formula, a sine profile against the frequency response, the
measures against numpy on the histories, the course type's checks, and the command line."""

import math

import numpy as np
import pytest
from helpers import vehicle_n2
from scipy.signal import lfilter, lsim, tf2ss

import trackride_jax as tr
from trackride_jax.analysis._course import DISCARD_DECAYS
from trackride_jax.cli import main
from trackride_jax.model._filters import WK

DS = 0.05  # m


def on_grid(vehicle, ds=DS):
    """The vehicle with its lags rounded to the sample spacing: every contact reads a sample of the
    profile itself (no interpolation), so the input is exactly the profile's samples."""
    return vehicle.replace(lags=np.round(np.asarray(vehicle.lag_distances) / ds) * ds)


def ou_profile(c, a, n, ds=DS, seed=0):
    """Exact samples of a stationary first-order (Ornstein-Uhlenbeck) profile: R(u) = c exp(-a |u|)."""
    rng = np.random.default_rng(seed)
    rho = math.exp(-a * ds)
    e = rng.standard_normal(n)
    x0 = math.sqrt(c) * rng.standard_normal()
    h = lfilter([math.sqrt(c * (1 - rho**2))], [1.0, -rho], e, zi=[rho * x0])[0]
    return np.arange(n) * ds, h


# -- 1. the simulation is the exact first-order-hold solution of the model -------------------------

def wf_polynomials():
    """ISO 2631-1:1997 Annex A's Wf as (numerator, denominator) in s, written out here: H_h H_l H_t H_s
    with f1 = 0.08, f2 = 0.63 Hz, Q1 = Q2 = 1/sqrt(2); f3 = infinity, f4 = 0.25 Hz, Q4 = 0.86;
    f5 = 0.0625 Hz, Q5 = 0.80, f6 = 0.1 Hz, Q6 = 0.80."""
    w1, w2, w4, w5, w6 = (2 * math.pi * f for f in (0.08, 0.63, 0.25, 0.0625, 0.1))
    q = 1 / math.sqrt(2)
    num = np.polymul([1.0, 0.0, 0.0], np.polymul([w2**2 * w4**2], [1.0, w5 / 0.80, w5**2]))
    den = np.polymul(np.polymul([1.0, w1 / q, w1**2], [1.0, w2 / q, w2**2]),
                     np.polymul([1.0, w4 / 0.86, w4**2], [1.0, w6 / 0.80, w6**2]))
    return num, den


def _lsim_reference(vehicle, course, speed, rows_list, filt=(WK.A, WK.B, WK.C), tracks=None):
    """Outputs of the model by scipy.signal.lsim (interp=True: first-order hold), built here from
    F_X, D_X and the registry rows, with the filter (A, B, C; default the Wk filter) appended by
    hand to the first block's rows; input i reads the course's column ``tracks[i]`` (default 0)."""
    system = vehicle.linear_system()
    fx, dx = np.asarray(system.F_X), np.asarray(system.D_X)
    nx, n_in = dx.shape
    lags = np.asarray(system.lags)
    s = np.asarray(course.distance)
    h = np.asarray(course.elevation).reshape(s.size, -1)
    tracks = np.zeros(lags.size, int) if tracks is None else tracks
    first = int(math.ceil(lags.max() / DS - 1e-9))
    lead = s[first:]
    u = np.stack([np.interp(lead - lag, s, h[:, k]) for lag, k in zip(lags, tracks)], axis=1)
    t = np.arange(lead.size) * DS / speed
    wk_rows = np.asarray(rows_list[0])  # filtered: one copy of the filter per row
    fa, fb, fc = (np.asarray(m, dtype=float) for m in filt)
    fb, fc = fb.reshape(-1), fc.reshape(-1)
    k, nw = wk_rows.shape[0], fa.shape[0]
    a = np.zeros((nx + k * nw, nx + k * nw))
    b = np.zeros((nx + k * nw, n_in))
    a[:nx, :nx], b[:nx] = fx, dx
    c_out = [np.zeros((k, nx + k * nw))]
    d_out = [np.zeros((k, n_in))]
    for r in range(k):
        sl = slice(nx + r * nw, nx + (r + 1) * nw)
        a[sl, sl] = fa
        a[sl, :nx] = np.outer(fb, wk_rows[r, :nx])
        b[sl] = np.outer(fb, wk_rows[r, nx:])
        c_out[0][r, sl] = fc
    for rows in rows_list[1:]:
        rows = np.asarray(rows)
        c_out.append(np.c_[rows[:, :nx], np.zeros((rows.shape[0], k * nw))])
        d_out.append(rows[:, nx:])
    c_all, d_all = np.vstack(c_out), np.vstack(d_out)
    x0 = -np.linalg.solve(a, b @ u[0])
    _, y, _ = lsim((a, b, c_all, d_all), u, t, X0=x0, interp=True)
    return y.reshape(t.size, -1)


@pytest.mark.parametrize("speed, chunk", [(3.0, None), (11.0, 128)])
def test_simulation_matches_scipy_lsim(speed, chunk, monkeypatch):
    """One scan, and (chunk = 128) the course scanned in chunks of 112 samples, the last one padded:
    the same signals as lsim of the whole record, the same measures as one scan."""
    from trackride_jax.analysis import _course

    vehicle = vehicle_n2()  # lags 2.6 m: not a multiple of the spacing (interpolated input)
    s, h = ou_profile(0.003, 0.8, 600, seed=3)
    course = tr.make_course(s, h)
    outputs = ("wk_vertical", "deflection", "wheel_load", "station_acceleration")
    if chunk is not None:
        whole = tr.simulate_course(vehicle, course, [speed, 7.0], outputs=outputs, station=[0.0, 1.1], discard=1.0)
        monkeypatch.setattr(_course, "CHUNK", chunk)
        assert _course._chunk_size(548, chunk) == 112  # 548 samples with every contact on: 5 chunks
    sim = tr.simulate_course(vehicle, course, [speed, 7.0], outputs=outputs, station=[0.0, 1.1], history=True,
                             discard=None if chunk is None else 1.0)
    if chunk is not None:
        assert sim.history.signals["deflection"].shape[1] == 548
        for field in ("rms", "peak", "mtvv", "vdv", "msdv"):
            for name, value in getattr(whole, field).items():
                np.testing.assert_allclose(getattr(sim, field)[name], value, rtol=1e-12, err_msg=f"{field} {name}")
        np.testing.assert_array_equal(sim.liftoff_fraction, whole.liftoff_fraction)
    x = np.array([0.0, 1.1])
    rows = [tr.station_acceleration_rows(vehicle, x), tr.suspension_deflection_rows(vehicle),
            tr.dynamic_wheel_load_rows(vehicle), tr.station_acceleration_rows(vehicle, x)]
    ref = _lsim_reference(vehicle, course, speed, rows)
    got = np.concatenate([sim.history.signals[o][0] for o in outputs], axis=1)
    assert got.shape == ref.shape
    scale = np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(got - ref) / scale) < 1e-9


def test_chunks_are_the_fewest_and_nearly_full():
    from trackride_jax.analysis._course import _chunk_size

    for n in (16, 1000, 32768, 32769, 40000, 65536, 65537, 400_001):
        size = _chunk_size(n, 32768)
        k = -(-n // size)
        assert size <= 32768 and k == -(-n // 32768)  # at most CHUNK samples, the fewest chunks
        assert size == n if n <= 32768 else (size % 1024 == 0 and k * size - n < k * 1024)


def test_two_track_course_on_the_two_track_model_matches_scipy_lsim():
    """Left and right profiles under the left and right wheels (by the wheels' labels L1, R1, ...):
    a point off the centre line feels the roll; a one-track course is both tracks (no roll)."""
    from trackride_jax.model._two_track import (
        TwoTrackVehicle,
        roll_acceleration_row,
        station_vertical_acceleration_rows,
        two_track_deflection_rows,
    )

    vehicle = TwoTrackVehicle(hull_mass=16000.0, hull_pitch_inertia=60000.0, hull_roll_inertia=20000.0, gauge=2.6,
                              wheel_x=[-1.5, 0.05, 1.5], wheel_mass=400.0, k_s=[150000.0, 140000.0, 160000.0],
                              c_s=20000.0, k_w=900000.0, k_tt=60000.0)  # lags 1.55, 3 m: one interpolated
    s, left = ou_profile(0.003, 0.8, 500, seed=7)
    right = ou_profile(0.003, 0.8, 500, seed=8)[1]
    point = np.array([[0.5, 1.0, 0.4]])
    outputs = ("wk_vertical", "deflection", "roll")
    sim = tr.simulate_course(vehicle, tr.make_course(s, np.c_[left, right]), [6.0], outputs=outputs, station=point,
                             history=True)
    tracks = [0 if label.startswith("L") else 1 for label in vehicle.wheel_labels]
    rows = [station_vertical_acceleration_rows(vehicle, point), two_track_deflection_rows(vehicle),
            roll_acceleration_row(vehicle)]
    ref = _lsim_reference(vehicle, tr.make_course(s, np.c_[left, right]), 6.0, rows, tracks=tracks)
    got = np.concatenate([sim.history.signals[o][0] for o in outputs], axis=1)
    assert got.shape == ref.shape
    assert np.max(np.abs(got - ref) / np.max(np.abs(ref), axis=0)) < 1e-9
    same = tr.simulate_course(vehicle, tr.make_course(s, left), [6.0], outputs=("roll",), history=True)
    both = tr.simulate_course(vehicle, tr.make_course(s, np.c_[left, left]), [6.0], outputs=("roll",), history=True)
    assert np.array_equal(same.history.signals["roll"], both.history.signals["roll"])
    assert np.max(np.abs(same.history.signals["roll"])) < 1e-9 * np.max(np.abs(sim.history.signals["roll"]))
    from trackride_jax.plotting._course import plot_course_vs_speed

    # the figure names the station as a point (the simulation stands in for the prediction: the same fields)
    title = plot_course_vs_speed([sim], [sim])._suptitle.get_text()
    assert "(x, y, z) = (0.5, 1, 0.4) m" in title


def test_wf_weighted_signal_matches_scipy_lsim_of_the_vehicle_and_wf():
    """The MSDV's signal: the vertical acceleration through Wf, against lsim of the vehicle in cascade
    with Wf realised here from Annex A's formula (scipy's tf2ss, not the package's sections)."""
    vehicle = vehicle_n2()
    s, h = ou_profile(0.003, 0.8, 600, seed=5)
    course = tr.make_course(s, h)
    sim = tr.simulate_course(vehicle, course, [3.0, 7.0], outputs=("bounce", "station_acceleration", "deflection"),
                             station=[0.0, 1.1], history=True)
    assert set(sim.msdv) == {"bounce", "station_acceleration"}  # a deflection has no MSDV
    a, b, c, d = tf2ss(*wf_polynomials())
    assert np.all(d == 0)
    for rows, name in ((tr.station_acceleration_rows(vehicle, np.array([0.0, 1.1])), "station_acceleration"),
                       (np.asarray(tr.hull_acceleration_rows(vehicle))[:1], "bounce")):
        ref = _lsim_reference(vehicle, course, 3.0, [rows], filt=(a, b, c))
        got = sim.history.wf_signals[name][0]
        assert got.shape == ref.shape
        assert np.max(np.abs(got - ref)) < 1e-9 * np.max(np.abs(ref))
    # the bounce is the vertical acceleration at the C.G.: the same Wf signal
    assert np.allclose(sim.history.wf_signals["bounce"][..., 0], sim.history.wf_signals["station_acceleration"][..., 0],
                       rtol=0, atol=1e-12 * np.max(np.abs(sim.history.wf_signals["bounce"])))


def test_measures_are_those_of_the_histories():
    vehicle = vehicle_n2()
    s, h = ou_profile(0.004, 1.0, 4000, seed=4)  # 200 m: longer than the MSDV's entry transient at 9 m/s
    course = tr.make_course(s, h)
    sim = tr.simulate_course(vehicle, course, [4.0, 9.0], outputs=("wk_vertical", "wheel_load_ratio",
                                                                   "max_deflection", "absorbed_power"),
                             travel=0.03, history=True)
    static = np.asarray(tr.static_wheel_loads(vehicle))
    for j, v in enumerate(sim.speeds):
        k0, dt = sim.history.start[j], DS / v
        assert sim.discarded_time[j] == pytest.approx(k0 * dt) and k0 * dt >= sim.discarded_time[j] - 1e-12
        y = sim.history.signals["wk_vertical"][j, k0:, 0]
        assert sim.duration[j] == pytest.approx(y.size * dt)
        rms = math.sqrt(np.mean(y**2))
        assert sim.rms["wk_vertical"][j, 0] == pytest.approx(rms, rel=1e-12)
        assert sim.peak["wk_vertical"][j, 0] == pytest.approx(np.max(np.abs(y)), rel=1e-12)
        assert sim.crest_factor["wk_vertical"][j, 0] == pytest.approx(np.max(np.abs(y)) / rms, rel=1e-12)
        assert sim.vdv["wk_vertical"][j, 0] == pytest.approx(np.sum(y**4 * dt) ** 0.25, rel=1e-12)
        k1 = sim.history.wf_start[j]  # the MSDV: Wf-weighted, over its own record
        assert k1 > k0 and sim.msdv_discarded_time[j] == pytest.approx(k1 * dt)
        wf = sim.history.wf_signals["wk_vertical"][j, k1:, 0]
        assert sim.msdv_duration[j] == pytest.approx(wf.size * dt)
        assert sim.msdv["wk_vertical"][j, 0] == pytest.approx(math.sqrt(np.sum(wf**2 * dt)), rel=1e-12)
        assert sim.msdv["absorbed_power"][j, 0] == sim.msdv["wk_vertical"][j, 0]  # one signal, one station
        run, top, keep = 0.0, 0.0, math.exp(-dt)  # ISO 2631-1 running rms, exponential, tau = 1 s
        for value in y:
            run = keep * run + value**2 * dt
            top = max(top, run)
        assert sim.mtvv["wk_vertical"][j, 0] == pytest.approx(math.sqrt(top), rel=1e-10)
        ratio = sim.history.signals["wheel_load_ratio"][j, k0:]
        assert np.allclose(sim.value["wheel_load_ratio"][j], np.sqrt(np.mean(ratio**2, axis=0)), rtol=1e-12)
        assert np.allclose(sim.liftoff_fraction[j], np.mean(ratio * static < -static, axis=0), atol=0)
        d = sim.history.signals["max_deflection"][j, k0:]
        assert sim.value["max_deflection"][j, 0] == pytest.approx(np.max(np.sqrt(np.mean(d**2, axis=0))))
        assert np.allclose(sim.travel_fraction[j], np.mean(np.abs(d) > 0.03, axis=0), atol=0)
        p = sim.history.signals["absorbed_power"][j, k0:, 0]
        assert sim.value["absorbed_power"][j, 0] == pytest.approx(np.mean(p**2), rel=1e-12)
    assert np.any(sim.liftoff_fraction > 0) and np.any(sim.travel_fraction > 0)  # the counts are exercised
    assert set(sim.msdv) == {"wk_vertical", "absorbed_power"}  # deflections and loads have no MSDV


# -- 2. a Gaussian profile of known spectrum: the stationary covariance, within the statistical error ---

SPEED = 15.0
TERRAIN = tr.Terrain(0.002, 0.4)


@pytest.fixture(scope="module")
def gaussian_run():
    """A 9 km first-order profile at 15 m/s (600 s of record), the lags on the sample grid."""
    vehicle = on_grid(tr.paper_vehicle())
    s, h = ou_profile(float(TERRAIN.sigma2), float(TERRAIN.alpha), 180_000, seed=11)
    course = tr.make_course(s, h)
    outputs = ("bounce", "pitch", "wk_vertical", "deflection")
    sim = tr.simulate_course(vehicle, course, [SPEED], outputs=outputs, history=True)
    exact = tr.ride_metrics(vehicle, TERRAIN, SPEED, outputs)
    return vehicle, sim, exact


def _batch_means(x, batches=20):
    """Mean of x and its standard error by batch means (batches much longer than the correlation time)."""
    parts = np.array_split(x, batches)
    means = np.array([np.mean(p, axis=0) for p in parts])
    return np.mean(x, axis=0), np.std(means, axis=0, ddof=1) / math.sqrt(batches)


def test_gaussian_profile_mean_square_within_its_statistical_error(gaussian_run):
    _, sim, exact = gaussian_run
    k0 = sim.history.start[0]
    for name, value in exact.items():
        y = sim.history.signals[name][0, k0:]
        ms, se = _batch_means(y**2)
        target = np.asarray(value) ** 2
        rel_se = se / ms
        # the record is long enough for a few per cent, and the error is within 4 standard errors;
        # the first-order hold's smoothing of the sampled input between samples changes the input PSD
        # by under 1 % below 1 cycle/m (sinc^4(n ds)), the deflection's band at 15 m/s
        assert np.all(rel_se < 0.05), (name, rel_se)
        assert np.all(np.abs(ms / target - 1) < 4 * rel_se + 0.01), (name, ms / target - 1, rel_se)
        assert np.allclose(sim.value[name][0] ** 2, ms, rtol=1e-10)


def test_vdv_of_a_gaussian_record_is_the_gaussian_formula(gaussian_run):
    _, sim, exact = gaussian_run
    k0 = sim.history.start[0]
    y = sim.history.signals["wk_vertical"][0, k0:, 0]
    m4, se4 = _batch_means(y**4)
    sigma = float(exact["wk_vertical"][0])
    gaussian = 3.0 * sigma**4  # E[a^4] of a zero-mean Gaussian
    assert se4 / m4 < 0.1 and abs(m4 / gaussian - 1) < 4 * se4 / m4 + 0.02
    vdv_gaussian = (gaussian * sim.duration[0]) ** 0.25
    assert abs(sim.vdv["wk_vertical"][0, 0] / vdv_gaussian - 1) < (4 * se4 / m4 + 0.02) / 4 + 1e-12


# -- 3. a sine profile: the frequency response ----------------------------------------------------

def test_sine_profile_follows_the_frequency_response():
    vehicle = on_grid(tr.paper_vehicle())
    wavelength, amp, speed = 5.0, 0.01, 6.0
    s = np.arange(int(300 / DS) + 1) * DS
    course = tr.make_course(s, amp * np.sin(2 * np.pi * s / wavelength))
    outputs = ("bounce", "pitch", "wk_vertical", "deflection", "wheel_load")
    sim = tr.simulate_course(vehicle, course, [speed], outputs=outputs, history=True, discard=25.0)
    omega = 2 * np.pi * speed / wavelength
    system = vehicle.linear_system()
    fx, dx, lags = np.asarray(system.F_X), np.asarray(system.D_X), np.asarray(system.lags)
    nx = fx.shape[0]
    k0 = sim.history.start[0]
    t = sim.history.time[0, k0:]
    # the leading contact is at s = lead(t); input i is amp sin(2 pi (lead - lag_i) / wavelength)
    lead0 = sim.history.distance[0]
    rows = {"bounce": np.asarray(tr.hull_acceleration_rows(vehicle))[:1],
            "pitch": np.asarray(tr.hull_acceleration_rows(vehicle))[1:],
            "wk_vertical": np.asarray(tr.station_acceleration_rows(vehicle, np.zeros(1))),
            "deflection": np.asarray(tr.suspension_deflection_rows(vehicle)),
            "wheel_load": np.asarray(tr.dynamic_wheel_load_rows(vehicle))}
    phase = np.exp(1j * 2 * np.pi * (lead0 - lags) / wavelength)  # input i = amp Im(phase_i e^{i omega t})
    x_amp = np.linalg.solve(1j * omega * np.eye(nx) - fx, dx @ phase)
    basis = np.c_[np.sin(omega * t), np.cos(omega * t)]
    # the input between samples is their straight line, whose fundamental is sinc^2(ds / wavelength) A
    # (the triangle kernel's spectrum; 1 - 3e-4 here): every state follows that, while an output's direct
    # input term reads the samples themselves. What is left is the transient (e^-20 after the 25 s
    # discarded) and the kernel's images at 1/dt -+ f folded onto f by the sampling, (ds / wavelength)^2 =
    # 1e-4 times the states' response up there (below 1e-2 at 120 Hz): 1e-5 covers both.
    hold = np.sinc(DS / wavelength) ** 2
    for name in outputs:
        if name == "wk_vertical":  # a filter state: all of it follows the held input
            y_amp = hold * WK.response(omega)[0] * (rows[name][:, :nx] @ x_amp + rows[name][:, nx:] @ phase)
        else:
            y_amp = hold * rows[name][:, :nx] @ x_amp + rows[name][:, nx:] @ phase
        expected = amp * y_amp  # complex amplitude: y = Im(expected e^{i omega t})
        y = sim.history.signals[name][0, k0:]
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        got = coef[0] + 1j * coef[1]  # Im(z e^{i w t}) = Re z sin + Im z cos
        assert np.max(np.abs(got - expected)) < 1e-5 * np.max(np.abs(expected)), name
        # without the hold's factor the simulation would not match: the test sees the discretisation
        assert np.max(np.abs(got - expected / hold)) > 1e-4 * np.max(np.abs(expected)) or name == "wheel_load"
        residual = y - basis @ coef  # nothing but the sine (no transient, no drift) is left
        assert np.max(np.abs(residual)) < 1e-5 * np.max(np.abs(expected)), name


# -- the course, the checks, the stationary side -----------------------------------------------------

def test_course_roughness_conventions_and_detrend():
    s = np.arange(2001) * 0.05  # 100 m
    ramp = 0.02 + 0.003 * s
    wave = 0.01 * np.sin(2 * np.pi * s / 6.25)
    rough = tr.make_course(s, ramp + wave, detrend="linear")
    assert abs(np.mean(rough.elevation)) < 1e-12  # the ramp is gone
    line = np.polyfit(s, wave, 1)
    assert rough.roughness[0] == pytest.approx(np.std(wave - np.polyval(line, s)), rel=1e-10)
    none = tr.make_course(s, ramp + wave)
    assert none.roughness[0] == pytest.approx(np.std(ramp + wave), rel=1e-12)
    seg = tr.make_course(s, ramp + wave, detrend=12.5)  # 8 segments of 251 samples
    sq = [np.mean((wave[j:j + 251] - np.polyval(np.polyfit(s[j:j + 251], wave[j:j + 251], 1), s[j:j + 251])) ** 2)
          for j in range(0, 2001 - 250, 250)]
    assert seg.roughness[0] == pytest.approx(math.sqrt(np.mean(sq)), rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(detrend="quadratic"), "detrend must be one of"),
    (dict(detrend=-2.0), "detrend must be a segment length"),
    (dict(distance=np.r_[np.arange(99) * 0.05, 10.0]), "uniform spacing"),
    (dict(elevation=np.zeros((100, 3))), r"elevation must have shape \(100,\) or \(100, 2\)"),
])
def test_bad_courses_are_refused_by_name(kwargs, match):
    args = dict(distance=np.arange(100) * 0.05, elevation=np.zeros(100)) | kwargs
    with pytest.raises(tr.InvalidParameterError, match=match):
        tr.make_course(args.pop("distance"), args.pop("elevation"), **args)


def test_two_track_course_on_a_one_track_vehicle_is_refused_by_name():
    s = np.arange(400) * DS
    course = tr.make_course(s, np.zeros((400, 2)), name="left-right")
    assert course.n_tracks == 2
    with pytest.raises(tr.InvalidParameterError, match="course 'left-right' has 2 tracks.*model has one track"):
        tr.simulate_course(vehicle_n2(), course, [5.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(speeds=[5.0, -1.0]), "speeds must be"), (dict(travel=-0.1), "travel must be positive"),
    (dict(discard=-1.0), "discard must be a time"), (dict(outputs=("nope",)), "unknown output 'nope'"),
])
def test_bad_simulation_settings_are_refused_by_name(kwargs, match):
    s, h = ou_profile(0.003, 0.8, 400)
    with pytest.raises(tr.InvalidParameterError, match=match):
        tr.simulate_course(vehicle_n2(), tr.make_course(s, h), **(dict(speeds=[5.0]) | kwargs))


def test_discard_rule_and_a_record_that_is_all_transient():
    vehicle = vehicle_n2()
    s, h = ou_profile(0.003, 0.8, 400)
    course = tr.make_course(s, h)
    sim = tr.simulate_course(vehicle, course, [0.5, 8.0], outputs=("bounce",))
    decay = np.min(-np.linalg.eigvals(np.asarray(vehicle.linear_system().F_X)).real)
    # the slowest decay is the vehicle's or a filter's: the vehicle's bounds the discard from above
    assert np.all(sim.discarded_time <= DISCARD_DECAYS / decay + DS / sim.speeds + 1e-12)
    assert np.all(sim.discarded_distance == pytest.approx(sim.discarded_time * sim.speeds))
    # the MSDV's record: 5 time constants of the slower of the vehicle and Wf (its poles from the formula)
    wf_decay = np.min(-np.roots(wf_polynomials()[1]).real)
    assert wf_decay == pytest.approx(2 * math.pi * 0.08 / math.sqrt(2))  # the 0.08 Hz band limit, Q = 1/sqrt(2)
    wf_time = DISCARD_DECAYS / min(decay, wf_decay)
    assert np.all((sim.msdv_discarded_time >= wf_time - 1e-9) & (sim.msdv_discarded_time < wf_time + DS / sim.speeds))
    assert np.isnan(sim.value["bounce"][1, 0]) and np.isfinite(sim.value["bounce"][0, 0])
    assert "shorter than the entry transient" in sim.warnings[0]
    assert not any("mm read as metres" in w for w in sim.warnings)
    # the same profile in mm given as metres (0.055 m rms -> 55 m): a unit slip the measures cannot show
    slip = tr.simulate_course(vehicle, tr.make_course(s, 1e3 * h), [0.5, 8.0], outputs=("bounce",))
    assert "mm read as metres" in slip.warnings[0] and f"{1e3 * float(course.roughness[0]):.4g} m" in slip.warnings[0]


def test_prediction_and_ride_limiting_speed_on_the_example_course():
    distance, elevation = tr.io.load_course_profile("examples/course_a.csv", elevation_unit=1e-3)
    course = tr.make_course(distance, elevation, detrend=6.1, name="course")
    vehicle = tr.paper_vehicle()
    terrain = tr.Terrain(0.01, 1.5)  # the prediction from a given spectrum (the CLI test runs the fit's)
    speeds = [4.0, 8.0]
    pred = tr.predict_course(vehicle, course, speeds, outputs=("wk_vertical", "wheel_load_ratio"), travel=0.1,
                             terrain=terrain)
    exact = np.asarray(tr.ride_metric(vehicle, terrain, speeds, "wk_vertical"))
    assert pred.fit is None and np.allclose(pred.value["wk_vertical"], exact, rtol=1e-12)
    assert np.allclose(pred.vdv["wk_vertical"], (3 * exact**4 * pred.duration[:, None]) ** 0.25, rtol=1e-12)
    # the MSDV is Wf's (test_stationary_msdv_is_the_wf_weighted_frequency_integral), over its own longer record
    assert set(pred.msdv) == {"wk_vertical"} and np.all(pred.msdv_duration < pred.duration)
    ratio = np.asarray(tr.ride_metric(vehicle, terrain, speeds, "wheel_load_ratio"))
    assert np.allclose(pred.liftoff_fraction, [[0.5 * math.erfc(1 / (math.sqrt(2) * r)) for r in row] for row in ratio])
    deflection = np.asarray(tr.ride_metric(vehicle, terrain, speeds, "deflection"))
    assert np.allclose(pred.travel_fraction, [[math.erfc(0.1 / (math.sqrt(2) * d)) for d in row] for row in deflection])
    assert pred.roughness == pytest.approx(tr.terrain_roughness(terrain, detrend_length=6.1))
    sim = tr.simulate_course(vehicle, course, np.linspace(2.0, 20.0, 4), outputs=("absorbed_power",))
    limit = tr.course_ride_limiting_speed(vehicle, course, np.linspace(2.0, 20.0, 4), threshold=2.0, terrain=terrain,
                                          xtol=0.05, simulation=sim, batch=4)
    assert limit.simulated_reached and limit.predicted_reached and np.array_equal(limit.simulated, sim.value[
        "absorbed_power"][:, 0])
    pair = [limit.simulated_speed - 0.05, limit.simulated_speed + 0.05, 2.0, 3.0]  # the same compiled shape
    below, above = tr.simulate_course(vehicle, course, pair, outputs=("absorbed_power",)).value["absorbed_power"][:2, 0]
    assert below < 2.0 <= above
    stationary = tr.ride_limiting_speed(vehicle, terrain, threshold=2.0, speed_range=(2.0, 20.0))
    assert limit.predicted_speed == pytest.approx(stationary.speed)


def test_stationary_msdv_is_the_wf_weighted_frequency_integral():
    """sigma_wf of predict_course's MSDV against the adaptive frequency-domain integral of the vertical
    acceleration's PSD times |Wf|^2 (Wf from Annex A's formula), at two stations and at the C.G."""
    vehicle, speed, x = vehicle_n2(), 9.0, np.array([-1.0, 0.8])
    s, h = ou_profile(0.003, 0.8, 8000, seed=6)  # 400 m: 44 s, beyond the MSDV's entry transient
    num, den = wf_polynomials()

    def wf(w):
        return np.polyval(num, 1j * w) / np.polyval(den, 1j * w)

    pred = tr.predict_course(vehicle, tr.make_course(s, h), [speed], outputs=("station_acceleration", "bounce"),
                             station=x, terrain=TERRAIN)
    assert pred.msdv_duration[0] > 20.0
    for name, rows in (("station_acceleration", tr.station_acceleration_rows(vehicle, x)),
                       ("bounce", np.asarray(tr.hull_acceleration_rows(vehicle))[:1])):
        sigma = pred.msdv[name][0] / math.sqrt(pred.msdv_duration[0])
        var = tr.frequency_domain_variance(vehicle, TERRAIN, speed, np.asarray(rows), weighting=wf)
        np.testing.assert_allclose(sigma**2, var, rtol=1e-6)


def test_msdv_of_a_long_gaussian_course_is_sigma_wf_root_t():
    """A 3000 s Gaussian (first-order) record at 1 m spacing: the simulated MSDV against sigma_wf sqrt(T).

    Wf passes 0.1-0.6 Hz only, so the record must be long in time for a few per cent; the 1 m
    spacing keeps it 60 000 samples (the hold's smoothing of the input, sinc^4(n ds), is under
    1e-3 at Wf's band, 0.01-0.03 cycles/m at 20 m/s). MSDV^2 / T is the mean square of the
    Wf-weighted signal, whose standard error comes from batch means of the record."""
    ds, speed = 1.0, 20.0
    vehicle = on_grid(tr.paper_vehicle(), ds)
    s, h = ou_profile(float(TERRAIN.sigma2), float(TERRAIN.alpha), 60_000, ds=ds, seed=12)
    course = tr.make_course(s, h)
    sim = tr.simulate_course(vehicle, course, [speed], outputs=("bounce",), history=True)
    pred = tr.predict_course(vehicle, course, [speed], outputs=("bounce",), terrain=TERRAIN)
    assert sim.msdv_duration[0] == pred.msdv_duration[0] > 2900.0
    y = sim.history.wf_signals["bounce"][0, sim.history.wf_start[0]:, 0]
    ms, se = _batch_means(y**2)  # 20 batches of 150 s, 300 times Wf's slowest time constant (0.36 1/s)
    assert se / ms < 0.05
    ratio = (sim.msdv["bounce"][0, 0] / pred.msdv["bounce"][0, 0]) ** 2  # = ms / sigma_wf^2
    assert ratio == pytest.approx(ms / (pred.msdv["bounce"][0, 0] ** 2 / pred.msdv_duration[0]), rel=1e-10)
    assert abs(ratio - 1) < 4 * se / ms + 1e-3, (ratio - 1, se / ms)


def test_cli_course_writes_its_files(tmp_path, capsys):
    out = tmp_path / "course"
    code = main(["course", "examples/course_a.csv", "--speeds", "4:12:4", "--station", "cg", "--travel", "0.1",
                 "--compare", "examples/course_b.csv", "--detrend", "6.1", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    text = (out / "course.csv").read_text().splitlines()
    assert text[0].startswith("# trackride_jax:") and any(line.startswith("# command: trackride course") for line in text)
    header = next(line for line in text if not line.startswith("#")).split(",")
    assert {"course", "speed_m_per_s", "sim_wk_weighted_m_per_s2", "pred_wk_weighted_m_per_s2",
            "sim_vdv_wk_vertical", "pred_vdv_wk_vertical", "sim_liftoff_1", "pred_liftoff_1", "msdv_kept_s",
            "sim_msdv_wf", "pred_msdv_wf"} <= set(header)
    assert not any(c.startswith("sim_msdv_w") and c != "sim_msdv_wf" for c in header)  # no Wk or We "MSDV"
    assert any("MSDV m/s^1.5 (ISO 2631-1 clause 9" in line for line in text if line.startswith("#"))
    rows = [line for line in text if not line.startswith("#")][1:]
    assert len(rows) == 6  # 3 speeds x 2 courses
    for name in ("course_vs_speed.png", "course_history.png", "course_mobility.png"):
        assert (out / name).stat().st_size > 1000
    assert main(["course", "examples/course_a.csv", "--detrend", "quadratic", "--out", str(tmp_path / "x")]) == 2
    assert "--detrend must be none, linear or a segment length" in capsys.readouterr().err


def test_progress_bar_over_speeds_only_after_a_second(monkeypatch):
    import io
    import time

    from trackride_jax.cli._course import _Progress

    clock = [100.0]
    monkeypatch.setattr(time, "perf_counter", lambda: clock[0])
    for tty, shown in ((False, "course a: 8/10 speeds\n"), (True, "\rcourse a [" + "#" * 24 + " " * 6 + "] 8/10 speeds")):
        bar = _Progress(10, "course a")
        bar.stream, bar.tty = io.StringIO(), tty
        clock[0] += 0.5
        bar.update(4)  # under a second: nothing
        assert bar.stream.getvalue() == ""
        clock[0] += 1.0
        bar.update(8)
        assert bar.stream.getvalue() == shown
        bar.close()
        assert bar.stream.getvalue() == shown + ("\n" if tty else "")


def test_mobility_plot_draws_every_course_both_ways_and_its_curve():
    from types import SimpleNamespace

    from trackride_jax.plotting._course import plot_course_mobility

    s = np.arange(400) * DS
    courses = [tr.make_course(s, 0.01 * np.sin(s * k), name=f"c{k}") for k in (1, 2)]
    speeds = np.array([2.0, 20.0])
    limits = [tr.CourseRideLimit(courses[0], 0.004, 6.0, "W", "absorbed_power", speeds, speeds, speeds, 9.5, 11.0,
                                 True, True, 0.01, None),
              tr.CourseRideLimit(courses[1], 0.02, 6.0, "W", "absorbed_power", speeds, speeds, speeds, 4.0, math.nan,
                                 True, False, 0.01, None)]
    curves = [SimpleNamespace(roughness=np.array([0.002, 0.008]), speed=np.array([14.0, 7.0])), None]
    ax = plot_course_mobility(limits, curves).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert np.allclose(lines["c1: stationary, its spectral shape"].get_xydata(), [[2.0, 14.0], [8.0, 7.0]])  # mm, m/s
    assert np.allclose(lines["c1: simulated"].get_xydata(), [[4.0, 9.5]]) and lines["c1: simulated"].get_marker() == "o"
    assert np.allclose(lines["c1: stationary"].get_xydata(), [[4.0, 11.0]])
    assert lines["c1: stationary"].get_fillstyle() == "none" and lines["c1: simulated"].get_fillstyle() == "full"
    assert np.allclose(lines["c2: simulated"].get_xydata(), [[20.0, 4.0]])
    top = lines["c2: stationary (not reached below 20 m/s)"]  # not reached: a caret at the top of the scan
    assert np.allclose(top.get_xydata(), [[20.0, 20.0]]) and top.get_marker() == "^"
    assert ax.get_xscale() == "log" and "rms roughness [mm]" in ax.get_xlabel()


def test_example_courses_are_their_generator_s_output():
    import runpy
    from pathlib import Path

    examples = Path(__file__).resolve().parents[1] / "examples"
    generator = runpy.run_path(str(examples / "make_course.py"))
    for k, (name, g0) in enumerate(generator["COURSES"].items()):
        assert generator["course_csv"](g0, generator["SEED"] + k) == (examples / f"{name}.csv").read_text()


def test_profile_units_are_names_or_positive_metres_per_unit(tmp_path):
    """A unit given as its name reads as the factor of that unit; a bad name or a non-positive factor
    is refused by name (it was a bare float conversion error, or a silent sign flip)."""
    from trackride_jax import io as tio

    path = tmp_path / "course.csv"
    path.write_text("distance_m,elevation_mm\n0,1.5\n0.1,-2.0\n0.2,3.0\n")
    d, z = tio.load_course_profile(path, elevation_unit="mm")
    np.testing.assert_array_equal(z, np.array([1.5, -2.0, 3.0]) * 0.001)
    np.testing.assert_array_equal(d, [0.0, 0.1, 0.2])
    _, z_in = tio.load_profile(path, elevation_unit="in")
    np.testing.assert_allclose(z_in, np.array([1.5, -2.0, 3.0]) * 0.0254, rtol=1e-15)
    for bad in ("furlong", -1.0, 0.0, float("nan"), None):
        with pytest.raises(ValueError, match="elevation_unit"):
            tio.load_course_profile(path, elevation_unit=bad)
