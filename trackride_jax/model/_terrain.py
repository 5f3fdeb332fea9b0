"""Terrain models: what a covariance method needs from a random profile, and the first-order one.

A terrain model describes a homogeneous, zero-mean Gaussian elevation profile h(s) [m] along
the track (s [m], distance). Every method of the package needs exactly one thing from it: the
profile's autocorrelation as a sum of exponentials in distance,

    R(ds) = E[h(s) h(s + ds)] = sum_k c_k exp(-a_k abs(ds)),     a_k > 0 [rad/m], c_k [m^2],

i.e. the profile is the sum of K first-order (Ornstein-Uhlenbeck) profiles, one per component.
That form is what keeps every result exact with the wheels' delays: the stationary response is
linear in R, so each covariance method solves the K unit components
(:meth:`TerrainModel.exponential_components`) and adds them with the weights c_k; the
frequency-domain check integrates the PSD :meth:`TerrainModel.psd`. Usually the components are
independent and every c_k >= 0. A spectrum steeper than n^-2 (ISO 8608 waviness w > 2) needs
components of both signs: they are then OU processes driven by *correlated* white noises,
dh_k/ds = -a_k h_k + W_k with E[W W^T] = Q delta, and the model gives the positive
semi-definite intensity matrix Q (:meth:`TerrainModel.noise_intensity`), with
c_k = sum_l Q_kl / (a_k + a_l); Q >= 0 is what proves the spectrum non-negative, and the
Monte-Carlo simulator draws the correlated components from it (independent ones: one profile
per component). A kink in the spectrum (ISO 8608 two-slope) needs *oscillatory* components:
complex a_k (Re a_k > 0) and c_k in conjugate pairs, from second-order filters with complex
poles; the correlation stays real, the covariance methods solve them in complex arithmetic and
keep the real part, and such a model gives its real shaping filter
(:meth:`TerrainModel.shaping_filter`), which proves its spectrum non-negative and drives the
Monte-Carlo simulator. Driven at speed V [m/s], component k is the time process
dh_k/dt = -a_k V h_k + W_k with two-sided PSD c_k / pi * a_k V / (omega^2 + (a_k V)^2)
[m^2 s/rad] (paper eqs. 5-6 for K = 1).

* :class:`Terrain` (paper eqs. 5-6) is the first model: one component, c_1 = sigma2,
  a_1 = alpha. ``formulation="paper"`` (eq. 12 as printed) is defined for it alone; a method
  that cannot handle a terrain model refuses it by name.
* A new terrain model is one class (one file): subclass :class:`TerrainModel`, register it as
  a JAX PyTree, and return its components. See docs/architecture.md for a worked example.
"""

from __future__ import annotations

import abc

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete, require_x64


