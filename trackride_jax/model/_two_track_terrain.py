"""Two-track terrain: the profiles under the left and right tracks, from one track's model and a coherence.

Both tracks are homogeneous Gaussian profiles z_L(s), z_R(s) [m] with the same one-sided PSD
G(Omega) (that of a single-track terrain model) and a real cross-spectrum
S_LR(Omega) = rho(Omega) G(Omega), rho the coherence function of the track gauge B [m]
(zero phase: the surface is statistically the same seen from either track). Then the mean
and difference profiles

    z_m = (z_L + z_R) / 2,     z_d = (z_L - z_R) / 2

are uncorrelated at every wave-number (S_md = (S_LL - S_RR + S_RL - S_LR) / 4 = 0) with PSDs

    G_m = G (1 + rho) / 2,     G_d = G (1 - rho) / 2,

so the two tracks are two *independent* single profiles: z_L = z_m + z_d, z_R = z_m - z_d.
Each is a terrain model of its own (:meth:`TwoTrackTerrain.mean_terrain`,
:meth:`TwoTrackTerrain.difference_terrain`): exponential components, exact with every
covariance method. Every contact reads z_m with gain +1 and z_d with gain +1 (left) or -1
(right), at its own lag (``model._two_track``).

Coherence models (rho over Omega [rad/m] at gauge B [m]):

* :class:`IdenticalTracks`: rho = 1 (z_d = 0; a 2+N model's assumption);
* :class:`IndependentTracks`: rho = 0 (G_m = G_d = G / 2);
* :class:`IsotropicCoherence`: the surface is a homogeneous isotropic random field whose
  section along a line has G = Phi0 Omega^-w. Dodds & Robson (J. Sound Vib. 31(2), 1973) and
  Kamash & Robson (J. Sound Vib. 57(1), 1978) give for two parallel lines B apart
  rho(Omega) = 2 (Omega B / 2)^nu K_nu(Omega B) / Gamma(nu), nu = w / 2 (K_nu the modified
  Bessel function of the second kind); for w = 2, rho = Omega B K_1(Omega B);
* :class:`AmmonBormannCoherence`: rho(Omega) = [1 + (Omega B^a / Omega_p)^w]^(-p), with the
  parameters given by the user (the form used by Ammon and by Bormann for measured roads; no
  per-class parameter table is built in, docs/two_track.md).

Identical and independent tracks are exact transformations of the single track's components
(no fit). The other models multiply G by a function of Omega B that is not a sum of
Lorentzians, so G_m and G_d are fitted by non-negative spectral atoms exactly as
:class:`~trackride_jax.ISO8608Terrain` fits its spectrum (``model._iso8608``), to the single
track's spectrum (its components' PSD) times (1 +- rho) / 2, and the largest relative PSD error
over the band is reported (``fit_errors``). The default band is the single track's own with its
upper end raised to at least ``FIT_UPPER_MIN`` = 100 cycles/m: the fits' atoms are free beyond
their band (steeper ones fall as Omega^-4), so a band that ended at the single track's 3 cycles/m
lost G_m + G_d = G above it (to 1 % of G at 100 cycles/m), which a wheel's response at low speed
reads (wheel loads 13 % and accelerations 45 % low at 0.5 m/s on ISO class D, 1.5 % at 10 m/s,
against the frequency-domain integral with the true coherence); to 100 cycles/m those agree to
0.05 % (tests/test_two_track.py). Above 100 cycles/m the fits extend as every fitted terrain
does. The atoms are low-pass, so a G_d that rises with Omega over the band (a single track that
is flat at long wavelengths, such as the first-order terrain, whose G_d grows as Omega^2 there)
cannot be fitted: the model refuses it
(``tolerance``) rather than return a worse fit. The fit is made for the single terrain's
spectrum *shape* when the model is built; a change of the single terrain's scale (its
variance, e.g. ISO 8608 G_d(n0) or sigma2) scales the components exactly (and is
differentiable), a change of its shape needs a new model.
"""

from __future__ import annotations

import abc
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete
from ._exponential import ExponentialTerrain
from ._iso8608 import DEFAULT_BAND, DEFAULT_TOLERANCE, fit_exponential_components
from ._spectral_fit import component_psd
from ._terrain import TerrainModel, check_terrain_model

# -- coherence models ------------------------------------------------------------------------------

