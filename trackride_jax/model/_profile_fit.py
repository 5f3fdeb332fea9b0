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
   otherwise). First-order atoms alone (independent components, c_k >= 0) follow slopes
   0 <= w <= 2; with second-order atoms (signed, correlated components with a noise-intensity
   matrix) slopes up to 4. By default (``steep=None``) both are fitted and the second is kept
   only when it lowers the fit error by more than 10 %: a spectrum that is n^-2 or flatter
   keeps the simpler, independent model.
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
from ._spectral_fit import atom_psd, component_psd, components_from_atoms, pole_grid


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


def _fit_atoms(nb, gb, weight, a, pairs):
    """(c, a, Q, rms relative error) of the reweighted NNLS fit of atoms on poles a to the bins (nb, gb)."""
    from scipy.optimize import nnls

    basis = atom_psd(nb, a, pairs)
    # relative least squares, reweighted by the previous fit: dividing by the noisy measured
    # PSD itself biases the fit low (E[1 / G_measured] > 1 / E[G_measured]); dividing by the
    # fit does not
    ref = gb
    for _ in range(4):
        m = basis / ref[:, None] * weight[:, None]
        scale = np.max(m, axis=0)
        x, _ = nnls(m / scale, gb / ref * weight, maxiter=100 * basis.shape[1])
        x = x / scale
        if not np.any(x > 0):
            break
        ref = basis @ x
    c, a_kept, q = components_from_atoms(x, a, pairs)
    fitted = component_psd(nb, c, a_kept)
    return c, a_kept, q, float(np.sqrt(np.mean((fitted / gb - 1.0) ** 2)))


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
        :class:`ProfileFit`.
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
    nb, gb = n[sel], g[sel]
    a = pole_grid(n1, n2, int(math.ceil((math.log10(n2 / n1) + 2.0) * per_decade)) + 1)
    weight = 1.0 / np.sqrt(nb)  # every decade counts the same (bins are uniform in n)
    if steep is None:
        fits = [_fit_atoms(nb, gb, weight, a, False), _fit_atoms(nb, gb, weight, a, True)]
        best = fits[1] if fits[1][3] < 0.9 * fits[0][3] else fits[0]
    else:
        best = _fit_atoms(nb, gb, weight, a, bool(steep))
    c, a_kept, q, fit_error = best
    if c.size == 0:
        raise InvalidParameterError("the profile's spectrum could not be fitted (no positive component)")
    terrain = ExponentialTerrain(c, a_kept, q)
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
                      tuple(warnings))


def iso_class_lines(n):
    """G_d(n) [m^3] of the ISO 8608 class limits (w = 2) at n [cycles/m]: {"A/B": ..., ...}."""
    names = list(ISO_CLASSES)
    return {f"{names[i]}/{names[i + 1]}": 2 * ISO_CLASSES[names[i]] * (np.asarray(n) / N0) ** -2.0
            for i in range(len(names) - 1)}
