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
