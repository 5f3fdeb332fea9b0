"""A terrain model fitted to a measured elevation profile.

Steps (each stated in the result):

1. The profile: elevation h [m] at uniformly spaced distances s [m] (spacing checked to 1e-6
   relative).
2. Its one-sided PSD G(n) [m^3] in spatial frequency n [cycles/m] by Welch's method
   (``scipy.signal.welch``: Hann window, 50 % overlap, each segment detrended by a least-
   squares line, so the mean, a grade and wavelengths much longer than a segment do not
   leak in). The segment length sets the longest wavelength resolved; the default uses 8
   segments' worth of the profile (about 15 averaged with the overlap), so the PSD's relative
   scatter is about 1 / sqrt(15 * 0.9) ~ 27 % per bin.
3. The fit: a non-negative combination of spectral atoms (``model._spectral_fit``) on
   log-spaced wave-numbers, as an ``ExponentialTerrain``, by non-negative least squares on
   the relative error (relative to the previous iterate's fit, four passes, so that the
   measured PSD's scatter does not bias the fit low), each bin weighted so that every decade
   of n counts the same (bins are uniform in n, so the short wavelengths would dominate
   otherwise). The lowest Welch bins (index below ``EXACT_BINS``) are compared with the
   *expected Welch estimate* of each atom, not its PSD: the window's leakage from the longer
   wavelengths and the power the per-segment detrend removes change them by tens of per cent
   (a Welch bin 2 of an n^-3 spectrum reads about twice the PSD), and fitting the PSD to them
   put that error into the band's roughness. First-order atoms alone (independent components,
   c_k >= 0) follow slopes 0 <= w <= 2; with second-order atoms (signed, correlated
   components with a noise-intensity matrix) slopes up to 4. By default (``steep=None``) both
   are fitted and the second is kept only when it lowers the fit error by more than 10 %: a
   spectrum that is n^-2 or flatter keeps the simpler, independent model.

   Every bin is compared with the PSD of the atom *sampled* at the profile's spacing
   (:func:`_sampled_atom_psd`: the continuous spectrum plus its aliases folded back from above
   the Nyquist frequency, as in a profile sampled without an anti-alias filter), so the fitted
   continuous spectrum is not inflated near n2 by aliased power that the sampled data already
   hold below the Nyquist frequency.

   Outside the band, the rule: the measured PSD says nothing below n1, and an unconstrained
   fit put there whatever helped in the band (measured on FFT-synthesised n^-2 and n^-3
   profiles: a detrended rms over the profile's length 4.3 and 2.6 times the data's own).
   So the fit also follows pseudo-observations of the edges, weighted as the band's bins per
   decade: below n1, G(n1) (n / n1)^-w_below down to n_L = 1 / (the profile's length), the
   longest wavelength the data hold; above n2, G(n2) (n / n2)^-w_above up to the highest
   wave-number 2 pi n2 sqrt(10). w_below and w_above are the fit's power-law slopes over the
   band's lowest and highest decade (``edge_slopes``; clipped to 0-2 for independent
   components, 0-4 with pairs). No wave-number lies below 2 pi n_L, so the fit is flat below
   n_L (every atom is flat below its lowest pole: G(0) <= 4 G(n_L)) and its variance is
   bounded; above the highest wave-number every component falls as n^-2 (pairs as n^-4).
   For a spectrum that keeps rising below n_L (a power law) the rule leaves out the power
   there: measured over 48 courses, the fitted mean square detrended over the course length
   was 4 % below the expected value of the true n^-2 law and 36 % below that of n^-3 (well
   inside one course's own scatter of that statistic, whose relative standard deviation is
   0.5-1). The band is kept on the terrain (``terrain.band``) and in its terrain file; a
   roughness of it should be taken over that band or detrended
   (``terrain_roughness(..., band=...)`` / ``detrend_length=``), which agrees with the same
   statistic of the data within its statistical error (tests/test_profile_fit.py).
4. The fit error reported is the rms relative difference between the fit and the measured
   PSD over the band, next to the scatter Welch's estimate has by itself: a fit error close
   to the scatter means the fit is as good as the data allow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._errors import InvalidParameterError
from ._exponential import ExponentialTerrain
from ._iso8608 import ISO_CLASSES, N0, iso_class_of
from ._spectral_fit import atom_psd, components_from_atoms

EXACT_BINS = 64
"""Welch bins below this index are fitted by their exact expected value (:func:`_welch_response`);
above it the window's leakage and the detrend change a bin by well under 1 %."""
EDGE_SPAN = 10.0
"""The edge slope is the fit's power-law slope over [n1, min(n2, n1 x EDGE_SPAN)] (a decade)."""
MAX_EDGE_SLOPE = 4.0
"""Largest edge slope continued below the band (the steepest the atoms follow); 2 without pairs."""
EXTENSION_PER_DECADE = 8
"""Pseudo-observations per decade below the band."""


