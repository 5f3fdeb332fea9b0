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
and J(p, d < 0) = psi(p, |d|) - e^{p |d|}/(p - beta). :func:`modal_covariance_unit` (the full
covariance Z) evaluates these sums pair by pair: O(n_x N^2) exponentials per speed and a few
n_x^3 products, no matrix exponential, no Lyapunov solve. :func:`modal_output_variance_unit`
(rms outputs: all sweeps) contracts them with the outputs first and follows the wheels in
order (its docstring): O(n_x N) per speed, conjugate modes counted once.

Decomposition: one LAPACK geev with left and right eigenvectors; W = V^{-1} from the left ones
(no LU). Gradients: ``eig`` has no eigenvector derivative in JAX, so :func:`eig` carries a
custom JVP (d lambda = diag(W dA V), dV = V (G o (W dA V)), dW = -(G o (W dA V)) W with
G_ab = 1/(lambda_b - lambda_a), a != b). It needs distinct eigenvalues: a vehicle with exactly
repeated modes (e.g. identical wheels and k_tt = 0) has no unique eigenvectors, and a
critically damped mode no eigenbasis at all; the default solver ``"auto"`` takes block
elimination there (``_auto``). ``eig`` runs on the CPU only (JAX); accelerators use Kronecker.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._auto import decompose, decomposition_tangent


@jax.custom_jvp
def eig(a):
    """Eigen-decomposition (lambda, V, W = V^{-1}) of a real square matrix, differentiable.

    One LAPACK geev with left and right eigenvectors (``_auto.decompose``: W from the left
    vectors, no LU); the JVP is ``_auto.decomposition_tangent`` and needs distinct eigenvalues.
    """
    return decompose(a)[:3]


@eig.defjvp
def _eig_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    lam, v, w = eig(a)
    return (lam, v, w), decomposition_tangent(lam, v, w, da)


def _modal_blocks(fx, dx, lags, alpha, speeds, decomposition=None):
    """Per speed: modal second moments S = E[xi xi^T] (S, nx, nx), K = E[xi h^T] (S, nx, N) and
    the terrain correlation E = E[h h^T] (S, N, N), for unit sigma2; plus V."""
    lam, v, w = eig(fx) if decomposition is None else decomposition
    bt = w @ dx.astype(v.dtype)  # (nx, N)
    lam3 = lam[:, None, None]
    inv_s = 1.0 / (lam[:, None] + lam[None, :])  # speed independent: once per design
    gap = lags[:, None] - lags[None, :]  # gap[i, j] = (tau_i - tau_j) V
    ahead = gap >= 0
    e = jnp.exp(-alpha * jnp.abs(gap))  # e^{-beta |tau_i - tau_j|}: the terrain correlation, speed independent

    def per_speed(speed):
        beta = alpha * speed
        dabs = jnp.abs(gap)[None] / speed
        e_lam, psi = _step_factors(lam3, beta, dabs, e[None])  # e^{lambda_b |tau_i - tau_j|}, psi(lambda_b, |.|)
        # Psi[b, i] = sum_j [tau_i >= tau_j] B~[b, j] psi(lambda_b, tau_i - tau_j)
        psi_m = jnp.einsum("bj,bij->bi", bt, jnp.where(ahead[None], psi, 0.0))
        inv_m = 1.0 / (lam - beta)  # (nx,)
        t = (2.0 * beta) * (bt @ psi_m.T) * (inv_m[None, :] * inv_s)
        c = (lam[:, None] + lam[None, :] - 2.0 * beta) * inv_s * (inv_m[:, None] * inv_m[None, :])
        s = t + t.T + c * (bt @ e.astype(bt.dtype) @ bt.T)
        # J[a, i, k] with d = tau_i - tau_k: -e^{-beta d}/(lambda - beta) ahead, else psi - e^{lambda |d|}/(lambda - beta)
        inv3 = inv_m[:, None, None]
        j = jnp.where(ahead[None], -e[None] * inv3, psi - e_lam * inv3)
        k = jnp.einsum("ai,aik->ak", bt, j)
        return s, k

    s, k = jax.vmap(per_speed)(speeds)
    return v, s, k, jnp.broadcast_to(e, speeds.shape + e.shape)


