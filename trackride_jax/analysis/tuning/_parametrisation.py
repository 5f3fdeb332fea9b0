"""The parametrisation: the box map from an unconstrained position u to the bounded k_s, c_s values
(log p = log p_lo + (log p_hi - log p_lo) sigmoid(u)), and the values to a vehicle."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _position_to_values(data, u):
    """Physical parameter values [N/m ..., N s/m ...] from the unconstrained position u."""
    return jnp.exp(data["log_lo"] + data["log_span"] * jax.nn.sigmoid(u))


def _values_to_vehicle(static, data, values):
    n_k = data["k_map"].shape[1]
    k = data["k_map"] @ values[:n_k]
    c = data["c_map"] @ values[n_k:] if data["c_map"].shape[1] else jnp.zeros(static.n_wheels)
    return data["baseline"].replace(k_s=k, c_s=c)
