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


def _psi_and_exp(lam3, d, beta):
    """psi(lambda, d) = (e^{lambda d} - e^{-beta d}) / (lambda + beta) and e^{lambda d}, d >= 0.

    One complex ``expm1`` per element and no elementwise complex division (both are slow):
    with x = (lambda + beta) d, psi = e^{-beta d} expm1(x) / (lambda + beta), and for |x| small
    the series d e^{-beta d} (1 + x/2 + x^2/6) keeps the removable pole at lambda = -beta exact.
    """
    lb = lam3 + beta
    x = lb * d
    small = jnp.abs(x) < 1e-5
    inv_lb = 1.0 / jnp.where(jnp.abs(lb) > 0, lb, 1.0)  # (nx, 1, 1): one division per mode
    em1 = jnp.expm1(x)
    decay = jnp.exp(-beta * d)
    psi = decay * jnp.where(small, d * (1.0 + x * (0.5 + x / 6.0)), em1 * inv_lb)
    return psi, decay * (1.0 + em1)


def _modal_blocks(fx, dx, lags, alpha, speeds):
    """Per speed: modal second moments S = E[xi xi^T] (S, nx, nx), K = E[xi h^T] (S, nx, N) and
    the terrain correlation E = E[h h^T] (S, N, N), for unit sigma2; plus V."""
    lam, v = eig(fx)
    w = jnp.linalg.inv(v)
    bt = w @ dx.astype(v.dtype)  # (nx, N)
    lam3 = lam[:, None, None]
    inv_s = 1.0 / (lam[:, None] + lam[None, :])  # speed independent: once per design

    def per_speed(speed):
        beta = alpha * speed
        tau = lags / speed
        gap = tau[:, None] - tau[None, :]  # gap[i, j] = tau_i - tau_j
        ahead = gap >= 0
        dabs = jnp.abs(gap)[None]
        psi, e_lam = _psi_and_exp(lam3, dabs, beta)  # psi(lambda_b, |tau_i - tau_j|), e^{lambda_b |.|}
        # Psi[b, i] = sum_j [tau_i >= tau_j] B~[b, j] psi(lambda_b, tau_i - tau_j)
        psi_m = jnp.einsum("bj,bij->bi", bt, jnp.where(ahead[None], psi, 0.0))
        inv_m = 1.0 / (lam - beta)  # (nx,)
        t = (2.0 * beta) * (bt @ psi_m.T) * (inv_m[None, :] * inv_s)
        c = (lam[:, None] + lam[None, :] - 2.0 * beta) * inv_s * (inv_m[:, None] * inv_m[None, :])
        e = jnp.exp(-beta * dabs[0])
        s = t + t.T + c * (bt @ e.astype(bt.dtype) @ bt.T)
        # J[a, i, k] with d = tau_i - tau_k: -e^{-beta d}/(lambda - beta) ahead, else psi - e^{lambda |d|}/(lambda - beta)
        inv3 = inv_m[:, None, None]
        j = jnp.where(ahead[None], -e[None] * inv3, psi - e_lam * inv3)
        k = jnp.einsum("ai,aik->ak", bt, j)
        return s, k, e

    s, k, e = jax.vmap(per_speed)(speeds)
    return v, s, k, e


def modal_covariance_unit(fx, dx, lags, alpha, speeds):
    """Z (S, n, n) of the augmented state for unit sigma2, exact formulation, by the closed form."""
    v, s, k, e = _modal_blocks(fx, dx, lags, alpha, speeds)
    z_xx = jnp.real(jnp.einsum("ia,sab,jb->sij", v, s, v))
    z_xh = jnp.real(jnp.einsum("ia,sak->sik", v, k))
    top = jnp.concatenate([z_xx, z_xh], axis=-1)
    bottom = jnp.concatenate([jnp.swapaxes(z_xh, -1, -2), e], axis=-1)
    z = jnp.concatenate([top, bottom], axis=-2)
    return 0.5 * (z + jnp.swapaxes(z, -1, -2))


def modal_output_variance_unit(fx, dx, lags, alpha, speeds, rows):
    """var of rows @ [x; h] (S, n_outputs) for unit sigma2 without forming Z (exact formulation)."""
    nx = fx.shape[0]
    v, s, k, e = _modal_blocks(fx, dx, lags, alpha, speeds)
    r_x, r_h = rows[:, :nx], rows[:, nx:]
    u = r_x.astype(v.dtype) @ v  # outputs in modal coordinates
    var_xx = jnp.real(jnp.einsum("oa,sab,ob->so", u, s, u))
    var_xh = jnp.real(jnp.einsum("oa,sak,ok->so", u, k, r_h.astype(v.dtype)))
    var_hh = jnp.einsum("ok,skl,ol->so", r_h, e, r_h)
    return var_xx + 2.0 * var_xh + var_hh
