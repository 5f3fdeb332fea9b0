"""The profile fit recovers a known terrain from a simulated profile, within Welch's scatter;
the CLI writes a terrain file that reads back; bad profiles get clear errors."""

import numpy as np
import pytest

import trackride_jax as tr
from trackride_jax.cli import main

TRUE = tr.ExponentialTerrain([0.004, 0.0004], [0.15, 2.0])  # m^2, rad/m


def simulated_profile(terrain, dx=0.05, n=2**17, seed=0):
    """Exact sampling of a sum of independent OU profiles (AR(1) recursion per component, numpy)."""
    rng = np.random.default_rng(seed)
    h = np.zeros(n)
    for c, a in zip(np.asarray(terrain.c), np.asarray(terrain.a)):
        rho = np.exp(-a * dx)
        x = np.empty(n)
        x[0] = rng.normal(0.0, np.sqrt(c))
        noise = rng.normal(0.0, np.sqrt(c * (1 - rho**2)), n)
        for i in range(1, n):  # kept simple: 2^17 steps per component
            x[i] = rho * x[i - 1] + noise[i]
        h += x
    return np.arange(n) * dx, h


def simulated_correlated_profile(terrain, dx=0.05, n=2**17, seed=0):
    """Exact sampling of correlated OU components from the noise-intensity matrix Q (numpy): the
    AR(1) vector recursion with the discretised noise covariance Q_kl (1 - e^{-(a_k + a_l) dx}) / (a_k + a_l)."""
    a = np.asarray(terrain.exponential_components()[1])
    q = np.asarray(terrain.noise_intensity())
    s = a[:, None] + a[None, :]

    def factor(m):
        lam, v = np.linalg.eigh(m)
        return v * np.sqrt(np.clip(lam, 0.0, None))

    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, a.size))
    noise = z @ factor(q * -np.expm1(-s * dx) / s).T
    x = factor(q / s) @ z[0]
    rho = np.exp(-a * dx)
    h = np.empty(n)
    h[0] = x.sum()
    for i in range(1, n):
        x = rho * x + noise[i]
        h[i] = x.sum()
    return np.arange(n) * dx, h


@pytest.fixture(scope="module")
def profile():
    return simulated_profile(TRUE)


def test_fit_recovers_the_known_spectrum(profile):
    s, h = profile
    fit = tr.fit_profile(s + 3.0, h + 0.02 * s + 1.5)  # an offset and a 2 % grade are detrended away
    # above the lowest few Welch bins (where a decade holds only a handful of them) the smooth fit
    # averages many bins of relative scatter ~0.27 each: seeds 0-2 stay within 0.12
    nb = np.geomspace(fit.band[0] * 4, fit.band[1], 60)
    ratio = fit.terrain.spatial_psd(nb) / TRUE.spatial_psd(nb)
    assert np.max(np.abs(ratio - 1)) < 0.15, ratio
    assert fit.fit_error < 1.5 * fit.scatter
    assert fit.iso_class == tr.iso_class_of(TRUE.spatial_psd(0.1)[0])
    # and the band variance (what the vehicle feels) within a few per cent
    band = (fit.band[0] * 2, fit.band[1])
    assert tr.terrain_roughness(fit.terrain, band) == pytest.approx(tr.terrain_roughness(TRUE, band), rel=0.05)



def test_fit_plot_keeps_the_iso_class_names_inside_the_axes(profile):
    """Each ISO 8608 class name sits on its line where the line is inside the axes (the lower classes
    leave them before the highest frequency): never below the axis, over the tick labels."""
    from trackride_jax.plotting import plot_profile_fit

    ax = plot_profile_fit(tr.fit_profile(*profile)).axes[0]
    lo, hi = ax.get_ylim()
    names = [t for t in ax.texts if len(t.get_text()) == 3 and "/" in t.get_text()]  # "A/B", ..., "G/H"
    assert len(names) >= 3
    for t in names:
        assert lo <= t.get_position()[1] <= hi and t.get_clip_on(), (t.get_text(), t.get_position(), (lo, hi))