class Coherence(abc.ABC):
    """A real coherence function rho(Omega B) of the two tracks (the cross-spectrum over the PSD)."""

    #: True where rho is 1 everywhere or 0 everywhere (the mean and difference profiles are then exact scalings).
    exact: bool = False

    @abc.abstractmethod
    def __call__(self, omega, gauge) -> np.ndarray:
        """rho at wave-numbers ``omega`` [rad/m] (numpy array) for a gauge B [m] (dimensionless, in [-1, 1])."""

    def key(self):
        """A hashable description (fit cache key, PyTree aux data)."""
        return (type(self).__name__,)

    def __eq__(self, other):
        return isinstance(other, Coherence) and self.key() == other.key()

    def __hash__(self):
        return hash(self.key())


class IdenticalTracks(Coherence):
    """rho = 1: both tracks read the same profile (the 2+N model's input)."""

    exact = True

    def __call__(self, omega, gauge):
        return np.ones_like(np.asarray(omega, dtype=float))


class IndependentTracks(Coherence):
    """rho = 0: the two profiles are independent (with the same PSD)."""

    exact = True

    def __call__(self, omega, gauge):
        return np.zeros_like(np.asarray(omega, dtype=float))


class IsotropicCoherence(Coherence):
    """Homogeneous isotropic surface with line spectrum G ~ Omega^-w (Dodds & Robson 1973; Kamash & Robson 1978).

    rho(Omega) = 2 (u / 2)^nu K_nu(u) / Gamma(nu), u = Omega B, nu = w / 2 (module docstring);
    rho(0) = 1, rho falls to 0.35 at u = 2.3 (w = 2) and is negligible above u = 10.

    Args:
        waviness: w (dimensionless, > 0): the slope of the single track's spectrum, for which the
            formula is exact. None: take it from the single-track terrain (an ISO 8608 terrain's
            single slope).
    """

    def __init__(self, waviness=None):
        if waviness is not None:
            w = float(waviness)
            if not (np.isfinite(w) and w > 0):
                raise InvalidParameterError(f"waviness must be positive and finite, got {waviness!r}")
            waviness = w
        self.waviness = waviness

    def __call__(self, omega, gauge):
        from scipy.special import gamma, kv

        if self.waviness is None:
            raise InvalidParameterError("IsotropicCoherence: waviness is not set (give it, or build the two-track "
                                        "terrain from an ISO 8608 terrain, whose slope it takes)")
        nu = 0.5 * self.waviness
        u = np.abs(np.asarray(omega, dtype=float)) * float(gauge)
        tiny = u < 1e-8
        safe = np.where(tiny, 1.0, u)
        with np.errstate(under="ignore"):
            rho = 2.0 * (0.5 * safe) ** nu * kv(nu, safe) / gamma(nu)
        return np.where(tiny, 1.0, np.where(np.isfinite(rho), rho, 0.0))

    def key(self):
        return ("IsotropicCoherence", self.waviness)


class AmmonBormannCoherence(Coherence):
    """rho(Omega) = [1 + (Omega B^a / Omega_p)^w]^(-p) with user-given parameters.

    Args:
        omega_p: corner Omega_p [rad/m m^a] (> 0).
        p: exponent p (> 0).
        w: exponent w (> 0; usually the waviness of the single track's spectrum).
        a: exponent a of the gauge (default 1).
    """

    def __init__(self, omega_p, p, w, a=1.0):
        values = {"omega_p": omega_p, "p": p, "w": w, "a": a}
        for name, value in values.items():
            v = float(value)
            if not (np.isfinite(v) and v > 0):
                raise InvalidParameterError(f"{name} must be positive and finite, got {value!r}")
            values[name] = v
        self.omega_p, self.p, self.w, self.a = values["omega_p"], values["p"], values["w"], values["a"]

    def __call__(self, omega, gauge):
        om = np.abs(np.asarray(omega, dtype=float))
        return (1.0 + (om * float(gauge) ** self.a / self.omega_p) ** self.w) ** (-self.p)

    def key(self):
        return ("AmmonBormannCoherence", self.omega_p, self.p, self.w, self.a)


COHERENCE_MODELS = {"identical": IdenticalTracks, "independent": IndependentTracks, "isotropic": IsotropicCoherence,
                    "ammon_bormann": AmmonBormannCoherence}
"""Coherence models by the name a terrain file gives (``[coherence] model = "..."``)."""