class TerrainModel(abc.ABC):
    """Base of every terrain model: a random profile given by its exponential components.

    Subclasses are JAX PyTrees (so that a terrain can be built, replaced and differentiated
    inside ``jit``, ``vmap`` and ``grad``) and implement :meth:`exponential_components`.
    The number of components K must be static (a shape, not a value).
    """

    #: name -> unit of the model's parameters (the PyTree fields a sensitivity report lists).
    parameters: dict = {}

    @abc.abstractmethod
    def exponential_components(self) -> tuple[jax.Array, jax.Array]:
        """(c, a): component variances c_k [m^2] and wave-numbers a_k [rad/m], each of shape (K,).

        The profile's autocorrelation is sum_k c_k exp(-a_k abs(ds)) (module docstring). Real
        arrays with a_k > 0, or complex ones (oscillatory components: conjugate pairs with
        Re a_k > 0, and the model must give :meth:`shaping_filter`).
        """

    def noise_intensity(self):
        """Q [m^2 rad/m], (K, K): white-noise intensities of correlated components, or None.

        None (the default) means independent components, Q = diag(2 a_k c_k), which needs every
        c_k >= 0. A model with signed components returns a symmetric positive semi-definite Q
        with c_k = sum_l Q_kl / (a_k + a_l) (module docstring).
        """
        return None

    def shaping_filter(self):
        """(A [rad/m], B, C): a real shaping filter in distance, dz/ds = A z + B w, h = C z (w unit white
        noise), as numpy arrays, or None (the default) when the components themselves are the filter.

        Needed only by models with oscillatory (complex) components, whose OU form is not real: the
        Monte-Carlo simulator draws their profiles from it. Concrete values only.
        """
        return None

    @property
    def variance(self) -> jax.Array:
        """The profile's mean square over all wavelengths, var(h) = R(0) = sum_k c_k [m^2]."""
        return jnp.real(jnp.sum(self.exponential_components()[0]))  # conjugate pairs: a real sum

    def first_order(self):
        """(sigma2 [m^2], alpha [rad/m]) when the model has one component, else None.

        The methods defined for the first-order filter only (eq. 12 as printed, the augmented
        F of eq. 11) use it and refuse other models by name.
        """
        c, a = self.exponential_components()
        if jnp.shape(a) != (1,):
            return None
        return c[0], a[0]

    def psd(self, omega, speed) -> jax.Array:
        """Two-sided temporal PSD S_h(omega) [m^2 s/rad] at circular frequency omega [rad/s], speed V [m/s].

        sum_k c_k / pi * beta_k / (omega^2 + beta_k^2), beta_k = a_k V (eq. 5 for one component).
        """
        c, a = self.exponential_components()
        beta = a * speed
        omega = jnp.asarray(omega, dtype=jnp.float64)[..., None]
        return jnp.real(jnp.sum(c / jnp.pi * beta / (omega**2 + beta**2), axis=-1))  # conjugate pairs: real


def check_terrain_model(terrain, name: str = "terrain") -> None:
    """Raise :class:`InvalidParameterError` unless ``terrain`` is a terrain model with valid components.

    Types and shapes are always checked; values when concrete: every a_k > 0 and finite
    [rad/m], K >= 1, and either every c_k >= 0 and finite [m^2] (independent components) or,
    for a model with a noise-intensity matrix Q, Q symmetric positive semi-definite and the c_k
    equal to sum_l Q_kl / (a_k + a_l) (to 1e-8 of the largest).
    """
    if not isinstance(terrain, TerrainModel):
        raise InvalidParameterError(
            f"{name} must be a trackride_jax terrain model (Terrain or a TerrainModel subclass), "
            f"got {type(terrain).__name__}")
    if type(terrain) is Terrain:  # scalar fields, values checked when it was built: nothing to add (and no dispatch)
        return
    c, a = terrain.exponential_components()
    if jnp.ndim(c) != 1 or jnp.shape(c) != jnp.shape(a) or jnp.shape(a)[0] < 1:
        raise InvalidParameterError(
            f"{name}: {type(terrain).__name__}.exponential_components() must return two 1-D arrays of the same "
            f"length K >= 1 (variances [m^2], wave-numbers [rad/m]), got shapes {jnp.shape(c)} and {jnp.shape(a)}")
    q = terrain.noise_intensity()
    if q is not None and jnp.shape(q) != (jnp.shape(a)[0],) * 2:
        raise InvalidParameterError(f"{name}: {type(terrain).__name__}.noise_intensity() must be a (K, K) matrix "
                                    f"with K = {jnp.shape(a)[0]}, got shape {jnp.shape(q)}")
    if jnp.iscomplexobj(c) or jnp.iscomplexobj(a):
        _check_oscillatory(terrain, c, a, q, name)
        return
    if is_concrete(c, a) and (q is None or is_concrete(q)):
        c, a = np.asarray(c), np.asarray(a)
        if not np.all(np.isfinite(a) & (a > 0)):
            raise InvalidParameterError(f"{name}: component wave-numbers must be positive and finite [rad/m], "
                                        f"got {format_value(a)}")
        if q is None:
            if not np.all(np.isfinite(c) & (c >= 0)):
                raise InvalidParameterError(f"{name}: component variances must be non-negative and finite [m^2], "
                                            f"got {format_value(c)} (signed components need a noise-intensity "
                                            f"matrix: TerrainModel.noise_intensity)")
        else:
            check_noise_intensity(c, a, np.asarray(q), name)


