"""Non-negative atoms for fitting a terrain spectrum by exponential components (ISO 8608, profiles).

A terrain model's autocorrelation is sum_k c_k exp(-a_k |ds|) (``model._terrain``). Fitted
spectra are built from two kinds of *atoms*, each a PSD that is non-negative by construction,
so that any non-negative combination of them (found by ``scipy.optimize.nnls``) is a valid
spectrum:

* the **Lorentzian** on pole a (one first-order component, c = 1 m^2): one-sided
  G(n) = 4 a / (a^2 + Omega^2) [m^3], Omega = 2 pi n [rad/m]; flat below a, n^-2 above it;
* the **pair** on adjacent poles a_i < a_j: the output of the second-order filter
  1 / ((p + a_i)(p + a_j)) driven by unit white noise, one-sided
  G(n) = 2 / ((a_i^2 + Omega^2)(a_j^2 + Omega^2)) [m^3 (rad/m)^4]: flat, n^-2 between the poles,
  n^-4 above a_j. Its exponential components have opposite signs
  (c_i = 1 / (2 a_i d s), c_j = -1 / (2 a_j d s), d = a_j - a_i, s = a_i + a_j),
  which is how a sum of exponentials follows slopes steeper than n^-2.

Lorentzians alone follow slopes 0 < w <= 2 (a positive mixture of n^-2 knees); with pairs the
slope may reach 4 (mixtures of n^-4 knees: the integral of p^g / (p^2 + Omega^2)^2 over the
knee positions p is proportional to Omega^(g - 3)). A combination is carried as the pole set a
and the white-noise intensity matrix Q [m^2 rad/m] of K Ornstein-Uhlenbeck components driven by
correlated noise, dh_k/ds = -a_k h_k + W_k, E[W W^T] = Q delta, h = sum_k h_k:

    Q = diag(2 a_k w_k)  +  sum_pairs v_p q_p q_p^T,   q_p = (e_i - e_j) / (a_j - a_i),

(w_k Lorentzian weights [m^2], v_p pair weights). The stationary covariance of the component
states is P_kl = Q_kl / (a_k + a_l) (from A P + P A + Q = 0 with A = diag(a)), so the profile's
autocorrelation is sum_k exp(-a_k |ds|) sum_l P_kl: c_k = sum_l Q_kl / (a_k + a_l). Q is
positive semi-definite (a sum of such terms), so the spectrum is non-negative at every
frequency, and it is what the Monte-Carlo simulator draws the correlated components from.
"""

from __future__ import annotations

import math

import numpy as np


def pole_grid(n1, n2, count):
    """``count`` log-spaced wave-numbers a [rad/m] from n1 / 30 to n2 x sqrt(10) (n in cycles/m): 1.5
    decades below a band, half a decade above it."""
    return 2 * np.pi * np.geomspace(n1 / 30.0, n2 * math.sqrt(10.0), int(count))


def atom_psd(n, a, pairs):
    """One-sided G(n) [m^3] of every atom at n [cycles/m]: (len(n), K) Lorentzians, then (K - 1) pairs if ``pairs``."""
    om2 = (2 * np.pi * np.asarray(n, dtype=float)[:, None]) ** 2
    lorentz = 4 * a[None, :] / (a[None, :] ** 2 + om2)
    if not pairs:
        return lorentz
    return np.hstack([lorentz, 2.0 / ((a[None, :-1] ** 2 + om2) * (a[None, 1:] ** 2 + om2))])


def components_from_atoms(weights, a, pairs):
    """(c [m^2], a [rad/m], Q [m^2 rad/m] or None) of a non-negative atom combination (module docstring).

    Poles that no atom uses are dropped. Without pairs the components are independent and
    non-negative, c = w and Q is None (the default of every terrain model).
    """
    weights = np.asarray(weights, dtype=float)
    k = a.size
    lorentz = weights[:k]
    if not pairs:
        keep = lorentz > 0
        return lorentz[keep], a[keep], None
    q = np.diag(2 * a * lorentz)
    for i, v in enumerate(weights[k:]):
        if v > 0:
            d = a[i + 1] - a[i]
            q[i, i] += v / d**2
            q[i + 1, i + 1] += v / d**2
            q[i, i + 1] -= v / d**2
            q[i + 1, i] -= v / d**2
    used = np.any(q != 0, axis=1)
    q, a = q[np.ix_(used, used)], a[used]
    return variances_from_intensity(a, q), a, q


def variances_from_intensity(a, q):
    """c_k = sum_l Q_kl / (a_k + a_l) [m^2]: the exponential components of correlated OU components."""
    return np.sum(q / (a[:, None] + a[None, :]), axis=1)


def component_psd(n, c, a):
    """One-sided G(n) [m^3] at n [cycles/m] of components (c [m^2], a [rad/m]), signs as given."""
    om2 = (2 * np.pi * np.atleast_1d(np.asarray(n, dtype=float))[:, None]) ** 2
    return (4 * a[None, :] / (a[None, :] ** 2 + om2)) @ c