INPUT_SPECTRA = ("fitted", "true")
"""What :meth:`TwoTrackTerrain.input_psds` returns: the fitted spectra of the mean and difference
profiles (those the variances use), or the true ones (the single track's PSD and the coherence model)."""


# -- a terrain scaled by a constant factor ---------------------------------------------------------

@jax.tree_util.register_pytree_node_class
class ScaledTerrain(TerrainModel):
    """``factor`` x a terrain model's spectrum (factor >= 0, a PyTree leaf): components c_k factor,
    the same a_k; the noise intensity and shaping filter scaled to match."""

    def __init__(self, terrain, factor):
        check_terrain_model(terrain)
        object.__setattr__(self, "terrain", terrain)
        object.__setattr__(self, "factor", jnp.asarray(factor, dtype=jnp.float64))

    def __setattr__(self, name, value):
        raise AttributeError("ScaledTerrain is immutable")

    @property
    def parameters(self):
        return getattr(self.terrain, "parameters", {})

    def exponential_components(self):
        c, a = self.terrain.exponential_components()
        return c * self.factor, a

    def noise_intensity(self):
        q = self.terrain.noise_intensity()
        return None if q is None else q * self.factor

    def shaping_filter(self):
        filt = self.terrain.shaping_filter()
        if filt is None:
            return None
        a_m, b_m, c_m = filt
        return a_m, b_m * math.sqrt(float(self.factor)), c_m

    def tree_flatten(self):
        return (self.terrain, self.factor), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        object.__setattr__(obj, "terrain", children[0])
        object.__setattr__(obj, "factor", children[1])
        return obj

    def __repr__(self):
        f = f"{float(self.factor):g}" if is_concrete(self.factor) else "<traced>"
        return f"ScaledTerrain({self.terrain!r}, factor={f})"


# -- the two-track terrain -------------------------------------------------------------------------

def single_track_psd(terrain, n) -> np.ndarray:
    """One-sided spatial PSD G(n) [m^3] of a concrete terrain model at n [cycles/m], from its components."""
    c, a = (np.asarray(x) for x in terrain.exponential_components())
    return np.real(component_psd(n, c, a))


FIT_UPPER_MIN = 100.0
"""The least upper end [cycles/m] of a fitted coherence's default band (a wavelength of 1 cm)."""


def _band_of(terrain, band):
    """The band of the fits: ``band`` as given, else the single terrain's own band (or ``DEFAULT_BAND``)
    with its upper end raised to at least ``FIT_UPPER_MIN`` (module docstring)."""
    if band is not None:
        from ._terrain import check_band
        return check_band(band)
    own = getattr(terrain, "band", None)
    n1, n2 = tuple(float(b) for b in own) if own is not None else DEFAULT_BAND
    return n1, max(n2, FIT_UPPER_MIN)


_FITS = {}


def _fit(target, band, tolerance, what):
    """(c, a, Q or None, error): independent Lorentzians where they reach ``tolerance``, else with pairs
    (slopes steeper than Omega^-2); InvalidParameterError naming ``what`` when neither does."""
    try:
        return fit_exponential_components(band, target, tolerance, steep=False)
    except InvalidParameterError:
        pass
    try:
        return fit_exponential_components(band, target, tolerance, steep=True)
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"tolerance: the {what} profile's spectrum cannot be fitted to {tolerance:g} over "
                                    f"{band[0]:g}-{band[1]:g} cycles/m by non-negative exponential components ({exc}); "
                                    f"a spectrum that rises with the wave-number over the band cannot be followed by "
                                    f"them") from None


