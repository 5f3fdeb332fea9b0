"""The delayed-input forcing of the stationary Lyapunov equation (paper eq. 12; theory notes s.3).

With X_a' = F X_a + sum_i D_i W(t - tau_i) and E[W(t) W(s)] = Q delta(t - s), the stationary
covariance Z solves F Z + Z F^T + G = 0 with

    exact:  G = sum_i D_i Q D_i^T
                + sum_{j<k} [ e^{F (tau_k - tau_j)} D_j Q D_k^T + D_k Q D_j^T e^{F^T (tau_k - tau_j)} ]

over all pairs, each with the lag between the two wheels (derivation in the theory notes:
the (j, k) term of E[X X^T] is e^{F Delta} P_jk with F P_jk + P_jk F^T + D_j Q D_k^T = 0).

Structure used here (no per-pair matrix exponential):

* D_i only touches the terrain states, so G has no vehicle-vehicle block: G_xx = 0.
* The terrain-terrain block is Q e^{-alpha V |tau_j - tau_k|} (the profile's own correlation).
* The vehicle-terrain block needs u_k = sum_{j<=k} e^{F (tau_k - tau_j)} D_j, which obeys the
  recurrence u_{k+1} = e^{F (tau_{k+1} - tau_k)} u_k + D_{k+1}: N - 1 small exponentials
  for all N (N - 1) / 2 pairs. Each one is the exponential of the (n_x + 1) square matrix
  [[F_X, D_X u_k^h], [0, -alpha V]], whose last column carries the terrain part exactly.

Everything here is for unit terrain variance (sigma2 = 1); responses scale exactly with sigma2.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.linalg import expm

FORMULATIONS = ("exact", "paper")

_MAX_SQUARINGS = 40  # expm scaling-and-squaring limit; lags / V up to hours stay finite


def _propagate(fx, dx, beta, delta, h0):
    """e^{A delta} and the vehicle part of e^{F delta} [0; h0], by one (n_x+1)-square expm.

    Returns (e^{F_X delta}, phi) with phi = int_0^delta e^{F_X (delta - s)} D_X h0 e^{-beta s} ds.
    """
    nx = fx.shape[0]
    m = jnp.zeros((nx + 1, nx + 1), dtype=fx.dtype)
    m = m.at[:nx, :nx].set(fx).at[:nx, nx].set(dx @ h0).at[nx, nx].set(-beta)
    e = expm(m * delta, max_squarings=_MAX_SQUARINGS)
    return e[:nx, :nx], e[:nx, nx]


def exact_forcing_blocks(fx, dx, beta, tau):
    """Blocks (G_xh, G_hh) of the exact forcing for unit terrain variance.

    Args:
        fx, dx: vehicle block F_X (n_x, n_x) and D_X (n_x, N).
        beta: alpha V [rad/s].
        tau: time lag of each wheel behind the leading one [s], shape (N,), non-decreasing.

    Returns:
        G_xh (n_x, N) and G_hh (N, N); G_xx = 0. Q = 2 beta (unit sigma2) is included.
    """
    q = 2.0 * beta
    gap = tau[None, :] - tau[:, None]  # gap[j, k] = tau_k - tau_j
    u_h = jnp.triu(jnp.exp(-beta * jnp.abs(gap)))  # u_h[j, k], j <= k: terrain part of u_k
    dtau = jnp.diff(tau)
    e_x, phi = jax.vmap(lambda d, h0: _propagate(fx, dx, beta, d, h0))(dtau, u_h[:, :-1].T)

    def step(u_x, inputs):
        e_k, phi_k = inputs
        nxt = e_k @ u_x + phi_k
        return nxt, nxt

    u0 = jnp.zeros(fx.shape[0], dtype=fx.dtype)
    _, u_rest = jax.lax.scan(step, u0, (e_x, phi))
    u_x = jnp.concatenate([u0[None], u_rest], axis=0).T  # (n_x, N): column k is u_k^x
    g_hh = q * jnp.exp(-beta * jnp.abs(gap))
    return q * u_x, g_hh


def paper_forcing_blocks(fx, dx, beta, tau):
    """Blocks (G_xh, G_hh) of eq. (12) as printed, for unit terrain variance.

    Eq. (12) keeps only the N - 1 adjacent pairs (i, i+1), and its phi(t, t - t_wi) uses t_wi,
    the lag of wheel i+1 behind the *leading* wheel, not behind wheel i. The lone extra
    "D_2 Q D_2^T" printed inside the first pair term is read as a typesetting slip and left
    out (every D_i Q D_i^T already appears once). This is not the stationary covariance of
    the model (theory notes, s.3); it is kept to reproduce the paper's figures.
    """
    q = 2.0 * beta
    n = tau.shape[0]
    t_w = tau[1:] - tau[0]  # lag of wheel i+1 behind wheel 1
    units = jnp.eye(n, dtype=fx.dtype)[:-1]  # h-part of D_i, i = 0 .. N-2
    _, phi = jax.vmap(lambda d, h0: _propagate(fx, dx, beta, d, h0))(t_w, units)
    g_xh = jnp.zeros((fx.shape[0], n), dtype=fx.dtype).at[:, 1:].set(q * phi.T)
    off = q * jnp.exp(-beta * t_w)
    g_hh = q * jnp.eye(n, dtype=fx.dtype) + jnp.diag(off, 1) + jnp.diag(off, -1)
    return g_xh, g_hh


def forcing_blocks(formulation, fx, dx, beta, tau):
    """Dispatch on ``formulation`` ("exact" or "paper"); see the two functions above."""
    if formulation == "exact":
        return exact_forcing_blocks(fx, dx, beta, tau)
    if formulation == "paper":
        return paper_forcing_blocks(fx, dx, beta, tau)
    raise ValueError(f"unknown formulation {formulation!r}; valid choices are {list(FORMULATIONS)}")


def assemble_forcing(g_xh, g_hh):
    """The full symmetric n x n forcing G from its blocks (G_xx = 0)."""
    nx = g_xh.shape[0]
    return jnp.block([[jnp.zeros((nx, nx), dtype=g_xh.dtype), g_xh], [g_xh.T, g_hh]])