# -- oscillatory atoms: a two-slope spectrum's kink ------------------------------------------------
#
# A spectrum with a kink (ISO 8608 two-slope: slope w1 below n0, w2 above) cannot be followed to
# 1 % by real-pole atoms: every knee they form has the fixed width of a first-order filter (about
# a decade), and their sums are smooth on that scale. Second-order atoms with complex poles
# (damping ratio zeta < 1) have knees as sharp as zeta makes them. On pole b [rad/m]:
#
#   low-pass   H(p) = 1 / (p^2 + 2 zeta b p + b^2),  one-sided G(n) = 2 / ((b^2 - Omega^2)^2 + (2 zeta b Omega)^2)
#   band-pass  H(p) = p / (p^2 + 2 zeta b p + b^2),  G(n) = 2 Omega^2 / ((b^2 - Omega^2)^2 + (2 zeta b Omega)^2)
#
# (G = 2 q |H(i Omega)|^2 for white noise of intensity q = 1 m^2 rad/m, the convention of the atoms
# above). Each is non-negative by construction, and each is one independent filter driven by its
# own white noise. Its autocorrelation is a conjugate pair of exponential components: with the
# poles p_pm = -zeta b pm i b sqrt(1 - zeta^2), the partial fractions H = sum r_k / (p - p_k) and
# a_k = -p_k, the filter is h = sum_k r_k z_k with z_k' = -a_k z_k + w (one real noise), so
# E[h(s) h(s + ds)] = sum_l c_l e^{-a_l |ds|}, c_l = sum_k q r_k r_l / (a_k + a_l): the formula of
# ``variances_from_intensity`` with the complex symmetric Q = q r r^T. The pair (c, a), (conj c,
# conj a) sums to a real correlation.

OSCILLATORY_ZETAS = (0.05, 0.1, 0.2, 0.35, 0.5, 0.7)
"""Damping ratios of the oscillatory atoms (dimensionless)."""


def oscillatory_atom_psd(n, b, zetas=OSCILLATORY_ZETAS):
    """One-sided G(n) [m^3] of the oscillatory atoms at n [cycles/m]: (len(n), 2 len(zetas) len(b)),
    ordered zeta-major, low-pass then band-pass per zeta (block comment above)."""
    om2 = (2 * np.pi * np.asarray(n, dtype=float)[:, None]) ** 2
    cols = []
    for z in zetas:
        den = (b[None, :] ** 2 - om2) ** 2 + (2 * z * b[None, :]) ** 2 * om2
        cols += [2.0 / den, 2.0 * om2 / den]
    return np.hstack(cols)


def oscillatory_atoms(weights, b, zetas=OSCILLATORY_ZETAS):
    """The used atoms as (kind, b [rad/m], zeta, q [m^2 rad/m]) from weights in the order of
    :func:`oscillatory_atom_psd` (kind "low" or "band")."""
    atoms = []
    k = 0
    for z in zetas:
        for kind in ("low", "band"):
            for bj in b:
                if weights[k] > 0:
                    atoms.append((kind, float(bj), float(z), float(weights[k])))
                k += 1
    return atoms


def oscillatory_components(atoms):
    """(c, a) complex [m^2], [rad/m]: two conjugate components per atom (block comment above)."""
    c_all, a_all = [], []
    for kind, b, z, q in atoms:
        root = b * math.sqrt(1.0 - z * z)
        p = np.array([complex(-z * b, root), complex(-z * b, -root)])
        r = 1.0 / np.array([p[0] - p[1], p[1] - p[0]])
        if kind == "band":
            r = r * p
        a = -p
        c = np.sum(q * r[:, None] * r[None, :] / (a[:, None] + a[None, :]), axis=0)
        c_all += list(c)
        a_all += list(a)
    return np.asarray(c_all, dtype=complex), np.asarray(a_all, dtype=complex)


def psd_factor(m):
    """F with F F^T = M for a symmetric positive semi-definite M (eigen-decomposition; rounding negatives -> 0)."""
    lam, v = np.linalg.eigh(0.5 * (m + m.T))
    return v * np.sqrt(np.clip(lam, 0.0, None))[None, :]


def shaping_filter(a_real, q_real, atoms):
    """Real shaping filter (A [rad/m], B, C) in distance: dz/ds = A z + B w(s), h = C z, w unit white noise.

    The real components first (A = -diag(a_k), B B^T = Q), then one companion block per
    oscillatory atom ([[0, 1], [-b^2, -2 zeta b]], B = [0, sqrt(q)], C = [1, 0] low-pass or
    [0, 1] band-pass). It is what the Monte-Carlo simulator draws such a profile from.
    """
    k = len(a_real)
    size = k + 2 * len(atoms)
    a_m, b_m, c_m = np.zeros((size, size)), np.zeros((size, k + len(atoms))), np.zeros(size)
    if k:
        a_m[:k, :k] = -np.diag(a_real)
        b_m[:k, :k] = psd_factor(q_real)
        c_m[:k] = 1.0
    for j, (kind, b, z, q) in enumerate(atoms):
        i = k + 2 * j
        a_m[i, i + 1] = 1.0
        a_m[i + 1, i], a_m[i + 1, i + 1] = -b * b, -2.0 * z * b
        b_m[i + 1, k + j] = math.sqrt(q)
        c_m[i if kind == "low" else i + 1] = 1.0
    return a_m, b_m, c_m