@jax.tree_util.register_pytree_node_class
class TwoTrackTerrain:
    """Left and right track profiles from a single-track terrain model and a coherence (module docstring).

    Args:
        terrain: the single-track terrain model (both tracks have its PSD); a PyTree leaf.
        coherence: a :class:`Coherence` or its name (``"identical"``, ``"independent"``,
            ``"isotropic"``; ``"isotropic"`` takes an ISO 8608 terrain's slope).
        gauge: track gauge B [m] (> 0), the distance between the track centre lines; the
            vehicle's ``gauge`` should be the same.
        band: (n1, n2) [cycles/m] of the fit (fitted coherences only); None: the single
            terrain's ``band`` (or ``DEFAULT_BAND``) with its upper end raised to at least
            ``FIT_UPPER_MIN`` = 100 cycles/m (module docstring).
        tolerance: largest relative PSD error of the fits accepted over that band (default 0.5 %).

    Attributes:
        fit_errors: (mean, difference) largest relative PSD errors of the fits over the band
            (0.0 for the exact models).
        fit_band: the band of the fits [cycles/m] (None for the exact models).
    """

    def __init__(self, terrain, coherence="isotropic", gauge=2.7, band=None, tolerance=DEFAULT_TOLERANCE):
        check_terrain_model(terrain)
        if isinstance(coherence, str):
            if coherence not in ("identical", "independent", "isotropic"):
                raise InvalidParameterError(f"coherence: unknown model {coherence!r}; valid names are "
                                            f"['identical', 'independent', 'isotropic'] or a Coherence object")
            coherence = COHERENCE_MODELS[coherence]()
        if not isinstance(coherence, Coherence):
            raise InvalidParameterError(f"coherence must be a Coherence or its name, got {type(coherence).__name__}")
        if isinstance(coherence, IsotropicCoherence) and coherence.waviness is None:
            w = getattr(terrain, "waviness", None)
            if w is None or isinstance(w, tuple):
                raise InvalidParameterError(f"coherence: the isotropic model needs the single track's slope w; "
                                            f"{type(terrain).__name__} has none (give IsotropicCoherence(waviness=w))")
            coherence = IsotropicCoherence(w)
        g = float(gauge)
        if not (np.isfinite(g) and g > 0):
            raise InvalidParameterError(f"gauge must be positive and finite [m], got {format_value(gauge)}")
        tol = float(tolerance)
        if not (0 < tol < 1):
            raise InvalidParameterError(f"tolerance must lie in (0, 1), got {tolerance!r}")
        fitted = None
        if not coherence.exact:
            if not is_concrete(terrain):
                raise InvalidParameterError("TwoTrackTerrain with a fitted coherence needs a concrete terrain "
                                            "(build it outside jit)")
            fitted = _fitted_parts(terrain, coherence, g, _band_of(terrain, band), tol)
        object.__setattr__(self, "terrain", terrain)
        object.__setattr__(self, "_aux", (coherence, g, fitted))

    def __setattr__(self, name, value):
        raise AttributeError("TwoTrackTerrain is immutable; build a new one")

    @property
    def coherence(self) -> Coherence:
        """The coherence model."""
        return self._aux[0]

    @property
    def gauge(self) -> float:
        """Track gauge B [m]."""
        return self._aux[1]

    @property
    def fit_errors(self) -> tuple[float, float]:
        """The largest relative PSD errors of the fits over :attr:`fit_band`, (mean, difference) (0 when exact)."""
        fitted = self._aux[2]
        return (0.0, 0.0) if fitted is None else (fitted["error_m"], fitted["error_d"])

    @property
    def fit_band(self):
        """(n1, n2) [cycles/m] over which G_m and G_d are fitted, or None (exact models)."""
        fitted = self._aux[2]
        return None if fitted is None else fitted["band"]

    def _scale(self):
        """The single terrain's variance over its variance when the fit was made (1 at that terrain)."""
        return self.terrain.variance / self._aux[2]["variance"]

    def mean_terrain(self) -> TerrainModel:
        """The mean profile z_m = (z_L + z_R) / 2 as a terrain model (PSD G (1 + rho) / 2)."""
        coherence, _, fitted = self._aux
        if isinstance(coherence, IdenticalTracks):
            return self.terrain
        if isinstance(coherence, IndependentTracks):
            return ScaledTerrain(self.terrain, 0.5)
        return _fitted_terrain(fitted["mean"], self._scale())

    def difference_terrain(self):
        """The difference profile z_d = (z_L - z_R) / 2 as a terrain model (PSD G (1 - rho) / 2), or None
        for identical tracks (z_d = 0)."""
        coherence, _, fitted = self._aux
        if isinstance(coherence, IdenticalTracks):
            return None
        if isinstance(coherence, IndependentTracks):
            return ScaledTerrain(self.terrain, 0.5)
        return _fitted_terrain(fitted["difference"], self._scale())

    def coherence_at(self, omega) -> np.ndarray:
        """The true coherence rho at wave-numbers ``omega`` [rad/m] (not the fit)."""
        return self.coherence(omega, self.gauge)

    def input_psds(self, omega, speed, spectra: str = "fitted"):
        """(S_m, S_d): two-sided temporal PSDs [m^2 s/rad] of the mean and the difference profile at
        circular frequencies ``omega`` [rad/s] and speed V [m/s], each shaped like ``omega``.

        ``spectra="fitted"`` (default): the PSDs of :meth:`mean_terrain` and :meth:`difference_terrain`,
        the exponential components every variance of the package is computed from, so an output PSD
        built from them integrates to that variance (traceable). ``"true"``: the single track's PSD S
        with the coherence model itself, S (1 + rho) / 2 and S (1 - rho) / 2 at the wave-number
        omega / V (concrete values; within ``fit_errors`` of the fitted ones over ``fit_band``).
        Identical and independent tracks are exact scalings, so both give the same numbers there.
        """
        if spectra not in INPUT_SPECTRA:
            raise InvalidParameterError(f"spectra must be one of {list(INPUT_SPECTRA)}, got {spectra!r}")
        omega = jnp.asarray(omega, dtype=jnp.float64)
        if spectra == "true" and not self.coherence.exact:
            single = self.terrain.psd(omega, speed)
            rho = jnp.asarray(self.coherence_at(np.abs(np.asarray(omega)) / float(speed)))
            return single * (1.0 + rho) / 2.0, single * (1.0 - rho) / 2.0
        diff = self.difference_terrain()
        s_m = self.mean_terrain().psd(omega, speed)
        return s_m, jnp.zeros_like(s_m) if diff is None else diff.psd(omega, speed)

    def spatial_cross_spectrum(self, n) -> np.ndarray:
        """The target 2x2 one-sided spectral matrix [m^3] at n [cycles/m], shape (len(n), 2, 2):
        G [[1, rho], [rho, 1]] (single track's G, true rho; concrete values)."""
        n = np.atleast_1d(np.asarray(n, dtype=float))
        g = single_track_psd(self.terrain, n)
        rho = self.coherence_at(2 * np.pi * n)
        return g[:, None, None] * np.stack([np.stack([np.ones_like(rho), rho], -1),
                                            np.stack([rho, np.ones_like(rho)], -1)], -2)

    def tree_flatten(self):
        return (self.terrain,), self._aux

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        object.__setattr__(obj, "terrain", children[0])
        object.__setattr__(obj, "_aux", aux)
        return obj

    def __repr__(self):
        name = type(self.coherence).__name__
        return (f"TwoTrackTerrain({self.terrain!r}, coherence={name}, gauge={self.gauge:g} m, "
                f"fit errors {self.fit_errors[0]:.2g}/{self.fit_errors[1]:.2g})")