def test_fit_follows_a_spectrum_steeper_than_n2():
    # ISO 8608 waviness w = 3 (smoother at short wavelengths): first-order components alone
    # cannot follow it; the default fit switches to signed, correlated ones
    true = tr.ISO8608Terrain(1e-4, 3.0, band=(0.01, 3.0))
    s, h = simulated_correlated_profile(true)
    assert np.std(h) == pytest.approx(np.sqrt(float(true.variance)), rel=0.1)
    fit = tr.fit_profile(s, h)
    assert fit.terrain.noise_intensity() is not None
    nb = np.geomspace(fit.band[0] * 4, fit.band[1], 60)
    assert np.max(np.abs(fit.terrain.spatial_psd(nb) / true.spatial_psd(nb) - 1)) < 0.15
    assert fit.fit_error < 1.5 * fit.scatter
    independent = tr.fit_profile(s, h, steep=False)
    assert independent.terrain.noise_intensity() is None and independent.fit_error > 10 * fit.scatter


def test_default_fit_keeps_independent_components_for_an_n2_spectrum(profile):
    fit = tr.fit_profile(*profile)
    assert fit.terrain.noise_intensity() is None
    assert np.all(np.asarray(fit.terrain.c) > 0)


def test_cli_terrain_fit_writes_a_readable_terrain_file(tmp_path, profile):
    s, h = profile
    path = tmp_path / "course.csv"
    np.savetxt(path, np.c_[s[:20000], h[:20000] * 1e3], delimiter=",", header="distance_m,elevation_mm",
               comments="")
    out = tmp_path / "fit"
    assert main(["terrain", "fit", str(path), "--elevation-unit", "mm", "--out", str(out)]) == 0
    terrain = tr.load_terrain(out / "course.toml")
    ref = tr.fit_profile(s[:20000], h[:20000])
    np.testing.assert_allclose(np.asarray(terrain.c), np.asarray(ref.terrain.c), rtol=1e-12)
    assert (out / "course_psd_fit.png").stat().st_size > 0
    assert main(["rms", "--terrain", str(out / "course.toml"), "--speeds", "5"]) == 0


@pytest.mark.parametrize("s, h, match", [
    (np.arange(100.0), np.zeros(100), "at least 256"),
    (np.r_[np.arange(300.0), 400.0], np.zeros(301), "uniform spacing"),
    (np.arange(300.0), np.r_[np.zeros(299), np.nan], "finite"),
])
def test_bad_profiles_are_refused(s, h, match):
    with pytest.raises(tr.InvalidParameterError, match=match):
        tr.fit_profile(s, h)


