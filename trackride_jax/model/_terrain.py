"""The terrain: a homogeneous random profile from a first-order shaping filter (paper eqs. 5-6).

The profile h(s) along the track has the exponential autocorrelation
``sigma2 * exp(-alpha |ds|)``. Driven at speed V [m/s] it becomes the time process of eq. (6),
``dh/dt = -alpha V h + W``, whose two-sided power spectral density is eq. (5)::

    S_h(omega) = sigma2 / pi * alpha V / (omega^2 + (alpha V)^2)      [m^2 s / rad]

with white-noise intensity ``Q = 2 sigma2 alpha V`` [m^2/s], so that var(h) = sigma2.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete, require_x64


@jax.tree_util.register_pytree_node_class
class Terrain:
    """Random terrain profile: variance ``sigma2`` [m^2] and wave-number ``alpha`` [rad/m].

    Args:
        sigma2: variance of the terrain elevation [m^2], >= 0 (paper Table 1: 0.01-0.03).
        alpha: coefficient of the terrain type [rad/m], > 0 (paper: 1.5). The correlation
            length of the profile is 1/alpha [m].

    Raises:
        InvalidParameterError: for a negative, NaN or infinite ``sigma2`` or a non-positive
            ``alpha`` (when values are concrete).
    """

    __slots__ = ("sigma2", "alpha")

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