def modal_covariance_unit(fx, dx, lags, alpha, speeds, decomposition=None):
    """Z (S, n, n) of the augmented state for unit sigma2, exact formulation, by the closed form.

    ``alpha`` may be complex (Re alpha > 0: an oscillatory terrain component); Z is then complex.

    ``decomposition``: (lambda, V, W) of ``fx`` if already computed (differentiable in ``fx``,
    see ``_auto.attach_decomposition``); by default :func:`eig` is called.
    """
    v, s, k, e = _modal_blocks(fx, dx, lags, alpha, speeds, decomposition)
    z_xx = jnp.einsum("ia,sab,jb->sij", v, s, v)
    z_xh = jnp.einsum("ia,sak->sik", v, k)
    if not jnp.iscomplexobj(alpha):  # real beta: conjugate modes give conjugate terms, the sum is real
        z_xx, z_xh = jnp.real(z_xx), jnp.real(z_xh)
    # complex alpha (one member of a conjugate pair of oscillatory terrain components): every formula
    # above is an algebraic identity in beta with Re beta > 0 (the integrals I, J converge), so Z is
    # their analytic continuation, complex; the caller weights it with the complex c_k and keeps Re
    top = jnp.concatenate([z_xx, z_xh], axis=-1)
    bottom = jnp.concatenate([jnp.swapaxes(z_xh, -1, -2), e], axis=-1)
    z = jnp.concatenate([top, bottom], axis=-2)
    return 0.5 * (z + jnp.swapaxes(z, -1, -2))


_EXPM1_REACH = 1.0
"""|Re (lambda + beta) delta| up to which the step factors take the expm1 form (below: the direct one)."""


def _step_factors(lam, beta, delta, decay):
    """e^{lambda delta} and psi(lambda, delta) for lag steps delta >= 0 (shapes broadcast).

    ``decay`` = e^{-beta delta} = e^{-alpha (lag step)}: it does not depend on speed, so the
    callers compute it once per design.

    psi = (e^{lambda delta} - e^{-beta delta}) / (lambda + beta) = e^{-beta delta} expm1(x) / (lambda + beta)
    with x = (lambda + beta) delta. The difference cancels for small |x| (a mode near -beta), so
    there expm1 of the complex x is built from real functions without cancellation:
    expm1(a + ib) = expm1(a) cos b - 2 sin^2(b/2) + i e^a sin b (cos b = 1 - 2 sin^2(b/2),
    sin b = 2 sin(b/2) cos(b/2)); then e^{lambda delta} = e^{-beta delta} (1 + expm1(x)). Where
    |a| > ``_EXPM1_REACH`` nothing cancels, and the product e^{-beta delta} e^{a} would underflow
    times overflow (0 x inf) once beta delta passes ~745 (a short-wave terrain component, alpha
    times a lag of hundreds): there e^{lambda delta} = e^{Re lambda delta} (cos + i sin)(Im lambda
    delta) directly and psi is the plain difference over lambda + beta. Real transcendental calls
    only and no complex division or ``abs`` (both slow in XLA on CPU); psi -> delta e^{-beta delta}
    as lambda + beta -> 0.
    """
    lb = lam + beta
    a, b = jnp.real(lb) * delta, jnp.imag(lb) * delta
    near = jnp.abs(a) <= _EXPM1_REACH
    a_near = jnp.where(near, a, 0.0)  # the expm1 form's argument kept finite where it is not used (gradients)
    em1_a = jnp.expm1(a_near)
    s, c = jnp.sin(0.5 * b), jnp.cos(0.5 * b)
    two_s2 = 2.0 * s * s
    em1 = jax.lax.complex(em1_a * (1.0 - two_s2) - two_s2, (1.0 + em1_a) * (2.0 * s * c))
    nonzero = jnp.real(lb) ** 2 + jnp.imag(lb) ** 2 > 0
    inv_lb = 1.0 / jnp.where(nonzero, lb, 1.0)  # one reciprocal per mode, not one division per element
    theta = jnp.imag(lam) * delta
    e_lam_far = jnp.exp(jnp.real(lam) * delta) * jax.lax.complex(jnp.cos(theta), jnp.sin(theta))
    e_lam = jnp.where(near, decay * (1.0 + em1), e_lam_far)
    psi = jnp.where(nonzero, jnp.where(near, decay * em1, e_lam_far - decay) * inv_lb, delta * decay)
    return e_lam, psi