def test_bad_profile_file_names_the_line(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("distance,elevation\n0.0,0.1\n0.1,abc\n")
    assert main(["terrain", "fit", str(path), "--out", str(tmp_path / "o")]) == 2
    with pytest.raises(tr.InvalidParameterError, match="line 3"):
        tr.io.load_profile(path)
    # a byte that is not UTF-8 (a Latin-1 degree sign in a comment): named by offset, line and column
    path.write_bytes(b"distance,elevation\n# temp 20\xb0C\n0.0,0.1\n")
    with pytest.raises(tr.InvalidParameterError) as info:
        tr.io.load_profile(path)
    assert str(info.value) == (f"profile file {path}: not UTF-8 text: byte 0xb0 at byte offset 28 (line 2, column 10: "
                               "invalid start byte); save the file as UTF-8")
    assert main(["terrain", "fit", str(path), "--out", str(tmp_path / "o")]) == 2


# -- roughness of a fitted terrain against the data's own statistics ---------------------------

def fft_profile(psd, dx, n, seed, oversample=4):
    """A Gaussian profile with one-sided PSD psd(n) [m^3] (n in cycles/m), independently of the
    package: FFT synthesis (random complex amplitudes, var = sum G dn) on a grid ``oversample``
    times finer, then every ``oversample``-th sample kept: sampled without an anti-alias filter,
    as a profilometer does (shorter wavelengths fold back). Periodic over n dx, so courses cut
    from it hold wavelengths longer than themselves."""
    rng = np.random.default_rng(seed)
    m = n * oversample
    f = np.fft.rfftfreq(m, dx / oversample)
    amp = np.zeros(f.size)
    amp[1:-1] = np.sqrt(psd(f[1:-1]) * f[1]) / 2  # irfft's 2 Re(.) of each term: variance 4 amp^2 = G dn
    x = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * amp
    return (np.fft.irfft(x, m) * m)[::oversample]


def bandpass_ms(h, dx, band):
    """Mean square [m^2] of a course between band[0] and band[1] cycles/m, from its own FFT (mean and
    line removed, Hann window, Parseval: var = 2 sum_k |X_k|^2 / (N sum w^2) over the band's bins)."""
    t = np.arange(h.size) - (h.size - 1) / 2
    x = h - h.mean()
    x = x - t * (x @ t) / (t @ t)
    w = np.hanning(h.size)
    p = 2 * np.abs(np.fft.rfft(x * w)) ** 2 / (h.size * np.sum(w**2))
    f = np.fft.rfftfreq(h.size, dx)
    return float(np.sum(p[(f >= band[0]) & (f <= band[1])]))


def detrended_ms(h, per):
    """Mean square [m^2] of a course cut into segments of ``per`` samples, each minus its least-squares line."""
    seg = h[:h.size // per * per].reshape(-1, per)
    t = np.arange(per) - (per - 1) / 2
    res = seg - seg.mean(axis=1, keepdims=True)
    res = res - np.outer(res @ t / (t @ t), t)
    return float(np.mean(res**2))


@pytest.mark.parametrize("waviness", [2.0, 3.0])
def test_fitted_roughness_agrees_with_the_data_in_every_convention(waviness):
    """Twelve 819 m courses cut from one ISO-8608-like profile G(n) = 4e-3 (n / 0.1)^-w m^3 (a power
    law far below the fitted band, sampled at 0.1 m with aliasing), each fitted by default. Over
    the courses, the fitted terrain's mean square over its band and detrended over 6.1 m (20 ft),
    an eighth of the course and the whole course agrees with the same statistic of the data
    (band-pass by its FFT; per-segment least-squares detrend) within 3 standard errors of the
    data's own mean (its course-to-course scatter). Before the fit was constrained below its band,
    the course-length statistic was 4.3 (w = 2) and 2.6 (w = 3) times the data's in rms."""
    per, dx, courses = 8192, 0.1, 12
    h_all = fft_profile(lambda n: 4e-3 * (n / 0.1) ** -waviness, dx, per * courses, seed=1)
    fitted, data = [], []
    for i in range(courses):
        h = h_all[i * per:(i + 1) * per]
        fit = tr.fit_profile(np.arange(per) * dx, h)
        fitted.append([tr.terrain_roughness(fit.terrain, band=fit.band) ** 2]
                      + [tr.terrain_roughness(fit.terrain, detrend_length=k * dx) ** 2 for k in (61, per // 8, per)])
        data.append([bandpass_ms(h, dx, fit.band)] + [detrended_ms(h, k) for k in (61, per // 8, per)])
    fitted, data = np.array(fitted), np.array(data)
    se = data.std(axis=0, ddof=1) / np.sqrt(courses)
    z = (fitted.mean(axis=0) - data.mean(axis=0)) / se
    assert np.all(np.abs(z) < 3.0), dict(zip(["band", "6.1 m", "L/8", "L"], z))
    # the rule outside the band: flat below n_L = 1 / L (no atom below it: G(0) <= 4 G(n_L)); the band kept
    assert fit.flat_below == pytest.approx(1 / (per * dx))
    assert fit.terrain.spatial_psd(fit.flat_below / 100)[0] <= 4 * fit.terrain.spatial_psd(fit.flat_below)[0]
    assert fit.terrain.band == fit.band


def test_expected_welch_estimate_against_the_dense_covariance():
    """The fit's model of the lowest Welch bins (window leakage, per-segment detrend) against
    u^H R u with the dense Toeplitz correlation matrix of the samples (scipy.linalg)."""
    import scipy.linalg as sl
    from scipy.signal import get_window

    from trackride_jax.model._profile_fit import _welch_response

    nseg, dx = 128, 0.1
    a = np.array([0.3, 1.1, 4.0])
    k = np.arange(1, 12)
    got = _welch_response(k / (nseg * dx), nseg, dx, a, pairs=True)
    w = get_window("hann", nseg)
    t = np.arange(nseg)
    b = np.c_[np.ones(nseg), t]
    proj = np.eye(nseg) - b @ np.linalg.pinv(b)
    u = proj @ (w[:, None] * np.exp(-2j * np.pi * np.outer(t, k) / nseg))
    cols = []
    for j in range(a.size):
        cols.append(sl.toeplitz(np.exp(-a[j] * dx * t)))
    for j in range(a.size - 1):  # pair atom: c_i e^{-a_i s} + c_j e^{-a_j s} (model._spectral_fit)
        ai, aj = a[j], a[j + 1]
        cols.append(cols[j] / (2 * ai * (aj - ai) * (ai + aj)) - cols[j + 1] / (2 * aj * (aj - ai) * (ai + aj)))
    want = np.stack([2 * dx / np.sum(w**2) * np.real(np.einsum("ik,ij,jk->k", u.conj(), r, u)) for r in cols], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-10)
