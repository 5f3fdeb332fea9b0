"""Reproduction of the paper's study (section 3, Table 1, Figures 2-3) and a check of its claims.

Pure computation: nothing here prints or touches a file (the ``trackride reproduce`` command
and ``studies/paper_study.py`` write the outputs).

The study: the paper's 7-wheel vehicle (:func:`~trackride_jax.paper_vehicle`) at constant
speeds 1-18 m/s on terrain with alpha = 1.5 rad/m, for the 3 x 3 cases of Table 1
(sigma2 in {0.01, 0.02, 0.03} m^2, k_s in {85 675, 115 675, 145 675} N/m), in both
formulations: ``"exact"`` (the true stationary covariance) and ``"paper"`` (eq. 12 as printed).

Cost: the response of a linear model scales exactly with the terrain's standard deviation, so
each (formulation, stiffness) is solved once, at sigma2 = 1 m^2, for all speeds in one call, and
scaled by sqrt(sigma2): ``2 * len(stiffnesses)`` calls of
:func:`~trackride_jax.rms_hull_accelerations` for the whole grid. The Monte-Carlo comparison adds
two calls per Monte-Carlo speed (exact and eq. 12 at the lags the simulation actually used).

The paper's claims (section 3 and 4) that are checked:

(a) the rms accelerations increase with speed for every terrain variance and stiffness;
(b) below 2 m/s and above 14 m/s there is "hardly any difference" in rms accelerations for
    different terrain profiles and stiffness values;
(c) at the other speeds the difference is "marginal".

"Difference" is quantified as the relative spread ``max/min - 1`` of the rms across the cases
at one speed. "Hardly any" and "marginal" are read as spreads of at most ``hardly_tol``
(default 2 %) and ``marginal_tol`` (default 10 %); the spreads themselves are in the result, so
other readings can be checked from the numbers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._errors import InvalidParameterError, format_value
from ..verify._montecarlo import TimeHistory, monte_carlo_rms, simulate_time_history
from ..outputs._response import HullAccelerations, rms_hull_accelerations
from ..model._terrain import Terrain
from ..model._vehicle import paper_vehicle

FORMULATIONS = ("exact", "paper")
QUANTITIES = ("bounce", "pitch")
UNITS = {"bounce": "m/s^2", "pitch": "rad/s^2"}
FORMULATION_NAMES = {"exact": "exact", "paper": "eq. (12)"}

MC_BURN_IN = 5.0  # [s] initial transient discarded by every Monte-Carlo run

# A reduced grid for tests and quick looks (``trackride reproduce --quick``). It keeps speeds
# on both sides of the paper's 2 and 14 m/s boundaries and 10 m/s, where exact and eq. (12)
# differ by ~47 % in rms bounce.
QUICK_SETTINGS = dict(speeds=(1.0, 2.0, 6.0, 10.0, 14.0, 15.0, 18.0), mc_speeds=(10.0,), mc_runs=6,
                      mc_duration=30.0, history_duration=5.0)


class MonteCarloComparison(NamedTuple):
    """Monte-Carlo estimates for one case against both formulations.

    Arrays are shaped (n_mc_speeds, 2); the last axis is (bounce [m/s^2], pitch [rad/s^2]).

    Attributes:
        speeds: Monte-Carlo speeds [m/s], shape (M,).
        sigma2: terrain variance of the simulated case [m^2].
        k_s: suspension stiffness of the simulated case [N/m].
        rms: Monte-Carlo rms estimate [m/s^2 | rad/s^2].
        ci_low, ci_high: bounds of the two-sided confidence interval of the rms.
        exact: exact stationary rms with the lags the simulation used (``lags_used``).
        paper: eq. (12) rms with the same lags.
        covers_exact, covers_paper: bool, whether the interval contains that value.
        lags_used: wheel lags simulated at each speed [m], shape (M, N) (rounded to the grid).
        confidence: level of the intervals.
        runs: independent runs per speed.
        duration: simulated time per run [s], burn-in (``MC_BURN_IN``) included.
        seed: base seed (speed m uses ``seed + m``).
    """

    speeds: np.ndarray
    sigma2: float
    k_s: float
    rms: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    exact: np.ndarray
    paper: np.ndarray
    covers_exact: np.ndarray
    covers_paper: np.ndarray
    lags_used: np.ndarray
    confidence: float
    runs: int
    duration: float
    seed: int


class ClaimsCheck(NamedTuple):
    """The paper's claims (a)-(c) as data. Dicts are keyed formulation -> quantity.

    Attributes:
        speeds: the speeds of the grid [m/s], shape (V,).
        monotone: formulation -> quantity -> bool: claim (a), rms strictly increases from each
            grid speed to the next in all cases.
        decrease_intervals: formulation -> quantity -> tuple of (v_from, v_to) [m/s]: merged
            speed intervals over which the rms decreases in at least one case.
        decrease_by_stiffness: formulation -> quantity -> tuple (one per stiffness) of tuples
            of (v_from, v_to) [m/s]. Whether the rms decreases does not depend on sigma2.
        spread_all: formulation -> quantity -> array (V,): max/min - 1 of the rms over all
            sigma2 x stiffness cases at each speed [-].
        spread_stiffness: same over the stiffnesses at a fixed sigma2 (the largest over sigma2;
            it is the same for every sigma2, as the rms scales with sigma).
        spread_sigma2: same over the sigma2 values at a fixed stiffness (the largest over
            stiffnesses); for a linear model it is sqrt(max sigma2 / min sigma2) - 1 exactly.
        sigma_ratio: sqrt(max(sigma2s) / min(sigma2s)) [-] (sqrt(3) = 1.732 for the paper).
        sigma_ratio_deviation: largest |rms(max sigma2) / rms(min sigma2) / sigma_ratio - 1|
            over every formulation, quantity, stiffness and speed [-] (rounding only).
        outer: bool array (V,): the speeds of claim (b), v < low or v > high.
        low, high: the paper's boundaries of claim (b) [m/s] (2 and 14).
        hardly_tol, marginal_tol: the spreads read as "hardly any" and "marginal" difference.
        b_all, c_all: formulation -> bool: claims (b), (c) over all cases (terrain variance
            and stiffness), both quantities. (b): spread_all <= hardly_tol at every outer
            speed; (c): spread_all <= marginal_tol at every other speed.
        b_stiffness, c_stiffness: formulation -> bool: the same with spread_stiffness, i.e.
            the stiffness part of the claims only (the part a linear model can satisfy).
        outer_max, inner_max: formulation -> quantity -> (all, stiffness): the largest spread
            at outer speeds and at the other speeds.
        paper_over_exact: quantity -> array (V,): rms eq. (12) / rms exact at each speed (the
            same for every sigma2; the largest over stiffness).
    """

    speeds: np.ndarray
    monotone: dict
    decrease_intervals: dict
    decrease_by_stiffness: dict
    spread_all: dict
    spread_stiffness: dict
    spread_sigma2: dict
    sigma_ratio: float
    sigma_ratio_deviation: float
    outer: np.ndarray
    low: float
    high: float
    hardly_tol: float
    marginal_tol: float
    b_all: dict
    c_all: dict
    b_stiffness: dict
    c_stiffness: dict
    outer_max: dict
    inner_max: dict
    paper_over_exact: dict

    @property
    def monotone_holds(self) -> dict:
        """formulation -> bool: claim (a) for both quantities."""
        return {f: all(self.monotone[f].values()) for f in self.monotone}


class PaperStudy(NamedTuple):
    """Result of :func:`paper_study`. rms arrays are shaped (sigma2, stiffness, speed).

    Attributes:
        speeds: vehicle speeds V [m/s], shape (V,).
        sigma2s: terrain variances [m^2], shape (S,).
        stiffnesses: suspension stiffnesses k_s [N/m], shape (K,).
        alpha: terrain coefficient [rad/m].
        c_s: suspension damping [N s/m].
        exact: ``HullAccelerations(bounce [m/s^2], pitch [rad/s^2])``, each (S, K, V), exact.
        paper: the same under eq. (12) as printed.
        monte_carlo: :class:`MonteCarloComparison`, or None when no Monte-Carlo speeds.
        history: one simulated :class:`~trackride_jax.verify._montecarlo.TimeHistory` of the hull
            accelerations (case of the Monte-Carlo check), or None.
        history_speed: its speed [m/s] (None without a history).
        claims: :class:`ClaimsCheck`.
    """

    speeds: np.ndarray
    sigma2s: np.ndarray
    stiffnesses: np.ndarray
    alpha: float
    c_s: float
    exact: HullAccelerations
    paper: HullAccelerations
    monte_carlo: MonteCarloComparison | None
    history: TimeHistory | None
    history_speed: float | None
    claims: ClaimsCheck

    def rms(self, formulation: str, quantity: str) -> np.ndarray:
        """rms of ``quantity`` ("bounce" [m/s^2] | "pitch" [rad/s^2]) under ``formulation``
        ("exact" | "paper"), shape (S, K, V)."""
        if formulation not in FORMULATIONS:
            raise InvalidParameterError(f"formulation must be one of {list(FORMULATIONS)}, got {formulation!r}")
        if quantity not in QUANTITIES:
            raise InvalidParameterError(f"quantity must be one of {list(QUANTITIES)}, got {quantity!r}")
        return getattr(getattr(self, formulation), quantity)


# ----------------------------------------------------------------------------- validation


def _positive_vector(name, value, unit, *, allow_empty=False, increasing=False):
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a sequence of numbers [{unit}], got {value!r}") from None
    if arr.ndim == 0:
        arr = arr[None]
    if arr.ndim != 1:
        raise InvalidParameterError(f"{name} must be 1-D [{unit}], got shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise InvalidParameterError(f"{name} must contain at least one value [{unit}], got none")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise InvalidParameterError(f"{name} must be positive and finite [{unit}], got {format_value(arr)}")
    if increasing and np.any(np.diff(arr) <= 0):
        raise InvalidParameterError(f"{name} must be strictly increasing [{unit}], got {format_value(arr)}")
    return arr


def _positive_scalar(name, value, unit, *, allow_zero=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a number [{unit}], got {value!r}") from None
    if not (math.isfinite(x) and (x >= 0 if allow_zero else x > 0)):
        req = "non-negative" if allow_zero else "positive"
        raise InvalidParameterError(f"{name} must be {req} and finite [{unit}], got {value!r}")
    return x


def _integer(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < minimum:
        raise InvalidParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


# ----------------------------------------------------------------------------- claims


def _intervals(speeds, decreasing):
    """Merged (v_from, v_to) intervals from a bool mask over steps j -> j+1."""
    out = []
    for j in np.flatnonzero(decreasing):
        a, b = float(speeds[j]), float(speeds[j + 1])
        if out and out[-1][1] == a:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return tuple(out)


def _spread(x, axis):
    return np.max(x, axis=axis) / np.min(x, axis=axis) - 1.0


def check_claims(speeds, sigma2s, exact: HullAccelerations, paper: HullAccelerations, *,
                 low=2.0, high=14.0, hardly_tol=0.02, marginal_tol=0.10) -> ClaimsCheck:
    """Evaluate the paper's claims (a)-(c) on rms arrays shaped (sigma2, stiffness, speed).

    Args:
        speeds: strictly increasing speeds [m/s], shape (V,).
        sigma2s: terrain variances [m^2], shape (S,).
        exact, paper: ``HullAccelerations`` of arrays (S, K, V) [m/s^2, rad/s^2].
        low, high: claim (b)'s speed boundaries [m/s] (paper: 2 and 14).
        hardly_tol: largest relative spread read as "hardly any difference" [-].
        marginal_tol: largest relative spread read as a "marginal" difference [-].

    Returns:
        :class:`ClaimsCheck`.
    """
    speeds = np.asarray(speeds, dtype=np.float64)
    sigma2s = np.asarray(sigma2s, dtype=np.float64)
    hardly_tol = _positive_scalar("hardly_tol", hardly_tol, "-", allow_zero=True)
    marginal_tol = _positive_scalar("marginal_tol", marginal_tol, "-", allow_zero=True)
    low, high = float(low), float(high)
    if not low <= high:
        raise InvalidParameterError(f"low must not exceed high [m/s], got low={low!r}, high={high!r}")
    data = {"exact": exact, "paper": paper}
    outer = (speeds < low) | (speeds > high)
    inner = ~outer
    sigma_ratio = float(np.sqrt(sigma2s.max() / sigma2s.min()))
    i_max, i_min = int(np.argmax(sigma2s)), int(np.argmin(sigma2s))

    monotone, intervals, by_k = {}, {}, {}
    spread_all, spread_k, spread_s = {}, {}, {}
    outer_max, inner_max = {}, {}
    b_all, c_all, b_k, c_k = {}, {}, {}, {}
    deviation = 0.0
    for f in FORMULATIONS:
        monotone[f], intervals[f], by_k[f] = {}, {}, {}
        spread_all[f], spread_k[f], spread_s[f] = {}, {}, {}
        outer_max[f], inner_max[f] = {}, {}
        for q in QUANTITIES:
            x = np.asarray(getattr(data[f], q), dtype=np.float64)  # (S, K, V)
            dec = np.diff(x, axis=-1) <= 0.0  # (S, K, V-1)
            monotone[f][q] = bool(not dec.any())
            intervals[f][q] = _intervals(speeds, dec.any(axis=(0, 1)))
            by_k[f][q] = tuple(_intervals(speeds, dec[:, k].any(axis=0)) for k in range(x.shape[1]))
            flat = x.reshape(-1, x.shape[-1])
            spread_all[f][q] = _spread(flat, axis=0)
            spread_k[f][q] = _spread(x, axis=1).max(axis=0)
            spread_s[f][q] = _spread(x, axis=0).max(axis=0)
            deviation = max(deviation, float(np.max(np.abs(x[i_max] / x[i_min] / sigma_ratio - 1.0))))

            def _max(a, mask):
                return float(a[mask].max()) if mask.any() else float("nan")

            outer_max[f][q] = (_max(spread_all[f][q], outer), _max(spread_k[f][q], outer))
            inner_max[f][q] = (_max(spread_all[f][q], inner), _max(spread_k[f][q], inner))
        b_all[f] = all(bool(np.all(spread_all[f][q][outer] <= hardly_tol)) for q in QUANTITIES)
        c_all[f] = all(bool(np.all(spread_all[f][q][inner] <= marginal_tol)) for q in QUANTITIES)
        b_k[f] = all(bool(np.all(spread_k[f][q][outer] <= hardly_tol)) for q in QUANTITIES)
        c_k[f] = all(bool(np.all(spread_k[f][q][inner] <= marginal_tol)) for q in QUANTITIES)
    ratio = {q: (np.asarray(getattr(paper, q)) / np.asarray(getattr(exact, q))).max(axis=(0, 1)) for q in QUANTITIES}
    return ClaimsCheck(speeds, monotone, intervals, by_k, spread_all, spread_k, spread_s, sigma_ratio, deviation,
                       outer, low, high, hardly_tol, marginal_tol, b_all, c_all, b_k, c_k, outer_max, inner_max,
                       ratio)


# ----------------------------------------------------------------------------- the study


def paper_study(speeds=np.arange(1, 19), sigma2s=(0.01, 0.02, 0.03), stiffnesses=(85675.0, 115675.0, 145675.0),
                alpha=1.5, c_s=22520.0, mc_speeds=(3.0, 10.0, 16.0), mc_runs=8, mc_duration=60.0, seed=0, *,
                mc_sigma2=0.01, mc_k_s=115675.0, history_speed=10.0, history_duration=10.0,
                low=2.0, high=14.0, hardly_tol=0.02, marginal_tol=0.10) -> PaperStudy:
    """Run the paper's study: the 3 x 3 cases of Table 1 over a speed range, both formulations,
    a Monte-Carlo check of one case, and the claims check. Pure computation.

    Args:
        speeds: vehicle speeds V [m/s], strictly increasing (paper: 1-18).
        sigma2s: terrain variances [m^2] (paper Table 1: 0.01, 0.02, 0.03).
        stiffnesses: suspension stiffnesses k_s [N/m], the same on all wheels (Table 1).
        alpha: terrain coefficient [rad/m] (paper: 1.5).
        c_s: suspension damping [N s/m] (paper: 22 520).
        mc_speeds: speeds [m/s] of the Monte-Carlo check; empty for none.
        mc_runs: independent runs per Monte-Carlo speed (>= 2).
        mc_duration: simulated time per run [s], including a 5 s burn-in.
        seed: integer seed of the simulations (reproducible results).
        mc_sigma2: terrain variance of the Monte-Carlo case [m^2].
        mc_k_s: suspension stiffness of the Monte-Carlo case [N/m].
        history_speed: speed [m/s] of the simulated time history (same case); None for none.
        history_duration: length of the time history [s] (after the burn-in).
        low, high, hardly_tol, marginal_tol: the claims check, see :func:`check_claims`.

    Returns:
        :class:`PaperStudy`.

    Raises:
        InvalidParameterError: a parameter is out of range (the message names it).
    """
    speeds = _positive_vector("speeds", speeds, "m/s", increasing=True)
    sigma2s = _positive_vector("sigma2s", sigma2s, "m^2")
    stiffnesses = _positive_vector("stiffnesses", stiffnesses, "N/m")
    alpha = _positive_scalar("alpha", alpha, "rad/m")
    c_s = _positive_scalar("c_s", c_s, "N s/m")
    mc_speeds = _positive_vector("mc_speeds", mc_speeds, "m/s", allow_empty=True)
    mc_runs = _integer("mc_runs", mc_runs, 2)
    mc_duration = _positive_scalar("mc_duration", mc_duration, "s")
    if mc_duration <= MC_BURN_IN + 1.0:
        raise InvalidParameterError(
            f"mc_duration must exceed the {MC_BURN_IN} s burn-in by at least 1 s [s], got {mc_duration!r}")
    seed = _integer("seed", seed, 0)
    mc_sigma2 = _positive_scalar("mc_sigma2", mc_sigma2, "m^2")
    mc_k_s = _positive_scalar("mc_k_s", mc_k_s, "N/m")
    if history_speed is not None:
        history_speed = _positive_scalar("history_speed", history_speed, "m/s")
        history_duration = _positive_scalar("history_duration", history_duration, "s")

    # The grid: one call per (formulation, stiffness) at unit variance, scaled by sigma.
    unit = Terrain(1.0, alpha)
    scale = np.sqrt(sigma2s)[:, None, None]
    grids = {}
    for f in FORMULATIONS:
        b, p = [], []
        for k in stiffnesses:
            res = rms_hull_accelerations(paper_vehicle(k_s=float(k), c_s=c_s), unit, speeds, formulation=f)
            b.append(np.asarray(res.bounce))
            p.append(np.asarray(res.pitch))
        grids[f] = HullAccelerations(scale * np.stack(b)[None], scale * np.stack(p)[None])

    # Monte-Carlo check of one case, compared at the lags the simulation actually used.
    vehicle = paper_vehicle(k_s=mc_k_s, c_s=c_s)
    terrain = Terrain(mc_sigma2, alpha)
    mc = None
    if mc_speeds.size:
        rows = {name: [] for name in ("rms", "ci_low", "ci_high", "exact", "paper", "lags")}
        confidence = 0.95
        for m, v in enumerate(mc_speeds):
            est = monte_carlo_rms(vehicle, terrain, float(v), runs=mc_runs, duration=mc_duration,
                                  burn_in=MC_BURN_IN, seed=seed + m, confidence=confidence)
            used = vehicle.replace(lags=np.asarray(est.lags_used, dtype=np.float64))
            for f in FORMULATIONS:
                r = rms_hull_accelerations(used, terrain, np.array([v]), formulation=f)
                rows[f].append([float(r.bounce[0]), float(r.pitch[0])])
            rows["rms"].append(np.asarray(est.rms))
            rows["ci_low"].append(np.asarray(est.ci_low))
            rows["ci_high"].append(np.asarray(est.ci_high))
            rows["lags"].append(np.asarray(est.lags_used))
            confidence = est.confidence
        arr = {name: np.asarray(val, dtype=np.float64) for name, val in rows.items()}

        def covers(x):
            return (arr["ci_low"] <= x) & (x <= arr["ci_high"])

        mc = MonteCarloComparison(mc_speeds, mc_sigma2, mc_k_s, arr["rms"], arr["ci_low"], arr["ci_high"],
                                  arr["exact"], arr["paper"], covers(arr["exact"]), covers(arr["paper"]),
                                  arr["lags"], float(confidence), mc_runs, mc_duration, seed)

    history = None
    if history_speed is not None:
        history = simulate_time_history(vehicle, terrain, history_speed, duration=history_duration,
                                        burn_in=MC_BURN_IN, seed=seed)

    claims = check_claims(speeds, sigma2s, grids["exact"], grids["paper"], low=low, high=high,
                          hardly_tol=hardly_tol, marginal_tol=marginal_tol)
    return PaperStudy(speeds, sigma2s, stiffnesses, alpha, c_s, grids["exact"], grids["paper"], mc, history,
                      history_speed, claims)


# ----------------------------------------------------------------------------- report


def _fmt_intervals(iv) -> str:
    if not iv:
        return "none"
    return ", ".join(f"{a:g}→{b:g}" for a, b in iv)


def _pct(x) -> str:
    return f"{100.0 * x:.1f} %"


def _yes(flag) -> str:
    return "holds" if flag else "fails"


def claims_headline(result: PaperStudy) -> str:
    """A few lines summarising the claims check (plain text)."""
    c = result.claims
    lines = []
    mono = c.monotone_holds
    a = f"(a) rms increases with speed: exact {_yes(mono['exact'])}, eq. (12) {_yes(mono['paper'])}"
    if not mono["exact"]:
        a += (f"; exact rms decreases over {_fmt_intervals(c.decrease_intervals['exact']['bounce'])} m/s (bounce), "
              f"{_fmt_intervals(c.decrease_intervals['exact']['pitch'])} m/s (pitch)")
    if mono["paper"] and not mono["exact"]:
        a += " -> holds only under eq. (12)"
    lines.append(a)
    lines.append(
        f"(b)/(c) terrain variance: cannot hold for a linear model, rms scales with sigma "
        f"(ratio {c.sigma_ratio:.3f} between sigma2={result.sigma2s.max():g} and {result.sigma2s.min():g} m^2 "
        f"at every speed); spread over all {result.sigma2s.size * result.stiffnesses.size} cases >= "
        f"{_pct(min(min(c.spread_all[f][q]) for f in FORMULATIONS for q in QUANTITIES))}")
    for f in FORMULATIONS:
        lines.append(
            f"(b)/(c) stiffness only, {FORMULATION_NAMES[f]}: (b) {_yes(c.b_stiffness[f])} "
            f"(max spread at v<{c.low:g} or v>{c.high:g} m/s: bounce {_pct(c.outer_max[f]['bounce'][1])}, "
            f"pitch {_pct(c.outer_max[f]['pitch'][1])}; tol {_pct(c.hardly_tol)}), "
            f"(c) {_yes(c.c_stiffness[f])} (max spread otherwise: bounce {_pct(c.inner_max[f]['bounce'][1])}, "
            f"pitch {_pct(c.inner_max[f]['pitch'][1])}; tol {_pct(c.marginal_tol)})")
    mc = result.monte_carlo
    if mc is not None:
        lines.append(
            f"Monte-Carlo ({mc.confidence:.0%} CI, {mc.runs} runs): covers exact in "
            f"{int(mc.covers_exact.sum())}/{mc.covers_exact.size}, covers eq. (12) in "
            f"{int(mc.covers_paper.sum())}/{mc.covers_paper.size} (speed, quantity) pairs")
    return "\n".join(lines)


def paper_study_report(result: PaperStudy) -> str:
    """The study and its claims check as Markdown text (units in every table header)."""
    c = result.claims
    s2, ks, v = result.sigma2s, result.stiffnesses, result.speeds
    mono = c.monotone_holds
    out = []
    w = out.append
    w("# Reproduction of *Stationary response of a military tracked vehicle*\n")
    w("## Setup\n")
    w(f"- Vehicle: the paper's 7-wheel half vehicle (section 2.1), lags = printed b_i, "
      f"c_s = {result.c_s:g} N s/m.")
    w(f"- Terrain: alpha = {result.alpha:g} rad/m; sigma2 = {', '.join(f'{x:g}' for x in s2)} m^2.")
    w(f"- Suspension stiffness k_s = {', '.join(f'{x:g}' for x in ks)} N/m (all wheels).")
    w(f"- Speeds: {', '.join(f'{x:g}' for x in v)} m/s.")
    w("- Formulations: **exact** = the stationary covariance of the model (all wheel pairs, each with "
      "its own lag); **eq. (12)** = the paper's Lyapunov forcing as printed (adjacent pairs only, lags "
      "measured from the leading wheel).")
    w("- rms values were solved once per formulation and stiffness at sigma2 = 1 m^2 and scaled by "
      "sqrt(sigma2), which is exact for this linear model.")
    w("- The paper prints no numbers for Figures 2 and 3, so magnitudes cannot be compared with it; "
      "only the claims in its text are checked.\n")
    w("## Headline\n")
    w("```\n" + claims_headline(result) + "\n```\n")

    w("## Claim (a): rms accelerations increase with speed in every case\n")
    if mono["paper"] and not mono["exact"]:
        w("**This claim holds only under eq. (12).** With the exact stationary covariance the rms "
          "accelerations rise to a maximum and then fall over a range of speeds before rising again.\n")
    elif mono["paper"] and mono["exact"]:
        w("The claim holds under both formulations on this grid.\n")
    elif mono["exact"]:
        w("The claim holds under the exact formulation but not under eq. (12).\n")
    else:
        w("The claim fails under both formulations.\n")
    w("| formulation | quantity | k_s [N/m] | increases at every step | speed intervals of decrease [m/s] | "
      "max rms at | max rms (sigma2 = %g m^2) |" % s2.min())
    w("|---|---|---|---|---|---|---|")
    i_min = int(np.argmin(s2))
    for f in FORMULATIONS:
        for q in QUANTITIES:
            for k_i, k in enumerate(ks):
                x = result.rms(f, q)[i_min, k_i]
                iv = c.decrease_by_stiffness[f][q][k_i]
                w(f"| {FORMULATION_NAMES[f]} | {q} | {k:g} | {'yes' if not iv else 'no'} | {_fmt_intervals(iv)} | "
                  f"{v[np.argmax(x)]:g} m/s | {x.max():.4g} {UNITS[q]} |")
    w("")
    w("Whether the rms decreases does not depend on sigma2 (the rms scales with sigma), so one row per "
      "stiffness covers all terrain variances.\n")

    w("## Claims (b) and (c): differences between terrain profiles and stiffness values\n")
    w(f"Paper: below {c.low:g} m/s and above {c.high:g} m/s there is hardly any difference in rms "
      "accelerations for different terrain profiles and stiffness values; at other speeds the difference "
      "is marginal. Difference is measured as the relative spread max/min - 1 across the cases at one "
      f"speed; \"hardly any\" is read as <= {_pct(c.hardly_tol)}, \"marginal\" as <= {_pct(c.marginal_tol)}.\n")
    w(f"**Regarding terrain variance, claims (b) and (c) cannot hold for a linear model, in either "
      f"formulation**: the response is linear in the terrain elevation, so the rms scales exactly with "
      f"sigma. The rms ratio between sigma2 = {s2.max():g} and {s2.min():g} m^2 is sqrt({s2.max() / s2.min():g}) "
      f"= {c.sigma_ratio:.4f} at every speed, for bounce and pitch, in both formulations (largest deviation "
      f"from it in the computed numbers: {c.sigma_ratio_deviation:.1e}). The spread across terrain profiles "
      f"is therefore {_pct(c.sigma_ratio - 1)} at every speed, and the spread across all "
      f"{s2.size * ks.size} cases is at least that.\n")
    w("Verdicts (both quantities):\n")
    w("| formulation | (b) all cases | (c) all cases | (b) stiffness only | (c) stiffness only |")
    w("|---|---|---|---|---|")
    for f in FORMULATIONS:
        w(f"| {FORMULATION_NAMES[f]} | {_yes(c.b_all[f])} | {_yes(c.c_all[f])} | {_yes(c.b_stiffness[f])} | "
          f"{_yes(c.c_stiffness[f])} |")
    w("")
    for f in FORMULATIONS:
        parts = []
        for q in QUANTITIES:
            parts.append(f"{q}: outer speeds up to {_pct(c.outer_max[f][q][1])}, other speeds up to "
                         f"{_pct(c.inner_max[f][q][1])}")
        w(f"- Stiffness spread, {FORMULATION_NAMES[f]}: " + "; ".join(parts) + ".")
    only12 = [lab for lab, flags in (("(b) stiffness only", c.b_stiffness), ("(c) stiffness only", c.c_stiffness))
              if flags["paper"] and not flags["exact"]]
    if only12:
        w(f"- **{', '.join(only12)}: holds only under eq. (12).**")
    w("")
    w("Relative spread at each speed (all = over all cases; k_s = over stiffness at fixed sigma2):\n")
    w("| speed [m/s] | region | exact bounce all | exact bounce k_s | exact pitch all | exact pitch k_s | "
      "eq.(12) bounce all | eq.(12) bounce k_s | eq.(12) pitch all | eq.(12) pitch k_s |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    for j, vj in enumerate(v):
        cells = []
        for f in FORMULATIONS:
            for q in QUANTITIES:
                cells += [_pct(c.spread_all[f][q][j]), _pct(c.spread_stiffness[f][q][j])]
        region = "outer (b)" if c.outer[j] else "other (c)"
        w(f"| {vj:g} | {region} | " + " | ".join(cells) + " |")
    w("")

    w("## Exact vs eq. (12)\n")
    w("Ratio rms eq. (12) / rms exact (largest over stiffness; independent of sigma2):\n")
    w("| speed [m/s] | bounce | pitch |")
    w("|---|---|---|")
    for j, vj in enumerate(v):
        w(f"| {vj:g} | {c.paper_over_exact['bounce'][j]:.3f} | {c.paper_over_exact['pitch'][j]:.3f} |")
    w("")

    mc = result.monte_carlo
    if mc is not None:
        w("## Monte-Carlo check\n")
        w(f"Case sigma2 = {mc.sigma2:g} m^2, k_s = {mc.k_s:g} N/m; {mc.runs} independent runs of "
          f"{mc.duration:g} s (first {MC_BURN_IN:g} s discarded) per speed, seed {mc.seed}; "
          f"{mc.confidence:.0%} confidence intervals. Exact and eq. (12) values are evaluated with the lags the "
          "simulation used (rounded to its distance grid).\n")
        w("| speed [m/s] | quantity | MC rms | CI low | CI high | exact | eq. (12) | CI covers exact | "
          "CI covers eq. (12) |")
        w("|---|---|---|---|---|---|---|---|---|")
        for m, vm in enumerate(mc.speeds):
            for qi, q in enumerate(QUANTITIES):
                w(f"| {vm:g} | {q} [{UNITS[q]}] | {mc.rms[m, qi]:.4f} | {mc.ci_low[m, qi]:.4f} | "
                  f"{mc.ci_high[m, qi]:.4f} | {mc.exact[m, qi]:.4f} | {mc.paper[m, qi]:.4f} | "
                  f"{'yes' if mc.covers_exact[m, qi] else 'no'} | {'yes' if mc.covers_paper[m, qi] else 'no'} |")
        w("")
        w(f"The intervals cover the exact value in {int(mc.covers_exact.sum())} of {mc.covers_exact.size} "
          f"cases and the eq. (12) value in {int(mc.covers_paper.sum())} of {mc.covers_paper.size}. "
          "(At 95 % confidence about 1 interval in 20 misses the true value by chance.)\n")
    return "\n".join(out)