def _check_oscillatory(terrain, c, a, q, name):
    """Oscillatory (complex) components: no Q, a shaping filter, conjugate pairs with Re a_k > 0.

    A non-negative spectrum cannot be read off complex components; it is guaranteed by the filter
    the model is built from (``shaping_filter``: the spectrum is |C (i Omega - A)^-1 B|^2 >= 0),
    which must exist. The components must then be closed under conjugation (a real correlation).
    """
    kind = type(terrain).__name__
    if q is not None:
        raise InvalidParameterError(f"{name}: {kind} has complex components and a noise-intensity matrix; "
                                    f"oscillatory components are defined by a real shaping filter instead")
    if not is_concrete(c, a):
        return
    if terrain.shaping_filter() is None:
        raise InvalidParameterError(f"{name}: {kind} has complex components but no shaping_filter(): its "
                                    f"spectrum cannot be shown to be non-negative")
    c, a = np.asarray(c, dtype=complex), np.asarray(a, dtype=complex)
    if not np.all(np.isfinite(c) & np.isfinite(a) & (a.real > 0)):
        raise InvalidParameterError(f"{name}: component wave-numbers must have a positive real part and be "
                                    f"finite [rad/m], got {format_value(a)}")
    order_a, order_c = np.lexsort((a.imag, a.real)), np.lexsort((-a.imag, a.real))
    if not (np.allclose(a[order_a], np.conj(a[order_c]), rtol=1e-12, atol=0)
            and np.allclose(c[order_a], np.conj(c[order_c]), rtol=1e-9, atol=1e-12 * np.max(np.abs(c)))):
        raise InvalidParameterError(f"{name}: {kind}'s complex components must come in conjugate pairs (a real "
                                    f"autocorrelation)")


def components_or_nan(terrain):
    """(c, a) of ``terrain`` with every c_k NaN unless the values are valid (see :func:`check_terrain_model`).

    The traced counterpart of the eager check: inside ``jit`` a negative variance, a wave-number
    <= 0 or a non-finite value cannot raise, so it turns every result computed from the
    components into NaN instead of a number that looks valid (a negative sigma2 would otherwise
    give rms 0, alpha <= 0 finite values). On valid values it multiplies by 1 (no number changes).
    """
    c, a = terrain.exponential_components()
    ok = jnp.all(jnp.isfinite(a) & (jnp.real(a) > 0)) & jnp.all(jnp.isfinite(c))
    if terrain.noise_intensity() is None and not jnp.iscomplexobj(c):  # independent components: each a variance
        ok = ok & jnp.all(c >= 0)
    else:  # correlated or oscillatory: their sum is the variance R(0) >= 0 (a negative scale of a valid shape fails)
        ok = ok & (jnp.real(jnp.sum(c)) >= 0)
    return c * jnp.where(ok, 1.0, jnp.nan), a


def check_band(band, optional: bool = False):
    """A spatial-frequency band (n1, n2) [cycles/m] as floats with 0 < n1 < n2 < inf; None passes
    where ``optional``. Anything else is a ValueError naming ``band`` and its value."""
    if band is None and optional:
        return None
    form = "None or (n1, n2)" if optional else "(n1, n2)"
    try:
        n1, n2 = (float(b) for b in band)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"band must be {form} [cycles/m], got {band!r}") from None
    if not (0 < n1 < n2 < np.inf):
        raise InvalidParameterError(f"band must be (n1, n2) cycles/m with 0 < n1 < n2 < inf, got {band!r}")
    return (n1, n2)


