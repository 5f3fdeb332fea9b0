"""Frequency-domain view: transfer functions with exact delays, output PSDs, and the
frequency-domain variance integral used as an independent check of the Lyapunov result.

Conventions: circular frequency omega [rad/s]; two-sided PSDs (integrate over -inf..inf, or
twice over 0..inf). Wheel i sees the leading wheel's profile delayed by tau_i = lag_i / V, so
with h_1(omega) the leading wheel's input, h_i = e^{-j omega tau_i} h_1 and

    y(omega) = [c_x (j omega I - F_X)^{-1} D_X + c_h] e(omega) h_1(omega),
    S_y(omega) = |H_y(omega)|^2 S_h(omega),       var(y) = int S_y d omega

(theory notes, s.4). Nothing here uses the Lyapunov solvers.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ..solvers._covariance import check_inputs
from .._errors import InvalidParameterError
from .._validate import check_omega as _check_omega
from .._validate import check_rows as _check_rows
from ..model._system import vehicle_state_space


def frequency_response(vehicle, speed, omega, rows):
    """Complex transfer function from the leading wheel's terrain input to the outputs.

    Args:
        vehicle: the design.
        speed: V [m/s], scalar, > 0.
        omega: circular frequencies [rad/s], shape (F,).
        rows: output rows (n_outputs, 3N+4) on the augmented state [X; h].

    Returns:
        H, complex, shape (F, n_outputs) [output units per m of terrain].
    """
    return _frequency_response(vehicle, jnp.asarray(speed, dtype=jnp.float64), jnp.asarray(omega, dtype=jnp.float64),
                               jnp.asarray(rows, dtype=jnp.float64))


@jax.jit
def _frequency_response(vehicle, speed, omega, rows):
    """:func:`frequency_response` as one compiled program (eagerly, the vmap would compile and run
    each of its operations on its own)."""
    fx, dx = vehicle_state_space(vehicle)
    nx = fx.shape[0]
    tau = vehicle.lag_distances / speed
    c_x, c_h = rows[:, :nx], rows[:, nx:]

    def one(w):
        e = jnp.exp(-1j * w * tau)
        x = jnp.linalg.solve(1j * w * jnp.eye(nx) - fx, dx @ e)
        return c_x @ x + c_h @ e

    return jax.vmap(one)(omega)


def output_psd(vehicle, terrain, speed, omega, rows, formulation="exact"):
    """Two-sided PSD of each output on a frequency grid [output units^2 s/rad], shape (F, n_outputs).

    Exact with the delays (only the exact formulation has a PSD: eq. (12) is not the
    covariance of any process, so ``formulation="paper"`` is refused).
    """
    speed, _ = check_inputs(vehicle, terrain, speed, formulation, stationary=True)
    if formulation != "exact":
        raise InvalidParameterError(f"output_psd exists for formulation='exact' only, got {formulation!r}")
    rows = _check_rows(vehicle, rows)
    omega = _check_omega(omega)
    h = frequency_response(vehicle, speed, omega, rows)
    return jnp.abs(h) ** 2 * terrain.psd(omega, speed)[:, None]


def frequency_domain_variance(vehicle, terrain, speed, rows, rtol=1e-10, weighting=None):
    """var(y) = 2 int_0^inf S_y(omega) d omega by adaptive quadrature (numpy/scipy only).

    The independent check of :func:`stationary_covariance`: it shares only the model
    (F_X, D_X, lags) with it, no solver. Slow (an adaptive integral per output); meant for
    verification, not for sweeps.

    Args:
        vehicle, terrain: as elsewhere; speed: V [m/s], scalar.
        rows: output rows (n_outputs, 3N+4) on the augmented state [X; h]. Outputs that feel
            the terrain directly (c_h != 0) converge slowly (their PSD decays like omega^-2).
        rtol: relative tolerance asked of ``scipy.integrate.quad``.
        weighting: optional function omega [rad/s] -> complex gain W(j omega) applied to every
            output (e.g. a frequency weighting written from its formula), so that the
            variance of the weighted output is returned.

    Returns:
        The variances as a numpy array, shape (n_outputs,) [output units^2].
    """
    from scipy import integrate  # here, not at import: scipy.integrate costs ~0.3 s of every start

    speed, _ = check_inputs(vehicle, terrain, speed, stationary=True)
    rows = np.asarray(_check_rows(vehicle, rows))
    fx, dx = (np.asarray(m) for m in vehicle_state_space(vehicle))
    nx = fx.shape[0]
    tau = np.asarray(vehicle.lag_distances) / float(speed)
    # the terrain's PSD from its exponential components, in numpy (model docstring: S_h of each
    # component is c_k / pi beta_k / (omega^2 + beta_k^2), beta_k = a_k V)
    # A model with oscillatory (complex) components: its PSD from its real shaping filter instead,
    # S_h(omega) = |C (j omega / V - A)^-1 B|^2 / (2 pi V), which does not use the components at all.
    filt = terrain.shaping_filter()
    speed_f = float(speed)
    if filt is None:
        c_k, a_k = (np.asarray(x, dtype=float) for x in terrain.exponential_components())
        beta = a_k * speed_f
        q = 2.0 * c_k * beta

        def terrain_psd(w):
            return float(np.sum(q / (2 * np.pi) / (w**2 + beta**2)))
    else:
        a_t, b_t, c_t = (np.asarray(m, dtype=float) for m in filt)
        lam_t, u_t = np.linalg.eig(a_t)  # distinct poles (one block per atom): C (s - A)^-1 B in modal form
        left, right = c_t @ u_t, np.linalg.solve(u_t, b_t)
        # break points at the filter's poles: modulus, and the half-power band of each resonance
        beta = np.concatenate([np.abs(lam_t), np.abs(lam_t.imag) + np.abs(lam_t.real),
                               np.clip(np.abs(lam_t.imag) - np.abs(lam_t.real), 0.0, None)]) * speed_f

        def terrain_psd(w):
            g = (left / (1j * (w / speed_f) - lam_t)) @ right
            return float(np.sum(np.abs(g) ** 2)) / (2 * np.pi * speed_f)
    lam = np.linalg.eigvals(fx)
    w_modes = np.sort(np.abs(lam.imag[lam.imag > 0]))
    w_top = 50.0 * max(float(np.max(np.abs(lam))), float(np.max(beta)))
    eye = np.eye(nx)
    # The state response at a frequency is the same for every output row, and quad asks each row's
    # integral at the same nodes first (same break points): solve once per frequency, reuse per row.
    responses = {}

    def response(w):
        hit = responses.get(w)
        if hit is None:
            e = np.exp(-1j * w * tau)
            x = np.linalg.solve(1j * w * eye - fx, dx @ e)
            hit = responses[w] = (x, e, None if weighting is None else weighting(w), terrain_psd(w))
        return hit

    def integrand(w, c):
        x, e, gain, s_h = response(w)
        y = c[:nx] @ x + c[nx:] @ e
        if gain is not None:
            y = y * gain
        return (abs(y) ** 2) * s_h

    breaks = np.unique(np.concatenate([[0.0], w_modes, beta, np.linspace(0, w_top, 400), [w_top]]))  # every row
    out = []
    for c in rows:
        total = 0.0
        for lo, hi in zip(breaks[:-1], breaks[1:]):
            val, _ = integrate.quad(integrand, lo, hi, args=(c,), epsabs=0.0, epsrel=rtol, limit=200)
            total += val
        # beyond 50x the fastest mode the integrand decays at least like omega^-4 (omega^-2
        # for outputs with c_h != 0): an absolute tolerance relative to the body suffices.
        with warnings.catch_warnings():  # the oscillating tail is tiny; quad's warning is noise
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            tail, _ = integrate.quad(integrand, w_top, np.inf, args=(c,), epsabs=1e-3 * rtol * abs(total),
                                     epsrel=rtol, limit=400)
        out.append(2.0 * (total + tail))
    return np.array(out)