def _freeze(c, a, q):
    qq = None if q is None else tuple(tuple(float(x) for x in row) for row in np.asarray(q))
    return (tuple(float(x) for x in c), tuple(float(x) for x in a), qq)


def _fitted_terrain(frozen, scale) -> ExponentialTerrain:
    c, a, q = frozen
    c = jnp.asarray(c) * scale
    q = None if q is None else jnp.asarray(q) * scale
    return ExponentialTerrain.tree_unflatten(None, (c, jnp.asarray(a), q))


class _HashableDict(dict):
    def __hash__(self):
        return hash(tuple(sorted((k, v) for k, v in self.items())))


def _fitted_parts(terrain, coherence, gauge, band, tolerance):
    """The fits of G_m and G_d of a concrete single terrain (cached by its components, the coherence, B, band)."""
    c, a = (np.asarray(x) for x in terrain.exponential_components())
    key = (tuple(np.ravel(c).tolist()), tuple(np.ravel(a).tolist()), coherence.key(), gauge, band, tolerance)
    if key not in _FITS:
        g = lambda n: single_track_psd(terrain, n)  # noqa: E731
        rho = lambda n: coherence(2 * np.pi * np.asarray(n, dtype=float), gauge)  # noqa: E731
        c_m, a_m, q_m, err_m = _fit(lambda n: g(n) * (1.0 + rho(n)) / 2.0, band, tolerance, "mean")
        c_d, a_d, q_d, err_d = _fit(lambda n: g(n) * np.maximum(1.0 - rho(n), 0.0) / 2.0, band, tolerance,
                                    "difference")
        _FITS[key] = _HashableDict(mean=_freeze(c_m, a_m, q_m), difference=_freeze(c_d, a_d, q_d),
                                   error_m=float(err_m), error_d=float(err_d), band=band,
                                   variance=float(np.real(np.sum(c))))
    return _FITS[key]