def check_noise_intensity(c, a, q, name="terrain"):
    """Raise unless Q [m^2 rad/m] is finite, symmetric positive semi-definite and gives the variances c [m^2]."""
    from ._spectral_fit import variances_from_intensity

    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(c)):
        raise InvalidParameterError(f"{name}: component variances and noise intensities must be finite, "
                                    f"got c = {format_value(c)}")
    scale = float(np.max(np.abs(q))) if q.size else 0.0
    if np.max(np.abs(q - q.T), initial=0.0) > 1e-12 * scale:
        raise InvalidParameterError(f"{name}: the noise-intensity matrix must be symmetric")
    eig = np.linalg.eigvalsh(0.5 * (q + q.T))
    if eig.size and eig.min() < -1e-10 * max(scale, 1e-300):
        raise InvalidParameterError(f"{name}: the noise-intensity matrix must be positive semi-definite (its "
                                    f"spectrum would be negative somewhere), smallest eigenvalue {eig.min():.3g}")
    expected = variances_from_intensity(a, q)
    if np.max(np.abs(c - expected)) > 1e-8 * max(float(np.max(np.abs(expected))), 1e-300):
        raise InvalidParameterError(f"{name}: component variances {format_value(c)} [m^2] do not match the noise "
                                    f"intensities (c_k = sum_l Q_kl / (a_k + a_l) = {format_value(expected)})")


def noise_intensity_matrix(terrain) -> np.ndarray:
    """Q [m^2 rad/m] (K, K) of a concrete terrain: the model's, or diag(2 a_k c_k) for independent components."""
    q = terrain.noise_intensity()
    if q is not None:
        return np.asarray(q, dtype=np.float64)
    c, a = (np.asarray(x, dtype=np.float64) for x in terrain.exponential_components())
    return np.diag(2 * a * c)


def host_wavenumbers(terrain) -> np.ndarray:
    """The wave-numbers a_k [rad/m] of a concrete terrain as a numpy array (for eager sizing decisions)."""
    if type(terrain) is Terrain:
        return np.asarray(terrain.alpha, dtype=np.float64).reshape(1)
    a = np.asarray(terrain.exponential_components()[1])
    return a if np.iscomplexobj(a) else a.astype(np.float64)  # complex: oscillatory components (sizing uses |a|)


def first_order_or_refuse(terrain, what: str):
    """(sigma2, alpha) of a one-component terrain; otherwise an error naming ``what`` and the model."""
    pair = terrain.first_order()
    if pair is None:
        k = jnp.shape(terrain.exponential_components()[1])[0]
        raise InvalidParameterError(
            f"{what} is defined for the first-order terrain (one exponential component) only; "
            f"{type(terrain).__name__} has {k} components")
    return pair