def _step_factors_real(lam, beta, delta, decay):
    """:func:`_step_factors` for real modes: e^{lambda delta} and psi = e^{-beta delta} expm1(x) / (lambda + beta),
    the plain difference (e^{lambda delta} - e^{-beta delta}) / (lambda + beta) where |x| > ``_EXPM1_REACH``."""
    lb = lam + beta
    x = lb * delta
    near = jnp.abs(x) <= _EXPM1_REACH
    e_lam = jnp.exp(lam * delta)
    nonzero = lb != 0
    inv_lb = 1.0 / jnp.where(nonzero, lb, 1.0)
    psi = jnp.where(nonzero, jnp.where(near, decay * jnp.expm1(jnp.where(near, x, 0.0)), e_lam - decay) * inv_lb,
                    delta * decay)
    return e_lam, psi


def modal_output_variance_unit(fx, dx, lags, alpha, speeds, rows, decomposition=None):
    """var of rows @ [x; h] (S, n_outputs) for unit sigma2, exact formulation, without forming Z.

    Contracting the closed form of the module docstring with the outputs (u = r_x V, r = r_h,
    H_ab = 1 / (lambda_a + lambda_b), m_a = 1 / (lambda_a - beta)) and using the partial
    fractions C_ab = H_ab (m_a + m_b) gives, per output,

        var = Re sum_a m_a sum_i P_ai Q_ai + r^T E r,
        Q_ai = u_a (G_ai - r_i),   G_ai = sum_b H_ab u_b B~_bi          (speed independent)
        P_ai = 2 (E B~^T)_ia + 4 beta Psi_ai,  Psi_ai = sum_{j<i} B~_aj psi(lambda_a, tau_i - tau_j).

    Both wheel sums follow the wheels in order (lags non-decreasing), with the lag step
    Delta_i = tau_{i+1} - tau_i and psi(d1 + d2) = e^{lambda d2} psi(d1) + e^{-beta d1} psi(d2):

        Psi_{i+1} = e^{lambda Delta_i} Psi_i + psi(Delta_i) (L_i + B~_i),   L_{i+1} = e^{-beta Delta_i} (L_i + B~_i)

    with L_i = sum_{j<i} B~_j e^{-beta (tau_i - tau_j)} (and its mirror for j > i), so that
    (E B~^T)_ia = B~_ai + L_ai + R_ai. Per speed: (N - 1) n_x exponentials and O(n_x N) work,
    independent of the number of wheel pairs; every factor has modulus <= 1 except psi, which
    is evaluated without cancellation. ``decomposition``: as :func:`modal_covariance_unit`.
    """
    nx, n = dx.shape
    lam, v, w = _paired_modes(*(eig(fx) if decomposition is None else decomposition))
    bt = w @ dx.astype(v.dtype)  # B~ (nx, N)
    r_h = rows[:, nx:]
    u = rows[:, :nx].astype(v.dtype) @ v  # outputs in modal coordinates (O, nx)
    h = 1.0 / (lam[:, None] + lam[None, :])
    g = jnp.einsum("ab,ob,bi->oai", h, u, bt)
    q = u[:, :, None] * (g - r_h[:, None, :].astype(v.dtype))  # (O, nx, N), speed independent
    steps = jnp.diff(lags)
    # beta (tau_i - tau_j) = alpha (lags_i - lags_j): the terrain correlation between wheels, and with it
    # L, R, (E B~^T) and r^T E r, do not depend on speed.
    e_mat = jnp.exp(-alpha * jnp.abs(lags[:, None] - lags[None, :]))
    src = bt @ jnp.triu(e_mat).astype(bt.dtype)  # L_ai + B~_ai = sum_{j<=i} B~_aj E_ij
    x_o = 2.0 * jnp.einsum("ai,oai->oa", bt @ e_mat.astype(bt.dtype), q)
    var_h = jnp.einsum("oi,ij,oj->o", r_h, e_mat, r_h)

    # Conjugate modes contribute conjugate terms, so a pair (lambda, conj lambda) counts as
    # 2 Re of its first member; a pair of real modes needs both, but each in real arithmetic.
    # Slot k holds modes 2k and 2k+1 (see _paired_modes): the first in complex arithmetic,
    # weighted 2 (conjugate pair) or 1 (real pair); the second in real arithmetic, weighted
    # 0 or 1. This halves the complex work of a vehicle whose modes are all oscillatory.
    if nx % 2:  # odd order (a filter-extended system): one real mode more; pair it with a silent one
        lam = jnp.concatenate([lam, -jnp.ones(1, lam.dtype)])
        src, q, x_o = (jnp.concatenate([a, jnp.zeros(a.shape[:ax] + (1,) + a.shape[ax + 1:], a.dtype)], axis=ax)
                       for a, ax in ((src, 0), (q, 1), (x_o, 1)))
    first, second = slice(0, None, 2), slice(1, None, 2)
    lam1, src1, q1, x1 = lam[first], src[first], q[:, first], x_o[:, first]
    real_pair = jnp.imag(lam1) == 0
    w_first = jnp.where(real_pair, 1.0, 2.0)
    lam2 = jnp.real(lam[second])
    src2, q2, x2 = jnp.real(src[second]), jnp.real(q[:, second]), jnp.real(x_o[:, second])
    decay = jnp.exp(-alpha * steps)[None, :]  # e^{-beta Delta_i} = e^{-alpha (lag step)}: speed independent

    def per_speed(speed):
        beta = alpha * speed
        delta = (steps / speed)[None, :]
        y1 = _psi_outputs(*_step_factors(lam1[:, None], beta, delta, decay), src1, q1)
        var1 = jnp.real((1.0 / (lam1 - beta)) * (x1 + (4.0 * beta) * y1))  # (O, nx/2); one reciprocal per mode
        y2 = _psi_outputs(*_step_factors_real(lam2[:, None], beta, delta, decay), src2, q2)
        var2 = (x2 + (4.0 * beta) * y2) / (lam2 - beta)
        return jnp.sum(w_first * var1 + jnp.where(real_pair, var2, 0.0), axis=-1) + var_h

    var = jax.vmap(per_speed)(speeds)
    return var


def _psi_outputs(e_lam, psi, src, q):
    """y_oa = sum_i Psi_ai q_oai by the recurrence Psi_{i+1} = e^{lambda Delta_i} Psi_i + psi(Delta_i) src_i."""
    psi_sum, y = jnp.zeros_like(src[:, 0]), jnp.zeros(q.shape[:2], dtype=q.dtype)
    for i in range(src.shape[1] - 1):  # leading wheel first: Psi at wheel i + 1
        psi_sum = e_lam[:, i] * psi_sum + psi[:, i] * src[:, i]
        y = y + psi_sum * q[:, :, i + 1]
    return y


def _paired_modes(lam, v, w):
    """Reorder modes so that slots (2k, 2k+1) hold a conjugate pair or two real modes.

    LAPACK's geev returns each complex-conjugate pair consecutively (positive imaginary part
    first) and real eigenvalues with an imaginary part of exactly 0; a stable sort that moves
    the real ones to the end keeps every pair together and aligned on even positions. A real
    matrix of even order has an even number of real eigenvalues, so they pair up too (the
    caller pads an odd order with one silent real mode).
    """
    order = jnp.argsort(jnp.imag(lam) == 0, stable=True)
    return lam[order], v[:, order], w[order]
