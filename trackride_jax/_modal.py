"""Closed-form stationary covariance in the modal coordinates of the vehicle block (fast path).

With F_X = V diag(lambda) V^{-1} (diagonalisable, stable), modal states xi = V^{-1} x obey
xi_a' = lambda_a xi_a + (B~ h)_a with B~ = V^{-1} D_X, and the terrain under wheel i is the
leading wheel's profile delayed by tau_i, E[h_i(t) h_k(t')] = sigma2 e^{-beta |t - t' - tau_i + tau_k|}
(beta = alpha V). Then, exactly (for unit sigma2),

    E[xi_a xi_b] = sum_ij B~_ai B~_bj I(lambda_a, lambda_b, tau_i - tau_j)
    I(p, q, d) = int_0^inf int_0^inf e^{p s + q u} e^{-beta |s - u + d|} ds du,

and for d >= 0 (I(p, q, d) = I(q, p, -d) otherwise)

    I(p, q, d) = 2 beta psi(q, d) / ((q - beta)(p + q))
                 + e^{-beta d} (p + q - 2 beta) / ((q - beta)(p + q)(p - beta)),
    psi(q, d)  = (e^{q d} - e^{-beta d}) / (q + beta) = d e^{-beta d} expm1(x)/x,  x = (q + beta) d.

(Derivation: split the inner integral at u = s + d; the (q + beta) pole is removable, which
psi makes explicit, so real modes at -beta are harmless.) Since psi(q, 0) = 0, the sum
separates into matrix products:

    E[xi xi^T] = T + T^T + C o (B~ E B~^T),   T_ab = 2 beta / ((lambda_b - beta)(lambda_a + lambda_b)) (B~ Psi^T)_ab,
    Psi_bi = sum_j [tau_i >= tau_j] B~_bj psi(lambda_b, tau_i - tau_j),   E_ij = e^{-beta |tau_i - tau_j|},
    C_ab = (lambda_a + lambda_b - 2 beta) / ((lambda_a - beta)(lambda_a + lambda_b)(lambda_b - beta)).

Likewise E[xi_a h_k] = sum_i B~_ai J(lambda_a, tau_i - tau_k) with J(p, d >= 0) = -e^{-beta d}/(p - beta)
and J(p, d < 0) = psi(p, |d|) - e^{p |d|}/(p - beta). Per speed this costs O(n_x N^2)
exponentials and a few n_x^3 products: no matrix exponential, no Lyapunov solve.

Gradients: ``eig`` has no eigenvector derivative in JAX, so :func:`eig` carries a custom JVP
(d lambda = diag(W dA V), dV = V (G o (W dA V)) with G_ab = 1/(lambda_b - lambda_a), a != b;
W = V^{-1}). It needs distinct eigenvalues: a vehicle with exactly repeated modes (e.g.
identical wheels and k_tt = 0) has no unique eigenvectors; use the Kronecker path there.
``eig`` runs on the CPU only (JAX); accelerators use the Kronecker path.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.custom_jvp
def eig(a):
    """Eigen-decomposition (lambda, V) of a real square matrix, differentiable (distinct eigenvalues)."""
    lam, v = jnp.linalg.eig(a)
    return lam, v


@eig.defjvp
def _eig_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    lam, v = eig(a)
    w = jnp.linalg.inv(v)
    dm = w @ da.astype(v.dtype) @ v
    gap = lam[None, :] - lam[:, None]
    off = ~jnp.eye(lam.shape[0], dtype=bool)
    g = jnp.where(off, 1.0 / jnp.where(off, gap, 1.0), 0.0)
    return (lam, v), (jnp.diagonal(dm), v @ (g * dm))


def _psi(q, d, beta):
    """(e^{q d} - e^{-beta d}) / (q + beta) for d >= 0, stable as q -> -beta."""
    x = (q + beta) * d
    small = jnp.abs(x) < 1e-8
    x_safe = jnp.where(small, 1.0, x)
    phi = jnp.where(small, 1.0 + 0.5 * x, jnp.expm1(x_safe) / x_safe)
    return d * jnp.exp(-beta * d) * phi


def modal_covariance_unit(fx, dx, lags, alpha, speeds):
    """Z (S, n, n) of the augmented state for unit sigma2, exact formulation, by the closed form."""
    lam, v = eig(fx)
    w = jnp.linalg.inv(v)
    bt = w @ dx.astype(v.dtype)  # (nx, N)

    def per_speed(speed):
        beta = alpha * speed
        tau = lags / speed
        gap = tau[:, None] - tau[None, :]  # gap[i, j] = tau_i - tau_j
        ahead = gap >= 0
        dpos = jnp.where(ahead, gap, 0.0)
        # Psi[b, i] = sum_j [tau_i >= tau_j] B~[b, j] psi(lambda_b, tau_i - tau_j)
        psi = _psi(lam[:, None, None], dpos[None], beta) * ahead[None]
        psi_m = jnp.einsum("bj,bij->bi", bt, psi)
        lam_a, lam_b = lam[:, None], lam[None, :]
        t = 2.0 * beta / ((lam_b - beta) * (lam_a + lam_b)) * (bt @ psi_m.T)
        c = (lam_a + lam_b - 2.0 * beta) / ((lam_a - beta) * (lam_a + lam_b) * (lam_b - beta))
        e = jnp.exp(-beta * jnp.abs(gap))
        s = t + t.T + c * (bt @ e.astype(bt.dtype) @ bt.T)
        z_xx = jnp.real(v @ s @ v.T)
        # J[a, i, k] with d = tau_i - tau_k
        dabs = jnp.abs(gap)
        j_pos = -jnp.exp(-beta * dabs)[None] / (lam[:, None, None] - beta)
        j_neg = (_psi(lam[:, None, None], dabs[None], beta)
                 - jnp.exp(lam[:, None, None] * dabs[None]) / (lam[:, None, None] - beta))
        j = jnp.where(ahead[None], j_pos, j_neg)
        k = jnp.einsum("ai,aik->ak", bt, j)
        z_xh = jnp.real(v @ k)
        return z_xx, z_xh, e

    z_xx, z_xh, z_hh = jax.vmap(per_speed)(speeds)
    top = jnp.concatenate([z_xx, z_xh], axis=-1)
    bottom = jnp.concatenate([jnp.swapaxes(z_xh, -1, -2), z_hh], axis=-1)
    z = jnp.concatenate([top, bottom], axis=-2)
    return 0.5 * (z + jnp.swapaxes(z, -1, -2))