@jax.tree_util.register_pytree_node_class
class Terrain(TerrainModel):
    """First-order random terrain (paper eqs. 5-6): variance ``sigma2`` [m^2], wave-number ``alpha`` [rad/m].

    The profile has the autocorrelation ``sigma2 exp(-alpha |ds|)``; driven at speed V [m/s]
    it is the time process ``dh/dt = -alpha V h + W`` of eq. (6), with two-sided PSD eq. (5)
    ``S_h(omega) = sigma2 / pi * alpha V / (omega^2 + (alpha V)^2)`` [m^2 s/rad] and white-noise
    intensity ``Q = 2 sigma2 alpha V`` [m^2/s], so that var(h) = sigma2.

    Args:
        sigma2: variance of the terrain elevation [m^2], >= 0 (paper Table 1: 0.01-0.03).
        alpha: coefficient of the terrain type [rad/m], > 0 (paper: 1.5). The correlation
            length of the profile is 1/alpha [m].

    Raises:
        InvalidParameterError: for a negative, NaN or infinite ``sigma2`` or a non-positive
            ``alpha`` (when values are concrete).
    """

    __slots__ = ("sigma2", "alpha")
    parameters = {"sigma2": "m^2", "alpha": "rad/m"}

    def __init__(self, sigma2, alpha):
        require_x64()
        object.__setattr__(self, "sigma2", jnp.asarray(sigma2, dtype=jnp.float64))
        object.__setattr__(self, "alpha", jnp.asarray(alpha, dtype=jnp.float64))
        for name in ("sigma2", "alpha"):
            if getattr(self, name).ndim != 0:
                raise InvalidParameterError(f"{name} must be a scalar, got shape {getattr(self, name).shape}")
        if is_concrete(self):
            validate_terrain(self)

    def tree_flatten(self):
        return (self.sigma2, self.alpha), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        object.__setattr__(obj, "sigma2", children[0])
        object.__setattr__(obj, "alpha", children[1])
        return obj

    def __setattr__(self, name, value):
        raise AttributeError("Terrain is immutable; use terrain.replace(...)")

    def replace(self, **changes) -> "Terrain":
        """A copy with ``sigma2`` and/or ``alpha`` changed."""
        unknown = set(changes) - {"sigma2", "alpha"}
        if unknown:
            raise InvalidParameterError(f"unknown Terrain field(s) {sorted(unknown)}; valid: ['sigma2', 'alpha']")
        return Terrain(changes.get("sigma2", self.sigma2), changes.get("alpha", self.alpha))

    def exponential_components(self):
        """One component: (sigma2,) [m^2] and (alpha,) [rad/m]."""
        return jnp.reshape(self.sigma2, (1,)), jnp.reshape(self.alpha, (1,))

    def first_order(self):
        """(sigma2 [m^2], alpha [rad/m])."""
        return self.sigma2, self.alpha

    @property
    def variance(self) -> jax.Array:
        """The profile's variance, var(h) = sigma2 [m^2]."""
        return self.sigma2

    def spatial_psd(self, n):
        """One-sided spatial PSD G_d(n) [m^3] at spatial frequency n [cycles/m] (concrete values, numpy).

        The Fourier transform of ``sigma2 exp(-alpha abs(ds))``, folded onto n >= 0 (ISO 8608's
        G_d): ``G_d(n) = 2 int R(ds) exp(-2 pi i n ds) d(ds) = 4 sigma2 alpha / (alpha^2 + (2 pi n)^2)``,
        so that int_0^inf G_d(n) dn = sigma2. Flat (4 sigma2 / alpha) below n = alpha / (2 pi),
        n^-2 above it.
        """
        om = 2 * np.pi * np.asarray(n, dtype=float)
        s2, a = float(self.sigma2), float(self.alpha)
        return 4 * s2 * a / (a**2 + om**2)

    def corner_frequency(self, speed) -> jax.Array:
        """alpha V [rad/s]: the pole of the shaping filter at speed V [m/s]."""
        return self.alpha * speed

    def white_noise_intensity(self, speed) -> jax.Array:
        """Q = 2 sigma2 alpha V [m^2/s] at speed V [m/s] (paper, after eq. 5)."""
        return 2.0 * self.sigma2 * self.alpha * speed

    def psd(self, omega, speed) -> jax.Array:
        """Two-sided PSD S_h(omega) of eq. (5) [m^2 s/rad] at circular frequency omega [rad/s]."""
        beta = self.alpha * speed
        return self.sigma2 / jnp.pi * beta / (omega**2 + beta**2)

    def __repr__(self) -> str:
        if is_concrete(self):
            return f"Terrain(sigma2={float(self.sigma2)!r}, alpha={float(self.alpha)!r})"
        return "Terrain(<traced>)"


def validate_terrain(terrain: Terrain) -> None:
    """Raise :class:`InvalidParameterError` for a concrete terrain with non-physical values."""
    s2 = np.asarray(terrain.sigma2)
    if not (np.isfinite(s2) and s2 >= 0):
        raise InvalidParameterError(f"sigma2 must be non-negative and finite [m^2], got {format_value(s2)}")
    a = np.asarray(terrain.alpha)
    if not (np.isfinite(a) and a > 0):
        raise InvalidParameterError(f"alpha must be positive and finite [rad/m], got {format_value(a)}")


def paper_terrain(sigma2=0.01, alpha=1.5) -> Terrain:
    """The paper's terrain (Table 1): sigma2 in {0.01, 0.02, 0.03} m^2, alpha = 1.5 rad/m."""
    return Terrain(sigma2, alpha)
