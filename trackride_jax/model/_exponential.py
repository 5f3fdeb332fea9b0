"""A terrain model given directly by its exponential components (terrain files, fitted profiles)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete
from ._terrain import TerrainModel, check_band, check_noise_intensity


@jax.tree_util.register_pytree_node_class
class ExponentialTerrain(TerrainModel):
    """Autocorrelation sum_k c_k exp(-a_k abs(ds)): variances ``c`` [m^2], wave-numbers ``a`` [rad/m] > 0.

    One-sided spatial PSD in n [cycles/m]: G(n) = sum_k 4 c_k a_k / (a_k^2 + (2 pi n)^2) [m^3].
    Independent components need every c_k >= 0. Signed components (spectra steeper than n^-2)
    come with the white-noise intensity matrix Q of their correlated OU processes
    (``model._terrain``): Q symmetric positive semi-definite, c_k = sum_l Q_kl / (a_k + a_l).
    The arrays are PyTree leaves (differentiable, may be traced); K = len(a) is static.

    Args:
        c: component variances [m^2], shape (K,); may be None when ``noise_intensity`` is
            given (then computed from it).
        a: component wave-numbers [rad/m], shape (K,).
        noise_intensity: optional Q [m^2 rad/m], shape (K, K), for correlated components.
        band: optional (n1, n2) [cycles/m], 0 < n1 < n2 < inf: the spatial-frequency band over
            which the components follow a measured or prescribed spectrum (a fitted profile
            keeps its band here). Outside it the spectrum is the fit's extension, so a roughness
            over all wavelengths is not a property of the data; ``terrain_roughness`` and
            ``mobility_curve`` warn when it is used without a band or a detrending length.
            None (default): no band (the components are the model).

    Raises:
        InvalidParameterError: for non-positive wave-numbers, negative variances without Q, a Q
            that is not symmetric positive semi-definite or does not give ``c`` (concrete values).
    """

    parameters = {"c": "m^2", "a": "rad/m"}

    def __init__(self, c, a, noise_intensity=None, band=None):
        if any(np.iscomplexobj(x) for x in (c, a, noise_intensity) if x is not None):
            raise InvalidParameterError("c, a and noise_intensity of an ExponentialTerrain must be real; oscillatory "
                                        "(complex) components need a model with a real shaping filter "
                                        "(TerrainModel.shaping_filter, e.g. a two-slope ISO8608Terrain)")
        a = jnp.atleast_1d(jnp.asarray(a, dtype=jnp.float64))
        q = None if noise_intensity is None else jnp.asarray(noise_intensity, dtype=jnp.float64)
        if q is not None and q.shape != (a.shape[0],) * 2:
            raise InvalidParameterError(f"noise_intensity must have shape (K, K) = {(a.shape[0],) * 2} [m^2 rad/m], "
                                        f"got {q.shape}")
        if c is None:
            if q is None:
                raise InvalidParameterError("c: give the component variances [m^2] or a noise_intensity matrix")
            c = jnp.sum(q / (a[:, None] + a[None, :]), axis=1)
        c = jnp.atleast_1d(jnp.asarray(c, dtype=jnp.float64))
        if c.ndim != 1 or c.shape != a.shape:
            raise InvalidParameterError(f"c and a must be 1-D of the same length, got shapes {c.shape} and {a.shape}")
        if is_concrete(c, a) and (q is None or is_concrete(q)):
            if not np.all(np.isfinite(np.asarray(a)) & (np.asarray(a) > 0)):
                raise InvalidParameterError(f"a must be positive and finite [rad/m], got {format_value(a)}")
            if q is None and not np.all(np.isfinite(np.asarray(c)) & (np.asarray(c) >= 0)):
                raise InvalidParameterError(f"c must be non-negative and finite [m^2], got {format_value(c)} "
                                            f"(signed components need noise_intensity)")
            if q is not None:
                check_noise_intensity(np.asarray(c), np.asarray(a), np.asarray(q), "ExponentialTerrain")
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "band", _check_band(band))

    def __setattr__(self, name, value):
        raise AttributeError("ExponentialTerrain is immutable; build a new one")

    def exponential_components(self):
        """(c [m^2], a [rad/m])."""
        return self.c, self.a

    def noise_intensity(self):
        """Q [m^2 rad/m] of correlated components, or None (independent)."""
        return self._q

    def spatial_psd(self, n):
        """One-sided G(n) [m^3] at spatial frequency n [cycles/m]."""
        om = 2 * np.pi * np.atleast_1d(np.asarray(n, dtype=float))[:, None]
        a, c = np.asarray(self.a), np.asarray(self.c)
        return (4 * a / (a**2 + om**2)) @ c

    def tree_flatten(self):
        return (self.c, self.a, self._q), self.band

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        object.__setattr__(obj, "band", aux)
        object.__setattr__(obj, "c", children[0])
        object.__setattr__(obj, "a", children[1])
        object.__setattr__(obj, "_q", children[2] if len(children) > 2 else None)  # (c, a) alone: independent
        return obj

    def __repr__(self):
        if is_concrete(self.c, self.a):
            q = "" if self._q is None else f", noise_intensity=<{self.a.shape[0]}x{self.a.shape[0]}>"
            band = "" if self.band is None else f", band={self.band}"
            return f"ExponentialTerrain(c={np.asarray(self.c).tolist()}, a={np.asarray(self.a).tolist()}{q}{band})"
        return "ExponentialTerrain(<traced>)"


def _check_band(band):
    """None, or (n1, n2) [cycles/m] as floats with 0 < n1 < n2 < inf (a ValueError naming ``band`` otherwise)."""
    return check_band(band, optional=True)
