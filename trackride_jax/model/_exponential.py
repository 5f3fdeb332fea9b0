"""A terrain model given directly by its exponential components (terrain files, fitted profiles)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete
from ._terrain import TerrainModel


@jax.tree_util.register_pytree_node_class
class ExponentialTerrain(TerrainModel):
    """Autocorrelation sum_k c_k exp(-a_k |ds|): variances ``c`` [m^2] >= 0, wave-numbers ``a`` [rad/m] > 0.

    One-sided spatial PSD in n [cycles/m]: G(n) = sum_k 4 c_k a_k / (a_k^2 + (2 pi n)^2) [m^3].
    Both arrays are PyTree leaves (differentiable, may be traced); K = len(a) is static.

    Args:
        c: component variances [m^2], shape (K,).
        a: component wave-numbers [rad/m], shape (K,).
    """

    parameters = {"c": "m^2", "a": "rad/m"}

    def __init__(self, c, a):
        c = jnp.atleast_1d(jnp.asarray(c, dtype=jnp.float64))
        a = jnp.atleast_1d(jnp.asarray(a, dtype=jnp.float64))
        if c.ndim != 1 or c.shape != a.shape:
            raise InvalidParameterError(f"c and a must be 1-D of the same length, got shapes {c.shape} and {a.shape}")
        if is_concrete(c, a):
            if not np.all(np.isfinite(np.asarray(c)) & (np.asarray(c) >= 0)):
                raise InvalidParameterError(f"c must be non-negative and finite [m^2], got {format_value(c)}")
            if not np.all(np.isfinite(np.asarray(a)) & (np.asarray(a) > 0)):
                raise InvalidParameterError(f"a must be positive and finite [rad/m], got {format_value(a)}")
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "a", a)

    def __setattr__(self, name, value):
        raise AttributeError("ExponentialTerrain is immutable; build a new one")

    def exponential_components(self):
        """(c [m^2], a [rad/m])."""
        return self.c, self.a

    def spatial_psd(self, n):
        """One-sided G(n) [m^3] at spatial frequency n [cycles/m]."""
        om = 2 * np.pi * np.atleast_1d(np.asarray(n, dtype=float))[:, None]
        a, c = np.asarray(self.a), np.asarray(self.c)
        return (4 * a / (a**2 + om**2)) @ c

    def tree_flatten(self):
        return (self.c, self.a), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        object.__setattr__(obj, "c", children[0])
        object.__setattr__(obj, "a", children[1])
        return obj

    def __repr__(self):
        if is_concrete(self.c, self.a):
            return f"ExponentialTerrain(c={np.asarray(self.c).tolist()}, a={np.asarray(self.a).tolist()})"
        return "ExponentialTerrain(<traced>)"