class ProfileFit(NamedTuple):
    """A terrain model fitted to a measured profile, with what it was fitted to.

    Attributes:
        terrain: the fitted :class:`~trackride_jax.ExponentialTerrain`.
        n: Welch frequencies [cycles/m]; measured_psd: G(n) [m^3] there.
        band: (n1, n2) [cycles/m] the fit follows.
        fit_error: rms relative error of the fit against the measured PSD over the band.
        scatter: the relative standard deviation of Welch's estimate by itself.
        gd_n0: the fitted G(n0 = 0.1 cycles/m) [m^3] and iso_class: its ISO 8608 class.
        spacing: sample spacing [m]; length: profile length [m].
        edge_slopes: (w_below, w_above), the power-law slopes of the fit over the band's lowest
            and highest decade, continued outside it (module docstring, step 3);
            flat_below: n_L [cycles/m] (1 / the profile's length), below which the fit is flat.
        warnings: sentences flagging a doubtful fit (no trailing period): a G(n0) above the
            top of class H in :data:`~trackride_jax.ISO_CLASSES` (double its geometric mean,
            2 x 262 144e-6 m^3), rougher than the roughest ISO 8608 class, as when elevations in
            mm are read as metres (which scales G by 1e6). ``iso_class`` still reads "H" there.
    """

    terrain: ExponentialTerrain
    n: np.ndarray
    measured_psd: np.ndarray
    band: tuple
    fit_error: float
    scatter: float
    gd_n0: float
    iso_class: str
    spacing: float
    length: float
    edge_slopes: tuple = (math.nan, math.nan)
    flat_below: float = math.nan
    warnings: tuple = ()

    def plot(self, title: str = ""):
        """Measured and fitted PSD (log-log) with the ISO 8608 class limits (w = 2); a Figure."""
        from ..plotting._figures import plot_profile_fit

        return plot_profile_fit(self, title)


def _uniform(distance, elevation):
    s = np.asarray(distance, dtype=float)
    h = np.asarray(elevation, dtype=float)
    if s.ndim != 1 or h.shape != s.shape:
        raise InvalidParameterError(f"distance and elevation must be 1-D of the same length, got shapes "
                                    f"{s.shape} and {h.shape}")
    if s.size < 256:
        raise InvalidParameterError(f"the profile needs at least 256 samples for a spectrum, got {s.size}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(h))):
        raise InvalidParameterError("distance and elevation must be finite (no missing values) [m]")
    ds = np.diff(s)
    dx = float(np.mean(ds))
    if not dx > 0 or np.max(np.abs(ds - dx)) > 1e-6 * dx:
        raise InvalidParameterError(f"distance must be increasing with uniform spacing [m] (spacing varies "
                                    f"from {ds.min():.6g} to {ds.max():.6g} m); resample the profile first")
    return s, h, dx


def _welch_response(n, nperseg, dx, a, pairs):
    """E[Welch estimate] [m^3] of every atom at Welch bins n [cycles/m]: (len(n), atoms), as :func:`atom_psd`.

    A segment x (length N, spacing dx) is detrended by a least-squares line (a projection P)
    and windowed (periodic Hann w), so the bin at n = k / (N dx) is
    E|X_k|^2 = u^H R u with u = P (w e^{-2 pi i k t / N}) and R the Toeplitz correlation of the
    samples: sum over lags l of R(l dx) sum_t conj(u_t) u_{t + l} (the inner sum by FFT), times
    2 dx / sum w^2 (one-sided density, ``scipy.signal.welch``). Exact for the sampled profile:
    it holds the leakage of the window, the power the detrend removes and the aliasing.
    """
    n = np.asarray(n, dtype=float)
    k = np.rint(n * nperseg * dx).astype(int)
    t = np.arange(nperseg)
    w = np.hanning(nperseg + 1)[:-1]  # scipy's periodic Hann (get_window("hann", N))
    v = w[:, None] * np.exp(-2j * np.pi * np.outer(t, k) / nperseg)
    b = np.c_[np.ones(nperseg), t - 0.5 * (nperseg - 1)]
    u = v - b @ np.linalg.lstsq(b, v, rcond=None)[0]  # the detrend is a projection: P (w e^{-i omega t})
    spec = np.fft.fft(u, 2 * nperseg, axis=0)
    r = np.fft.ifft(np.abs(spec) ** 2, axis=0)[:nperseg].real  # sum_t conj(u_t) u_{t + lag}
    r[1:] *= 2.0  # lags of both signs (R is even)
    lag = t * dx
    corr = np.exp(-np.outer(lag, a))  # unit Lorentzians: R = exp(-a |lag|)
    if pairs:
        ai, aj = a[:-1], a[1:]
        d, s = aj - ai, ai + aj
        corr = np.hstack([corr, corr[:, :-1] / (2 * ai * d * s) - corr[:, 1:] / (2 * aj * d * s)])
    return 2.0 * dx / np.sum(w**2) * (r.T @ corr)


def _sampled_atom_psd(n, dx, a, pairs):
    """One-sided PSD [m^3] of every atom *sampled* at spacing dx, at n [cycles/m]: (len(n), atoms).

    The samples of exp(-a |s|) have the one-sided PSD 2 dx (1 - r^2) / (1 - 2 r cos(2 pi n dx) + r^2),
    r = exp(-a dx): the continuous 4 a / (a^2 + (2 pi n)^2) plus every alias folded back from above the
    Nyquist frequency (a profile sampled without an anti-alias filter). Pairs as in ``atom_psd``, from
    their two exponential components.
    """
    r = np.exp(-np.asarray(a, dtype=float) * dx)[None, :]
    cos = np.cos(2 * np.pi * np.asarray(n, dtype=float) * dx)[:, None]
    unit = 2 * dx * (1 - r**2) / (1 - 2 * r * cos + r**2)
    if not pairs:
        return unit
    ai, aj = a[:-1], a[1:]
    d, s = aj - ai, ai + aj
    return np.hstack([unit, unit[:, :-1] / (2 * ai * d * s) - unit[:, 1:] / (2 * aj * d * s)])


def _fit_atoms(nb, gb, weight, basis, a, pairs):
    """Atom weights x >= 0 of the reweighted NNLS fit of the atoms ``basis`` (rows: bins) to the bins (nb, gb)."""
    from scipy.optimize import nnls

    # relative least squares, reweighted by the previous fit: dividing by the noisy measured
    # PSD itself biases the fit low (E[1 / G_measured] > 1 / E[G_measured]); dividing by the
    # fit does not
    ref = gb
    x = np.zeros(basis.shape[1])
    for _ in range(4):
        m = basis / ref[:, None] * weight[:, None]
        scale = np.max(m, axis=0)
        x, _ = nnls(m / scale, gb / ref * weight, maxiter=100 * basis.shape[1])
        x = x / scale
        if not np.any(x > 0):
            break
        ref = basis @ x
    return x


def _local_slope(n_lo, n_hi, a, x, pairs):
    """-d log G / d log n of the atom combination x, least squares over [n_lo, n_hi] [cycles/m]."""
    n = np.geomspace(n_lo, n_hi, 16)
    g = atom_psd(n, a, pairs) @ x
    return float(-np.polyfit(np.log(n), np.log(g), 1)[0])


def _fit_extended(n, g, sel, nperseg, dx, n1, n2, n_flat, per_decade, pairs):
    """The fit of the module docstring, step 3 (constrained outside the band): (c, a, Q, fit error, edge slopes)."""
    nb, gb = n[sel], g[sel]
    a = 2 * np.pi * np.geomspace(n_flat, n2 * math.sqrt(10.0),
                                 int(math.ceil((math.log10(n2 / n_flat) + 0.5) * per_decade)) + 1)
    basis = _sampled_atom_psd(nb, dx, a, pairs)
    low = np.rint(nb * nperseg * dx) < EXACT_BINS  # the lowest bins: the expected Welch estimate itself
    if np.any(low):
        basis[low] = _welch_response(nb[low], nperseg, dx, a, pairs)
    bin_width = 1.0 / (nperseg * dx)
    weight = 1.0 / np.sqrt(nb)  # every decade counts the same (bins are uniform in n)
    x = _fit_atoms(nb, gb, weight, basis, a, pairs)
    top = MAX_EDGE_SLOPE if pairs else 2.0
    slopes = (float(np.clip(_local_slope(n1, min(n2, n1 * EDGE_SPAN), a, x, pairs), 0.0, top)),
              float(np.clip(_local_slope(max(n1, n2 / EDGE_SPAN), n2, a, x, pairs), 0.0, top)))
    if np.any(x > 0):
        # pseudo-observations outside the band, as many per decade as the band's bins weigh, on the
        # edge slopes: G(n1) (n / n1)^-w_below from n_L to n1, G(n2) (n / n2)^-w_above from n2 to the top pole
        g1, g2 = atom_psd(np.array([n1, n2]), a, pairs) @ x
        lo = np.geomspace(n_flat, n1, max(2, int(math.ceil(EXTENSION_PER_DECADE * math.log10(n1 / n_flat)))) + 1)[:-1]
        hi = np.geomspace(n2, a[-1] / (2 * np.pi), int(math.ceil(EXTENSION_PER_DECADE / 2)) + 1)[1:]
        if n_flat >= n1:
            lo = lo[:0]
        ne = np.r_[lo, hi]
        ge = np.r_[g1 * (lo / n1) ** -slopes[0], g2 * (hi / n2) ** -slopes[1]]
        we = np.full(ne.size, math.sqrt(math.log(10.0) / (bin_width * EXTENSION_PER_DECADE)))
        x = _fit_atoms(np.r_[ne, nb], np.r_[ge, gb], np.r_[we, weight], np.vstack([atom_psd(ne, a, pairs), basis]),
                       a, pairs)
    fitted = basis @ x
    c, a_kept, q = components_from_atoms(x, a, pairs)
    return c, a_kept, q, float(np.sqrt(np.mean((fitted / gb - 1.0) ** 2))), slopes


def fit_profile(distance, elevation, band=None, segment_length=None, per_decade=4, steep=None) -> ProfileFit:
    """Fit a terrain model to a measured elevation profile (module docstring).

    Args:
        distance: distances s [m], uniformly spaced, increasing.
        elevation: elevations h [m] at those distances.
        band: (n1, n2) [cycles/m] to fit; default from the second Welch bin to a quarter of
            the Nyquist frequency 1 / (2 ds): closer to it, power folded back from shorter
            wavelengths (aliasing of a profile sampled without an anti-alias filter) inflates
            the estimate (by (n / (2 n_Nyquist - n))^2 for an n^-2 spectrum: 2 % at a quarter,
            44 % at 80 %).
        segment_length: Welch segment length [m]; default 1/8 of the profile (a power of two
            of samples).
        per_decade: wave-numbers per decade of the fitted components.
        steep: True to allow slopes steeper than n^-2 (signed, correlated components), False
            for independent first-order components only, None (default) to choose by the fit
            error (module docstring).

    Returns:
        :class:`ProfileFit`; its terrain carries ``band`` (n1, n2).
    """
    from scipy.signal import welch

    s, h, dx = _uniform(distance, elevation)
    if segment_length is None:
        nperseg = 1 << int(math.floor(math.log2(s.size / 8)))
    else:
        nperseg = int(round(float(segment_length) / dx))
        if not 16 <= nperseg <= s.size:
            raise InvalidParameterError(f"segment_length must hold 16 samples to the whole profile "
                                        f"({16 * dx:g}-{s.size * dx:g} m), got {segment_length!r}")
    n, g = welch(h, fs=1.0 / dx, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend="linear")
    if band is None:
        band = (float(n[2]), 0.25 * 0.5 / dx)
    n1, n2 = (float(b) for b in band)
    if not (n[1] <= n1 < n2 <= 0.5 / dx):
        raise InvalidParameterError(f"band must be (n1, n2) cycles/m inside the measured range "
                                    f"{n[1]:.4g}-{0.5 / dx:.4g}, got {band!r}")
    sel = (n >= n1) & (n <= n2) & (g > 0)
    if np.count_nonzero(sel) < 8:
        raise InvalidParameterError(f"band {band!r} holds fewer than 8 Welch bins; widen it or shorten the segments")
    length = s.size * dx  # the longest wavelength the profile holds [m]
    n_flat = min(n1, 1.0 / length)
    if steep is None:
        fits = [_fit_extended(n, g, sel, nperseg, dx, n1, n2, n_flat, per_decade, pairs) for pairs in (False, True)]
        best = fits[1] if fits[1][3] < 0.9 * fits[0][3] else fits[0]
    else:
        best = _fit_extended(n, g, sel, nperseg, dx, n1, n2, n_flat, per_decade, bool(steep))
    c, a_kept, q, fit_error, slopes = best
    if c.size == 0:
        raise InvalidParameterError("the profile's spectrum could not be fitted (no positive component)")
    terrain = ExponentialTerrain(c, a_kept, q, band=(n1, n2))
    segments = 1 + 2 * (s.size - nperseg) // nperseg  # with 50 % overlap
    scatter = 1.0 / math.sqrt(max(1.0, 0.9 * segments))  # Hann, 50 % overlap: ~0.9 effective per segment
    gd = float(terrain.spatial_psd(N0)[0])
    warnings = []
    h_upper = 2.0 * ISO_CLASSES["H"]
    if gd >= h_upper:
        warnings.append(f"G(n0 = {N0:g} cycles/m) = {gd:.4g} m^3 is above ISO 8608 class H (upper limit {h_upper:.4g} "
                        f"m^3, {gd / h_upper:.3g} times it): are the elevations in another unit than metres "
                        f"(mm read as m scales G by 1e6)?")
    return ProfileFit(terrain, n, g, (n1, n2), fit_error, scatter, gd, iso_class_of(gd), dx, float(s[-1] - s[0]),
                      slopes, n_flat, tuple(warnings))


def iso_class_lines(n):
    """G_d(n) [m^3] of the ISO 8608 class limits (w = 2) at n [cycles/m]: {"A/B": ..., ...}."""
    names = list(ISO_CLASSES)
    return {f"{names[i]}/{names[i + 1]}": 2 * ISO_CLASSES[names[i]] * (np.asarray(n) / N0) ** -2.0
            for i in range(len(names) - 1)}
