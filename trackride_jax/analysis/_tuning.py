"""Suspension tuning: per-wheel k_s and c_s that minimise a ride-comfort cost, with optax.

The problem (all quantities exact within the stationary framework, no simulation):

    minimise over p = (k, c):
        cost(p) = C(p) / C(p_0) + mu * sum_j max(0, g_j(p) + m)^2

* **Comfort** ``C(p) = sum_t sum_s w_t w_s M_ts(p)``: the weighted mean, over the speeds s of a
  :class:`MissionProfile` (``w_s``: share of driving time at that speed) and over one or
  several terrains t (``w_t``: share of time on that terrain), of a mean-square comfort
  measure ``M_ts``. Both weight sets are normalised to sum 1, so C is the mean square of the
  comfort signal over the whole mission. ``p_0`` is the baseline vehicle: the comfort part
  of the cost is 1 at the baseline. The measures (``measure=``):

  - ``"hull"``: ``M = E[y_h''^2] + r^2 E[theta_h''^2]`` [m^2/s^4], the paper's unweighted hull
    bounce and pitch accelerations at the C.G. combined with a length r [m] (``pitch_length``;
    default the hull's radius of gyration ``sqrt(I_h / m_h)``: then M is the mean over the hull
    mass of the mean-square vertical acceleration E[(y_h'' + x theta_h'')^2], because the
    hull's first mass moment about the C.G. is zero and its second is I_h).
  - ``"iso"``: ``M = mean over stations of a_wk^2 (+ k_e^2 a_we^2)`` [m^2/s^4]: ISO 2631-1
    Wk-weighted vertical acceleration at the station(s) (``station``), plus, when
    ``iso_pitch_factor`` k_e [m/rad] is given, the We-weighted pitch acceleration with that
    multiplying factor (the standard's root-sum-of-squares combination of axes; ISO 2631-1
    clause 8.2 lists k = 0.40 m/rad for pitch on a seat surface).
  - ``"absorbed_power"``: ``M = mean over stations of the absorbed power`` [W] (Pradko-Lee,
    vertical; see :func:`trackride_jax.absorbed_power`). Already a mean square.

* **Constraints** ``g_j <= 0``, at every speed of the mission and every terrain (the weights
  do not matter for constraints), each normalised to be dimensionless:

  - suspension travel, per wheel: ``3 sigma_d,i / L_i - 1`` (``travel_limit`` L [m]; the
    3-sigma deflection stays inside the travel);
  - road holding, per wheel: ``sigma_F,i / (f F_static,i) - 1`` (``load_fraction`` f; the rms
    dynamic wheel load through k_w stays below a fraction of the static load of the design,
    :func:`trackride_jax.static_wheel_loads`).

  They are handled by a smooth exterior quadratic penalty, summed over every (terrain, speed,
  wheel) item: weight ``mu`` (``penalty_weight``, default 1e3) and a safety margin ``m``
  (``constraint_margin``, default 0.01) that moves the target 1 % inside the limit, so that
  the penalised optimum (which sits about ``1/mu`` outside its target) meets the true limit.
  The penalty is zero on the feasible side and continuously differentiable; an infeasible
  baseline is allowed (the penalty then dominates the first steps).
  After tuning, :class:`ConstraintReport` states each constraint as met/violated with its
  margin, from the exact metrics of the tuned design.

* **Bounds** ``k_lo < k < k_hi``, ``c_lo < c < c_hi`` (positive, manufacturable): removed by a
  box map from an unconstrained position u, per parameter
  ``log p = log p_lo + (log p_hi - log p_lo) * sigmoid(u)``, so every iterate is inside the
  bounds, positive, and the optimiser steps in relative (logarithmic) terms. The gradient
  norm that the stopping rule reads is taken in u (it vanishes at an active bound).

Parametrisations (``parametrisation=``): ``"independent"`` (one k and one c per wheel),
``"shared"`` (one k and one c for all wheels), ``"grouped"`` (one k and one c per group of
wheel indices in ``groups``, e.g. ``[[0, 1], [2, 3, 4], [5, 6]]``). Wheels in
``undamped_wheels`` keep ``c = 0`` (no damper, no parameter); by default these are the
wheels whose baseline ``c_s`` is 0.

Speed. The cost evaluates all speeds and terrains in one vectorised call: one covariance per
distinct terrain ``alpha``, all speeds at once, and every output (comfort, deflections, wheel
loads) read from the same covariance. With ``solver="auto"`` (the default, as everywhere in the
package) that is, per design and inside the compiled cost, the core's closed modal form where it
is exact and the core's block elimination otherwise
(``trackride_jax.solvers._covariance.variance_with_status``). Block elimination (the fallback, or
``"bartels-stewart"`` / ``"kronecker"``) has forcing exponentials (``_forcing.expm_fixed``) that
get two problem-level settings: a fixed power-of-2 balancing of the baseline's forcing
matrix (a ~100x smaller norm, so fewer squarings) and a static number of squarings sized
for every design within the bounds (``_balance_and_squarings``). The values agree with the
public metric functions to ~1e-12 and the gradient with finite differences to 1e-6 (both
tested, on both paths).

A parametrisation that cannot represent the baseline exactly (e.g. ``"shared"`` for wheels
with different k_s) starts from the geometric mean over each group, so its first cost is
close to, not exactly, 1.

Everything here is pure (no files, no printing); :func:`tune` runs the optimiser.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import InvalidParameterError, format_value, is_concrete, require_x64
from ..model._system import filtered_system, hull_acceleration_rows, static_wheel_loads, vehicle_state_space
from ..model._terrain import Terrain, TerrainModel, check_terrain_model
from ..model._vehicle import Vehicle
from ..outputs._registry import (FILTERS, OUTPUTS, dynamic_wheel_load_rows, get_output, pitch_acceleration_row,
                                 resolve_stations, station_acceleration_rows, suspension_deflection_rows)
from ..solvers._covariance import check_stationary, output_variance_of_blocks
from ..solvers._forcing import squarings_for
from ..solvers._lyapunov import get_solver

__all__ = ["MissionProfile", "TuningProblem", "TuningMetrics", "ConstraintStatus", "ConstraintReport",
           "TuningHistory", "StepInfo", "TuningResult", "tune", "MEASURES", "PARAMETRISATIONS", "OPTIMIZERS",
           "DEFAULT_K_BOUNDS", "DEFAULT_C_BOUNDS"]

MEASURES = ("hull", "iso", "absorbed_power")
PARAMETRISATIONS = ("independent", "shared", "grouped")
OPTIMIZERS = ("adam", "lbfgs")
DEFAULT_K_BOUNDS = (5.0e4, 5.0e5)  # N/m: brackets the paper's 85-146 kN/m torsion bars
DEFAULT_C_BOUNDS = (2.0e3, 1.0e5)  # N s/m: brackets the paper's 22.5 kN s/m dampers
DEFAULT_SPEEDS = tuple(float(v) for v in range(1, 19))  # m/s, the paper's range
MEASURE_UNITS = {"hull": "m/s^2", "iso": "m/s^2", "absorbed_power": "W"}


def measure_unit(measure: str) -> str:
    """Unit of a comfort measure's reported value: one of :data:`MEASURES` or a registry output."""
    return MEASURE_UNITS[measure] if measure in MEASURE_UNITS else get_output(measure).unit


def _measure_spec(measure):
    """None for the combined measures (:data:`MEASURES`), else the registry output named ``measure``."""
    if measure in MEASURES:
        return None
    if isinstance(measure, str) and measure in OUTPUTS:
        return OUTPUTS[measure]
    raise InvalidParameterError(f"unknown measure {measure!r}; valid choices are {list(MEASURES)} or a registry "
                                f"output {list(OUTPUTS)}")
ADAM_B2 = 0.9  # short memory of the squared gradient: the huge penalty gradients of an infeasible start fade fast
STOP_REASONS = ("max_steps", "gtol", "ftol", "callback", "interrupted", "non_finite")


# -- validation helpers -----------------------------------------------------------------------

def _weights(name, weights, n):
    """Non-negative finite weights of length n with a positive sum, normalised to sum 1."""
    if weights is None:
        return np.full(n, 1.0 / n)
    try:
        w = np.asarray(weights, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a sequence of numbers, got {weights!r}") from None
    if w.shape != (n,):
        raise InvalidParameterError(f"{name} must have {n} entries (one per item), got {w.size}: {format_value(w)}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidParameterError(f"{name} must be non-negative and finite, got {format_value(w)}")
    if not w.sum() > 0:
        raise InvalidParameterError(f"{name} must have a positive sum, got {format_value(w)}")
    return w / w.sum()


def _bounds(name, bounds, unit):
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a pair (lower, upper) [{unit}], got {bounds!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise InvalidParameterError(
            f"{name} must satisfy 0 < lower < upper, both finite [{unit}], got {(lo, hi)!r}")
    return lo, hi


def _positive(name, value, unit, allow_none=True, shape=None):
    if value is None:
        if allow_none:
            return None
        raise InvalidParameterError(f"{name} is required [{unit}]")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a positive number [{unit}], got {value!r}") from None
    if shape is not None and arr.ndim != 0 and arr.shape != shape:
        raise InvalidParameterError(f"{name} must be a scalar or have shape {shape} [{unit}], got shape {arr.shape}")
    if shape is None and arr.ndim != 0:
        raise InvalidParameterError(f"{name} must be a scalar [{unit}], got {format_value(arr)}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise InvalidParameterError(f"{name} must be positive and finite [{unit}], got {format_value(arr)}")
    return arr


def _choice(name, value, choices):
    if value not in choices:
        raise InvalidParameterError(f"unknown {name} {value!r}; valid choices are {list(choices)}")
    return value


# -- mission ------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class MissionProfile:
    """Speeds driven on a mission and the share of time spent at each.

    Args:
        speeds: speeds V [m/s], 1-D, positive and finite (default 1, 2, ..., 18 m/s).
        weights: share of driving time at each speed (dimensionless, >= 0, positive sum; any
            scale, normalised to sum 1). Default: uniform.

    Attributes:
        speeds: float64 array [m/s]; shares: normalised weights (sum 1).

    Raises:
        InvalidParameterError: empty or non-positive speeds, weights of the wrong length,
            negative or non-finite, or summing to 0.
    """

    speeds: Any = DEFAULT_SPEEDS
    weights: Any = None

    def __post_init__(self):
        try:
            speeds = np.asarray(self.speeds, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"speeds must be numbers [m/s], got {self.speeds!r}") from None
        if speeds.size == 0:
            raise InvalidParameterError("speeds must contain at least one speed [m/s], got an empty sequence")
        if not np.all(np.isfinite(speeds) & (speeds > 0)):
            raise InvalidParameterError(f"speeds must be positive and finite [m/s], got {format_value(speeds)}")
        object.__setattr__(self, "speeds", speeds)
        object.__setattr__(self, "shares", _weights("weights", self.weights, speeds.size))

    def __hash__(self):
        return hash((self.speeds.tobytes(), self.shares.tobytes()))

    def __eq__(self, other):
        return (isinstance(other, MissionProfile) and np.array_equal(self.speeds, other.speeds)
                and np.array_equal(self.shares, other.shares))


_EXTRA_SQUARINGS = 1  # head-room over the squarings the bound designs need (norms may grow 2x)


# -- the problem --------------------------------------------------------------------------------

class _Static(NamedTuple):
    """Hashable structure of a problem (jit static argument)."""

    measure: str
    n_wheels: int
    n_stations: int
    has_we: bool
    solver: Any  # carries max_squarings, sized for every design within the bounds
    spec: Any = None  # the registry output of a registry measure (None for hull / iso / absorbed_power)
    one_component: bool = True  # every terrain has one exponential component (a gather, no weight matrix)


def _output_blocks(static, vehicle, stations):
    """(rows, filter) blocks: hull (2), deflection (N), wheel load (N), then the measure's filtered rows."""
    blocks = [(hull_acceleration_rows(vehicle), None), (suspension_deflection_rows(vehicle), None),
              (dynamic_wheel_load_rows(vehicle), None)]
    if static.measure == "iso":
        blocks.append((station_acceleration_rows(vehicle, stations), FILTERS["wk"]))
        if static.has_we:
            blocks.append((pitch_acceleration_row(vehicle), FILTERS["we"]))
    elif static.measure == "absorbed_power":
        blocks.append((station_acceleration_rows(vehicle, stations), FILTERS["absorbed_power"]))
    elif static.spec is not None:  # any registry output
        spec = static.spec
        blocks.append((spec.rows(vehicle, stations), None if spec.filter is None else FILTERS[spec.filter]))
    return blocks


def _variances(static, data, vehicle):
    """Variances of every output, shape (T, S, n_out) (terrain, speed, output) in SI units^2."""
    fx, dx = vehicle_state_space(vehicle)
    fx_ext, dx_ext, rows = filtered_system(fx, dx, _output_blocks(static, vehicle, data["stations"]))

    def per_alpha(alpha):  # modal: the closed form; other solvers: the balanced, sized block elimination
        return output_variance_of_blocks(fx_ext, dx_ext, vehicle.lag_distances, alpha, data["speeds"], rows,
                                         "exact", static.solver, balance=data["balance"])

    unit = jax.vmap(per_alpha)(data["alphas"])  # (A, S, O): unit components, one per distinct wave-number
    if static.one_component:
        var = data["sigma2s"][:, None, None] * unit[data["alpha_index"]]
    else:  # terrain t = sum_a W[t, a] (unit component a): the response is linear in the correlation
        var = jnp.tensordot(data["component_weights"], unit, axes=1)
    return jnp.maximum(var, 0.0)


class _Parts(NamedTuple):
    cost: jax.Array
    comfort: jax.Array  # normalised (1 at the baseline)
    penalty: jax.Array
    travel: jax.Array  # worst 3 sigma_d / L over wheels, speeds, terrains (0 if unconstrained)
    load: jax.Array  # worst sigma_F / (f F_static) (0 if unconstrained)


def _evaluate_vehicle(static, data, vehicle):
    """All metrics of a design (jittable): a dict of arrays."""
    n = static.n_wheels
    var = _variances(static, data, vehicle)
    bounce_v, pitch_v = var[..., 0], var[..., 1]
    defl = jnp.sqrt(var[..., 2:2 + n])
    load = jnp.sqrt(var[..., 2 + n:2 + 2 * n])
    extra = var[..., 2 + 2 * n:]
    if static.measure == "hull":
        ms = bounce_v + data["pitch_length"] ** 2 * pitch_v
    elif static.measure == "iso":
        k = static.n_stations
        ms = jnp.mean(extra[..., :k], axis=-1)
        if static.has_we:
            ms = ms + data["iso_pitch_factor"] ** 2 * extra[..., k]
    elif static.measure == "absorbed_power":
        ms = jnp.mean(extra, axis=-1)
    else:  # a registry output: the mean (or max) over its rows of the reported value squared
        spec = static.spec
        scale = 1.0 if spec.scale is None else spec.scale(vehicle) ** (1 if spec.mean_square else 2)
        rows_ms = extra / scale
        ms = jnp.max(rows_ms, axis=-1) if spec.reduce == "max" else jnp.mean(rows_ms, axis=-1)
    mission = jnp.sum(data["terrain_weights"][:, None] * data["speed_weights"][None, :] * ms)
    comfort = mission / data["baseline_comfort"]
    static_load = static_wheel_loads(vehicle)
    ratio = load / static_load
    # an absent constraint has an infinite limit: ratio 0, never penalised (no recompile either way)
    travel_g = 3.0 * defl / data["travel_limit"]
    load_g = ratio / data["load_fraction"]
    penalty = (jnp.sum(jnp.maximum(travel_g - 1.0 + data["margin"], 0.0) ** 2)
               + jnp.sum(jnp.maximum(load_g - 1.0 + data["margin"], 0.0) ** 2))
    penalty = data["penalty_weight"] * penalty
    return dict(ms=ms, mission=mission, comfort=comfort, penalty=penalty, cost=comfort + penalty,
                bounce=jnp.sqrt(bounce_v), pitch=jnp.sqrt(pitch_v), deflection=defl, load_ratio=ratio,
                static_load=static_load, travel_g=jnp.max(travel_g), load_g=jnp.max(load_g))


def _position_to_values(data, u):
    """Physical parameter values [N/m ..., N s/m ...] from the unconstrained position u."""
    return jnp.exp(data["log_lo"] + data["log_span"] * jax.nn.sigmoid(u))


def _values_to_vehicle(static, data, values):
    n_k = data["k_map"].shape[1]
    k = data["k_map"] @ values[:n_k]
    c = data["c_map"] @ values[n_k:] if data["c_map"].shape[1] else jnp.zeros(static.n_wheels)
    return data["baseline"].replace(k_s=k, c_s=c)


def _objective_values(static, data, values):
    out = _evaluate_vehicle(static, data, _values_to_vehicle(static, data, values))
    return out["cost"], _Parts(out["cost"], out["comfort"], out["penalty"], out["travel_g"], out["load_g"])


def _objective(static, data, u):
    return _objective_values(static, data, _position_to_values(data, u))


@functools.partial(jax.jit, static_argnums=0)
def _cost_at_position(static, data, u):
    return _objective(static, data, u)[0]


@functools.partial(jax.jit, static_argnums=0)
def _cost_at_values(static, data, values):
    return _objective_values(static, data, values)[0]


@functools.partial(jax.jit, static_argnums=0)
def _objective_log_and_grad(static, data, log_values):
    f = lambda x: _objective_values(static, data, jnp.exp(x))[0]
    return jax.value_and_grad(f)(log_values)


@functools.partial(jax.jit, static_argnums=0)
def _forcing_matrix_jit(static, vehicle, stations, beta):
    """[[F_ext, D_ext 1], [0, -beta]]: the forcing exponentials' matrix with all terrain inputs at 1."""
    fx, dx = vehicle_state_space(vehicle)
    fx_ext, dx_ext, _ = filtered_system(fx, dx, _output_blocks(static, vehicle, stations))
    nx = fx_ext.shape[0]
    m = jnp.zeros((nx + 1, nx + 1))
    return m.at[:nx, :nx].set(fx_ext).at[:nx, nx].set(dx_ext.sum(axis=1)).at[nx, nx].set(-beta)


_PARAMETER_KEYS = ("k_map", "c_map", "log_lo", "log_span")  # not needed to evaluate a design


def _evaluate(static, data, vehicle):
    """Metrics of a design; the parametrisation's arrays are left out of the jit key."""
    return _evaluate_jit(static, {k: v for k, v in data.items() if k not in _PARAMETER_KEYS}, vehicle)


@functools.partial(jax.jit, static_argnums=0)
def _evaluate_jit(static, data, vehicle):
    return _evaluate_vehicle(static, data, vehicle)


def _rows_norm(m):
    return float(np.max(np.sum(np.abs(np.asarray(m)), axis=0)))


class TuningMetrics(NamedTuple):
    """Exact metrics of one design on the problem's mission (arrays are numpy).

    Attributes:
        speeds: mission speeds [m/s], shape (S,).
        comfort: the measure per terrain and speed, shape (T, S): rms [m/s^2] for ``"hull"``
            (sqrt of bounce^2 + (r pitch)^2) and ``"iso"``, absorbed power [W] for
            ``"absorbed_power"``.
        mission_comfort: the mission value of the measure: sqrt of the weighted mean square
            [m/s^2] (hull, iso) or weighted mean power [W].
        comfort_cost: C / C_baseline (1 at the baseline, dimensionless).
        penalty: the constraint penalty (dimensionless); cost: comfort_cost + penalty.
        bounce, pitch: rms hull bounce [m/s^2] and pitch [rad/s^2] acceleration at the C.G.,
            shape (T, S).
        deflection: rms suspension deflection [m], shape (T, S, N).
        load_ratio: rms dynamic wheel load / static load (dimensionless), shape (T, S, N).
        static_load: static wheel loads of the design [N], shape (N,).
    """

    speeds: np.ndarray
    comfort: np.ndarray
    mission_comfort: float
    comfort_cost: float
    penalty: float
    cost: float
    bounce: np.ndarray
    pitch: np.ndarray
    deflection: np.ndarray
    load_ratio: np.ndarray
    static_load: np.ndarray


class ConstraintStatus(NamedTuple):
    """One constraint at its worst speed and terrain.

    Attributes:
        kind: ``"travel"`` (3 sigma deflection [m] vs travel limit [m]) or ``"wheel_load"``
            (rms dynamic / static load vs the fraction, dimensionless).
        wheel: wheel index (0 = leading wheel).
        value, limit: worst value and its limit (units as ``kind``).
        margin: 1 - value / limit (positive: met, with that relative room; negative: violated).
        met: value <= limit.
        speed: speed of the worst value [m/s]; terrain: index of its terrain.
    """

    kind: str
    wheel: int
    value: float
    limit: float
    margin: float
    met: bool
    speed: float
    terrain: int


class ConstraintReport(NamedTuple):
    """Met/violated constraints of a design.

    Attributes:
        items: one :class:`ConstraintStatus` per constrained wheel and kind.
        all_met: True when every constraint is met (True when there are none).
        at_bounds: names of parameters within 1 % (in log scale) of a bound.
    """

    items: tuple
    all_met: bool
    at_bounds: tuple

    def lines(self) -> list[str]:
        """Human-readable lines (one per constraint)."""
        units = {"travel": "m", "wheel_load": ""}
        out = []
        for it in self.items:
            what = "3-sigma travel" if it.kind == "travel" else "rms dynamic / static load"
            unit = units[it.kind]
            out.append(f"{'met     ' if it.met else 'VIOLATED'} wheel {it.wheel}: {what} {it.value:.4g}{unit} "
                       f"<= {it.limit:.4g}{unit}, margin {100 * it.margin:+.2f} % (worst at {it.speed:g} m/s, "
                       f"terrain {it.terrain})")
        if not self.items:
            out.append("no constraints")
        for name in self.at_bounds:
            out.append(f"note: {name} is at a bound")
        return out


class TuningProblem:
    """A suspension-tuning problem: the cost, its constraints, bounds and parametrisation.

    Everything is validated eagerly here (a bad setting raises ``InvalidParameterError``, a
    ``ValueError``, naming the parameter and its value); the baseline is evaluated once to
    normalise the comfort. The cost functions are jittable and exactly differentiable.

    Args:
        vehicle: the baseline design (its k_s, c_s are the starting point; every other field
            stays as given).
        terrains: one :class:`~trackride_jax.Terrain` or a sequence (default: the paper's
            sigma2 = 0.01 m^2, alpha = 1.5 rad/m).
        mission: a :class:`MissionProfile` (default: 1-18 m/s, uniform), or a sequence of
            speeds [m/s] (uniform shares).
        terrain_weights: share of time on each terrain (>= 0, positive sum; default uniform).
        measure: ``"hull"``, ``"iso"`` or ``"absorbed_power"`` (see the module docstring), or the name of
            any registry output (``trackride_jax.OUTPUTS``): then M is the mean over its rows (the
            largest for a ``reduce="max"`` output) of the reported value squared (of the value itself
            for a mean-square output such as ``"absorbed_power"``).
        pitch_length: r [m] of the ``"hull"`` measure, > 0; default sqrt(I_h / m_h).
        station: station(s) of the ``"iso"`` / ``"absorbed_power"`` measures: x [m from the
            C.G., rearwards +] or a name (as :func:`trackride_jax.rms_station_acceleration`).
        iso_pitch_factor: k_e [m/rad] adding We-weighted pitch to ``"iso"`` (None: vertical only).
        travel_limit: suspension travel L [m], > 0, scalar or one per wheel; None: no constraint.
        load_fraction: f, > 0: rms dynamic wheel load <= f * static load; None: no constraint.
        k_bounds: (lower, upper) suspension stiffness [N/m], 0 < lower < upper (default
            ``DEFAULT_K_BOUNDS`` = 50-500 kN/m). The model has no static sag: comfort alone
            drives k to the lower bound, so set it to what the hull's static deflection allows.
        c_bounds: (lower, upper) damping of damped wheels [N s/m], 0 < lower < upper (default
            ``DEFAULT_C_BOUNDS`` = 2-100 kN s/m).
        parametrisation: ``"independent"``, ``"shared"`` or ``"grouped"``.
        groups: for ``"grouped"``: a sequence of non-empty sequences of wheel indices
            (0 = leading wheel) covering every wheel exactly once.
        undamped_wheels: wheel indices with no damper (c fixed at 0); default: the wheels whose
            baseline c_s is 0.
        penalty_weight: mu of the quadratic penalty (> 0, dimensionless; default 1e3).
        constraint_margin: m, the relative safety margin of the penalty target (0 <= m < 1;
            default 0.01).
        solver: ``"auto"`` (default), ``"modal"``, ``"bartels-stewart"`` or ``"kronecker"``.
            ``"auto"`` decides per design, inside the compiled cost, as everywhere in the
            package (:class:`~trackride_jax.Auto`): the closed form in modal coordinates (no
            matrix exponential, no Lyapunov solve; fastest) where the filter-extended system's
            eigenbasis is well conditioned and its modes distinct (ISO weightings at several
            stations, or Wk with We, share their band-limiting poles and repeat eigenvalues),
            block elimination with a balanced, sized forcing otherwise (Bartels-Stewart on a
            CPU, Kronecker on accelerators). ``"modal"`` always takes the closed form and gives
            NaN where it cannot be exact. Same results to rounding. On a CPU whose cores are shared, the
            Kronecker operator's LU (324 x 324 for seven wheels) goes through multi-threaded
            LAPACK and slows down several-fold.

    Raises:
        InvalidParameterError: any invalid setting; also a baseline k_s / c_s outside the
            bounds. NotStationaryError: the baseline has no stationary response.
    """

    def __init__(self, vehicle: Vehicle, terrains=None, mission=None, *, terrain_weights=None, measure="hull",
                 pitch_length=None, station=0.0, iso_pitch_factor=None, travel_limit=None, load_fraction=None,
                 k_bounds=DEFAULT_K_BOUNDS, c_bounds=DEFAULT_C_BOUNDS, parametrisation="independent", groups=None,
                 undamped_wheels=None, penalty_weight=1.0e3, constraint_margin=1.0e-2, solver="auto"):
        require_x64()
        if not isinstance(vehicle, Vehicle) or not is_concrete(vehicle):
            raise InvalidParameterError(
                f"vehicle must be a concrete trackride_jax.Vehicle, got {type(vehicle).__name__}")
        if vehicle.wheel_x.ndim != 1:
            raise InvalidParameterError("vehicle must be a single design, not a stacked one")
        n = vehicle.n_wheels
        # terrains and mission
        if terrains is None:
            terrains = (Terrain(0.01, 1.5),)
        elif isinstance(terrains, TerrainModel):
            terrains = (terrains,)
        terrains = tuple(terrains)
        if not terrains or not all(isinstance(t, TerrainModel) for t in terrains):
            raise InvalidParameterError(
                f"terrains must be a terrain model (e.g. Terrain) or a non-empty sequence of them, got {terrains!r}")
        for i, t in enumerate(terrains):
            check_terrain_model(t, f"terrains[{i}]")
            if not float(t.variance) > 0:
                what = "sigma2" if isinstance(t, Terrain) else "the variance"
                raise InvalidParameterError(f"{what} of every terrain must be positive [m^2], got {float(t.variance)!r}")
        if mission is None:
            mission = MissionProfile()
        elif not isinstance(mission, MissionProfile):
            mission = MissionProfile(mission)
        self.vehicle = vehicle
        self.terrains = terrains
        self.mission = mission
        self.terrain_weights = _weights("terrain_weights", terrain_weights, len(terrains))
        # measure
        self.measure_spec = _measure_spec(measure)
        self.measure = measure
        if pitch_length is None:
            pitch_length = math.sqrt(float(vehicle.hull_pitch_inertia) / float(vehicle.hull_mass))
        self.pitch_length = float(_positive("pitch_length", pitch_length, "m", allow_none=False))
        self.station = station
        stations = np.asarray(resolve_stations(vehicle, station), dtype=float)
        if iso_pitch_factor is not None:
            iso_pitch_factor = float(_positive("iso_pitch_factor", iso_pitch_factor, "m/rad"))
        self.iso_pitch_factor = iso_pitch_factor
        # constraints
        travel = _positive("travel_limit", travel_limit, "m", shape=(n,))
        self.travel_limit = None if travel is None else np.broadcast_to(travel, (n,)).astype(float)
        fraction = _positive("load_fraction", load_fraction, "dimensionless")
        self.load_fraction = None if fraction is None else float(fraction)
        self.penalty_weight = float(_positive("penalty_weight", penalty_weight, "dimensionless", allow_none=False))
        margin = float(constraint_margin) if np.ndim(constraint_margin) == 0 else math.nan
        if not (math.isfinite(margin) and 0 <= margin < 1):
            raise InvalidParameterError(f"constraint_margin must be in [0, 1), got {constraint_margin!r}")
        self.constraint_margin = margin
        # bounds, parametrisation
        self.k_bounds = _bounds("k_bounds", k_bounds, "N/m")
        self.c_bounds = _bounds("c_bounds", c_bounds, "N s/m")
        self.parametrisation = _choice("parametrisation", parametrisation, PARAMETRISATIONS)
        self.groups = self._groups(parametrisation, groups, n)
        self.undamped_wheels = self._undamped(undamped_wheels, vehicle, n)
        damped = [i for i in range(n) if i not in self.undamped_wheels]
        k_groups = self.groups
        c_groups = [[i for i in g if i in damped] for g in self.groups]
        c_groups = [g for g in c_groups if g]
        self.k_groups, self.c_groups = tuple(map(tuple, k_groups)), tuple(map(tuple, c_groups))
        k_map = np.zeros((n, len(k_groups)))
        for j, g in enumerate(k_groups):
            k_map[list(g), j] = 1.0
        c_map = np.zeros((n, len(c_groups)))
        for j, g in enumerate(c_groups):
            c_map[list(g), j] = 1.0
        self.parameter_names = tuple(self._name("k_s", g, n) for g in k_groups) + tuple(
            self._name("c_s", g, n) for g in c_groups)
        self.parameter_units = ("N/m",) * len(k_groups) + ("N s/m",) * len(c_groups)
        lo = np.array([self.k_bounds[0]] * len(k_groups) + [self.c_bounds[0]] * len(c_groups))
        hi = np.array([self.k_bounds[1]] * len(k_groups) + [self.c_bounds[1]] * len(c_groups))
        self.lower, self.upper = lo, hi
        self.solver = get_solver(solver)
        # data (dynamic jit arguments)
        # terrains as exponential components: one unit solve per distinct wave-number, weighted per terrain
        components = [tuple(np.asarray(x, dtype=float) for x in t.exponential_components()) for t in terrains]
        one_component = all(a.shape == (1,) for _, a in components)
        alphas, index = np.unique(np.concatenate([a for _, a in components]), return_inverse=True)
        weights = np.zeros((len(terrains), alphas.size))
        start = 0
        for t, (c, a) in enumerate(components):
            np.add.at(weights[t], index[start:start + a.size], c)
            start += a.size
        f64 = lambda x: np.asarray(x, dtype=np.float64)  # strongly typed: no recompiles when values change
        data = dict(
            speeds=f64(mission.speeds), speed_weights=f64(mission.shares), alphas=f64(alphas),
            alpha_index=np.asarray(index.reshape(-1) if one_component else np.zeros(len(terrains)), dtype=np.int64),
            sigma2s=f64([float(c[0]) for c, _ in components] if one_component else np.ones(len(terrains))),
            component_weights=f64(weights), terrain_weights=f64(self.terrain_weights),
            stations=f64(stations), pitch_length=f64(self.pitch_length), iso_pitch_factor=f64(iso_pitch_factor or 0.0),
            travel_limit=f64(self.travel_limit if travel is not None else np.full(n, np.inf)),
            load_fraction=f64(self.load_fraction or np.inf), margin=f64(margin),
            penalty_weight=f64(self.penalty_weight),
            baseline_comfort=f64(1.0), k_map=f64(k_map), c_map=f64(c_map), log_lo=f64(np.log(lo)),
            log_span=f64(np.log(hi) - np.log(lo)), balance=np.ones(1))
        data = {key: jnp.asarray(value) for key, value in data.items()}
        data["baseline"] = vehicle
        self._data = data
        self._static = _Static(self.measure, n, len(stations), iso_pitch_factor is not None and self.measure == "iso",
                               self.solver, self.measure_spec, one_component)
        # starting point: the baseline projected on the parametrisation (checked in bounds)
        self.initial_values = self._project(vehicle)
        base_design = self.vehicle_from_values(self.initial_values)
        check_stationary(vehicle)
        check_stationary(base_design)
        balance, squarings = self._balance_and_squarings(stations, alphas)
        data["balance"] = jnp.asarray(np.asarray(balance, dtype=np.float64))
        self.solver = dataclasses.replace(self.solver, max_squarings=squarings)
        self._static = self._static._replace(solver=self.solver)
        base = _evaluate(self._static, data, vehicle)
        if not float(base["mission"]) > 0:
            raise InvalidParameterError("the baseline comfort measure is zero: nothing to tune")
        static_load = np.asarray(base["static_load"])
        if (fraction is not None) and not np.all(static_load > 0):
            raise InvalidParameterError(
                f"load_fraction needs positive static wheel loads, got {format_value(static_load)} N")
        data["baseline_comfort"] = jnp.asarray(np.asarray(base["mission"], dtype=np.float64))
        self.baseline_comfort = float(base["mission"])
        self.baseline_metrics = self.evaluate(vehicle)

    # -- construction helpers
    @staticmethod
    def _groups(parametrisation, groups, n):
        if parametrisation != "grouped":
            if groups is not None:
                raise InvalidParameterError(
                    f"groups is only used with parametrisation='grouped', got groups={groups!r} with "
                    f"parametrisation={parametrisation!r}")
            return [[i] for i in range(n)] if parametrisation == "independent" else [list(range(n))]
        if groups is None:
            raise InvalidParameterError("parametrisation='grouped' needs groups (lists of wheel indices), got None")
        try:
            groups = [[int(i) for i in g] for g in groups]
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"groups must be a sequence of sequences of wheel indices, got {groups!r}") from None
        flat = [i for g in groups for i in g]
        if any(len(g) == 0 for g in groups) or sorted(flat) != list(range(n)):
            raise InvalidParameterError(
                f"groups must be non-empty and cover every wheel 0..{n - 1} exactly once, got {groups!r}")
        return groups

    @staticmethod
    def _undamped(undamped, vehicle, n):
        if undamped is None:
            return tuple(int(i) for i in np.nonzero(np.asarray(vehicle.c_s) == 0)[0])
        try:
            undamped = sorted({int(i) for i in undamped})
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"undamped_wheels must be a sequence of wheel indices, got {undamped!r}") from None
        if any(i < 0 or i >= n for i in undamped):
            raise InvalidParameterError(f"undamped_wheels must be wheel indices in 0..{n - 1}, got {undamped!r}")
        if len(undamped) == n:
            raise InvalidParameterError(f"undamped_wheels lists every wheel {undamped!r}: the vehicle would have "
                                        "no damping and no stationary response")
        return tuple(undamped)

    @staticmethod
    def _name(field, group, n):
        if len(group) == n and n > 1:
            return field
        return f"{field}[{','.join(str(i) for i in group)}]"

    def _project(self, vehicle):
        """Values of the parameters that represent ``vehicle`` (geometric mean over each group)."""
        k = np.asarray(vehicle.k_s, dtype=float)
        c = np.asarray(vehicle.c_s, dtype=float)
        values = []
        for field, arr, groups in (("k_s", k, self.k_groups), ("c_s", c, self.c_groups)):
            for g in groups:
                vals = arr[list(g)]
                if not np.all(vals > 0):
                    raise InvalidParameterError(
                        f"{field} of wheel(s) {list(g)} must be positive to start from, got {format_value(vals)}"
                        + (" (give undamped_wheels for wheels without a damper)" if field == "c_s" else ""))
                values.append(float(np.exp(np.mean(np.log(vals)))))
        values = np.array(values)
        for i, name in enumerate(self.parameter_names):
            if not self.lower[i] < values[i] < self.upper[i]:
                bname = "k_bounds" if name.startswith("k") else "c_bounds"
                raise InvalidParameterError(
                    f"{name} = {values[i]!r} [{self.parameter_units[i]}] of the starting design lies outside "
                    f"{bname} = {(float(self.lower[i]), float(self.upper[i]))!r}; widen {bname}")
        return values

    def _balance_and_squarings(self, stations, alphas):
        """Fixed balancing of the forcing exponentials and the static number of squarings.

        The balancing T (powers of 2, scipy ``matrix_balance``) is that of the baseline's
        (n_x + 1)-square forcing matrix; the squarings bound the needs of the baseline and of
        the stiffest, most damped design in the bounds at the longest time lag, plus head-room.
        """
        from scipy.linalg import matrix_balance

        n = self.vehicle.n_wheels
        big = self.vehicle.replace(k_s=np.full(n, self.k_bounds[1]), c_s=np.full(n, self.c_bounds[1]))
        beta = float(np.max(alphas)) * float(np.max(self.mission.speeds))
        lags = np.asarray(self.vehicle.lag_distances)
        delta = float(np.max(np.diff(lags))) / float(np.min(self.mission.speeds))
        scale, worst = None, 0.0
        for v in (self.vehicle, big):
            m = np.asarray(_forcing_matrix_jit(self._static, v, jnp.asarray(stations), beta))
            if scale is None:
                _, (scale, _) = matrix_balance(m, permute=False, separate=True)
            balanced = m * scale[None, :] / scale[:, None]
            worst = max(worst, _rows_norm(balanced) * delta)
        return np.asarray(scale, dtype=float), squarings_for(worst) + _EXTRA_SQUARINGS

    # -- public API
    @property
    def n_params(self) -> int:
        """Number of tuned parameters."""
        return len(self.parameter_names)

    @property
    def static(self):
        """Hashable structure of the problem (for jit)."""
        return self._static

    @property
    def data(self):
        """The problem's arrays (a PyTree; pass with :attr:`static` to the module's jitted kernels)."""
        return self._data

    def position_from_values(self, values) -> np.ndarray:
        """Unconstrained position u from parameter values (inside the bounds) [N/m, N s/m]."""
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != (self.n_params,):
            raise InvalidParameterError(f"values must have {self.n_params} entries {list(self.parameter_names)}, "
                                        f"got shape {values.shape}")
        if not np.all((values > self.lower) & (values < self.upper)):
            raise InvalidParameterError(f"values must lie strictly inside the bounds, got {format_value(values)} "
                                        f"(lower {format_value(self.lower)}, upper {format_value(self.upper)})")
        x = (np.log(values) - np.log(self.lower)) / (np.log(self.upper) - np.log(self.lower))
        return np.log(x) - np.log1p(-x)

    def position_from_vehicle(self, vehicle: Vehicle) -> np.ndarray:
        """Unconstrained position of a design (projected on the parametrisation; must be in bounds)."""
        return self.position_from_values(self._project(vehicle))

    def values_from_position(self, u):
        """Parameter values [N/m for k_s, N s/m for c_s] at position u (jittable)."""
        return _position_to_values(self._data, jnp.asarray(u, dtype=jnp.float64))

    def vehicle_from_values(self, values) -> Vehicle:
        """The design with these parameter values (k_s, c_s per the parametrisation; jittable)."""
        return _values_to_vehicle(self._static, self._data, jnp.asarray(values, dtype=jnp.float64))

    def vehicle_from_position(self, u) -> Vehicle:
        """The design at position u (jittable)."""
        return self.vehicle_from_values(self.values_from_position(u))

    def initial_position(self) -> np.ndarray:
        """Position of the baseline (projected on the parametrisation)."""
        return self.position_from_values(self.initial_values)

    def objective(self, u):
        """The cost at unconstrained position u: scalar, dimensionless (jitted, differentiable)."""
        return _cost_at_position(self._static, self._data, jnp.asarray(u, dtype=jnp.float64))

    def objective_from_values(self, values):
        """The cost as a function of the parameter values [N/m, N s/m] (jitted, differentiable)."""
        return _cost_at_values(self._static, self._data, jnp.asarray(values, dtype=jnp.float64))

    def objective_log_and_grad(self, log_values):
        """(cost, d cost / d log values) for log parameter values (numpy in, jax out; jitted).

        The same cost in the same parametrisation, for an outside optimiser with box bounds
        ``log(lower) <= log values <= log(upper)`` (e.g. scipy L-BFGS-B).
        """
        return _objective_log_and_grad(self._static, self._data, jnp.asarray(log_values, dtype=jnp.float64))

    def evaluate(self, vehicle: Vehicle) -> TuningMetrics:
        """Exact metrics of any design with the baseline's structure (eager, numpy out)."""
        if not isinstance(vehicle, Vehicle) or vehicle.n_wheels != self.vehicle.n_wheels:
            raise InvalidParameterError("vehicle must be a Vehicle with the baseline's number of wheels")
        out = jax.device_get(_evaluate(self._static, self._data, vehicle))
        ms = np.asarray(out["ms"])
        rms = self.measure != "absorbed_power" and not (self.measure_spec is not None and self.measure_spec.mean_square)
        mission = float(out["mission"])
        return TuningMetrics(np.asarray(self.mission.speeds), np.sqrt(ms) if rms else ms,
                             math.sqrt(mission) if rms else mission, float(out["comfort"]), float(out["penalty"]),
                             float(out["cost"]), np.asarray(out["bounce"]), np.asarray(out["pitch"]),
                             np.asarray(out["deflection"]), np.asarray(out["load_ratio"]),
                             np.asarray(out["static_load"]))

    def constraint_report(self, metrics: TuningMetrics, values=None) -> ConstraintReport:
        """Each constraint's worst value over speeds and terrains, met/violated, with its margin."""
        items = []
        speeds = np.asarray(self.mission.speeds)

        def worst(arr, i):
            flat = arr[..., i]
            t, s = np.unravel_index(int(np.argmax(flat)), flat.shape)
            return float(flat[t, s]), float(speeds[s]), int(t)

        if self.travel_limit is not None:
            for i in range(self.vehicle.n_wheels):
                v, sp, t = worst(3.0 * metrics.deflection, i)
                lim = float(self.travel_limit[i])
                items.append(ConstraintStatus("travel", i, v, lim, 1.0 - v / lim, v <= lim, sp, t))
        if self.load_fraction is not None:
            for i in range(self.vehicle.n_wheels):
                v, sp, t = worst(metrics.load_ratio, i)
                lim = self.load_fraction
                items.append(ConstraintStatus("wheel_load", i, v, lim, 1.0 - v / lim, v <= lim, sp, t))
        at_bounds = ()
        if values is not None:
            x = (np.log(values) - np.log(self.lower)) / (np.log(self.upper) - np.log(self.lower))
            at_bounds = tuple(n for n, xi in zip(self.parameter_names, x) if xi < 0.01 or xi > 0.99)
        return ConstraintReport(tuple(items), all(it.met for it in items), at_bounds)

    def settings(self) -> dict:
        """The settings as plain Python values (for checkpoints: a resume must use the same)."""
        return dict(measure=self.measure, parametrisation=self.parametrisation,
                    k_groups=[list(g) for g in self.k_groups], c_groups=[list(g) for g in self.c_groups],
                    k_bounds=list(self.k_bounds), c_bounds=list(self.c_bounds),
                    speeds=[float(v) for v in self.mission.speeds],
                    speed_weights=[float(w) for w in self.mission.shares],
                    terrains=[[float(t.sigma2), float(t.alpha)] if isinstance(t, Terrain) else
                              [type(t).__name__] + [[float(x) for x in np.asarray(part)] for part in
                                                    t.exponential_components()] for t in self.terrains],
                    terrain_weights=[float(w) for w in self.terrain_weights],
                    travel_limit=None if self.travel_limit is None else [float(x) for x in self.travel_limit],
                    load_fraction=self.load_fraction, pitch_length=self.pitch_length,
                    stations=[float(x) for x in np.asarray(self._data["stations"])],
                    iso_pitch_factor=self.iso_pitch_factor, penalty_weight=self.penalty_weight,
                    constraint_margin=self.constraint_margin, parameter_names=list(self.parameter_names))


# -- optimiser ----------------------------------------------------------------------------------

class TuningHistory(NamedTuple):
    """Convergence history, one entry per evaluated iterate (numpy arrays).

    Attributes:
        step: optimiser steps taken before the evaluation (continues across a resume).
        cost: the cost (comfort + penalty, dimensionless; 1 + penalty at the baseline).
        comfort: C / C_baseline; penalty: the constraint penalty.
        travel: worst 3 sigma_d / travel limit (dimensionless; 0 when unconstrained).
        load: worst rms dynamic / (fraction * static) wheel load (0 when unconstrained).
        grad_norm: 2-norm of the cost gradient in the unconstrained position u.
        values: parameter values [N/m, N s/m], shape (entries, n_params).
    """

    step: np.ndarray
    cost: np.ndarray
    comfort: np.ndarray
    penalty: np.ndarray
    travel: np.ndarray
    load: np.ndarray
    grad_norm: np.ndarray
    values: np.ndarray


class StepInfo(NamedTuple):
    """What a callback receives after each evaluation.

    Attributes:
        step: steps taken; max_steps: the planned total; cost, comfort, penalty, grad_norm: at
        the current iterate; best_cost, best_step, best_position: the best iterate so far
        (unconstrained position, numpy); elapsed_s: wall time of this call [s].
    """

    step: int
    max_steps: int
    cost: float
    comfort: float
    penalty: float
    grad_norm: float
    best_cost: float
    best_step: int
    best_position: np.ndarray
    elapsed_s: float


class TuningResult(NamedTuple):
    """Outcome of :func:`tune`.

    Attributes:
        vehicle: the tuned design (the best iterate); baseline_vehicle: the problem's baseline.
        parameter_names, values: tuned parameter values [N/m for k_s, N s/m for c_s].
        position: its unconstrained position (pass as ``start`` to resume).
        cost, baseline_cost: the cost of the tuned design and of the baseline (dimensionless).
        metrics, baseline_metrics: :class:`TuningMetrics` of both designs.
        constraints: :class:`ConstraintReport` of the tuned design.
        history: :class:`TuningHistory`.
        best_step: step of the best iterate; steps: steps taken in total (with ``step_offset``).
        stopped_by: ``"max_steps"``, ``"gtol"``, ``"ftol"``, ``"callback"``,
            ``"interrupted"`` (KeyboardInterrupt) or ``"non_finite"``.
        converged: True when a tolerance (gtol, ftol) stopped the run.
        optimizer: name of the optimiser.
    """

    vehicle: Vehicle
    baseline_vehicle: Vehicle
    parameter_names: tuple
    values: np.ndarray
    position: np.ndarray
    cost: float
    baseline_cost: float
    metrics: TuningMetrics
    baseline_metrics: TuningMetrics
    constraints: ConstraintReport
    history: TuningHistory
    best_step: int
    steps: int
    stopped_by: str
    converged: bool
    optimizer: str


def _cosine(count, hyper):
    """Cosine decay of the learning rate from lr to lr * final_fraction over the planned steps."""
    t = jnp.clip((count + hyper["offset"]) / jnp.maximum(hyper["total"], 1.0), 0.0, 1.0)
    f = hyper["final_fraction"]
    return hyper["lr"] * (f + (1.0 - f) * 0.5 * (1.0 + jnp.cos(jnp.pi * t)))


def _make_optimizer(kind, hyper, memory_size):
    if kind == "adam":
        return optax.chain(optax.scale_by_adam(b1=0.9, b2=ADAM_B2),
                           optax.scale_by_schedule(lambda c: -_cosine(c, hyper)))
    if kind == "lbfgs":
        return optax.lbfgs(memory_size=memory_size)
    return kind  # a user's optax.GradientTransformation


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _step(static, kind, memory_size, data, hyper, u, opt_state):
    """One optimiser step: value, gradient and diagnostics at u, then the update."""
    fun = lambda x: _objective(static, data, x)
    (value, parts), grad = jax.value_and_grad(fun, has_aux=True)(u)
    opt = _make_optimizer(kind, hyper, memory_size)
    if kind == "lbfgs":
        updates, opt_state = opt.update(grad, opt_state, u, value=value, grad=grad,
                                        value_fn=lambda x: fun(x)[0])
    else:
        updates, opt_state = opt.update(grad, opt_state, u)
    values = _position_to_values(data, u)
    return optax.apply_updates(u, updates), _strong(opt_state), parts, jnp.linalg.norm(grad), values


def _strong(tree):
    """The same PyTree with strongly typed array leaves (so that the jitted step never recompiles)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(jnp.asarray(x).dtype), tree)


def tune(problem: TuningProblem, optimizer="adam", *, max_steps: int = 300, learning_rate: float = 0.1,
         final_lr_fraction: float = 0.02, gtol: float = 1e-7, ftol: float = 0.0, ftol_patience: int = 10,
         lbfgs_memory: int = 10, start=None, step_offset: int = 0, callback: Callable | None = None) -> TuningResult:
    """Minimise the problem's cost with optax; deterministic, one jitted step per iteration.

    Args:
        problem: a :class:`TuningProblem`.
        optimizer: ``"adam"`` (default; b1 = 0.9, b2 = ``ADAM_B2`` = 0.9, learning rate
            ``learning_rate`` in the unconstrained coordinates, cosine-decayed to
            ``final_lr_fraction`` of it at ``max_steps``),
            ``"lbfgs"`` (``optax.lbfgs`` with its zoom line search; ``learning_rate`` unused)
            or an ``optax.GradientTransformation`` (called as ``update(grad, state, params)``).
        max_steps: total steps (counted from 0, including ``step_offset``), >= 0.
        learning_rate: Adam step size (> 0) in u: 0.05 changes a mid-range parameter by about
            5 % per step.
        final_lr_fraction: learning rate at the last step / learning_rate, in (0, 1].
        gtol: stop when the gradient norm in u is <= gtol (>= 0).
        ftol: stop when |cost_k - cost_{k-1}| <= ftol * |cost_{k-1}| for ``ftol_patience``
            consecutive steps (>= 0; 0 disables it).
        start: starting point: None (the baseline), a Vehicle, or an unconstrained position
            (e.g. ``result.position`` or a checkpoint) of length ``problem.n_params``.
        step_offset: steps already taken (resume: the step counter and the learning-rate
            schedule continue from it; optimiser moments restart).
        callback: called with a :class:`StepInfo` after each evaluation; returning True stops
            the run (``stopped_by="callback"``). A ``KeyboardInterrupt`` raised in it (or
            by Ctrl-C during the run) stops the run and returns the best result so far
            (``stopped_by="interrupted"``).

    Returns:
        :class:`TuningResult`; the tuned design is the best iterate by cost.

    Raises:
        InvalidParameterError: unknown optimizer or invalid settings.
    """
    if not isinstance(problem, TuningProblem):
        raise InvalidParameterError(f"problem must be a TuningProblem, got {type(problem).__name__}")
    if isinstance(optimizer, str):
        kind = _choice("optimizer", optimizer, OPTIMIZERS)
    elif isinstance(optimizer, optax.GradientTransformation):
        kind = optimizer
    else:
        raise InvalidParameterError(f"unknown optimizer {optimizer!r}; valid choices are {list(OPTIMIZERS)} "
                                    "or an optax.GradientTransformation")
    for name, value in (("max_steps", max_steps), ("step_offset", step_offset), ("ftol_patience", ftol_patience),
                        ("lbfgs_memory", lbfgs_memory)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (1 if name in (
                "ftol_patience", "lbfgs_memory") else 0):
            raise InvalidParameterError(f"{name} must be a non-negative integer (positive for ftol_patience, "
                                        f"lbfgs_memory), got {value!r}")
    _positive("learning_rate", learning_rate, "dimensionless", allow_none=False)
    if not (0 < float(final_lr_fraction) <= 1):
        raise InvalidParameterError(f"final_lr_fraction must be in (0, 1], got {final_lr_fraction!r}")
    for name, value in (("gtol", gtol), ("ftol", ftol)):
        if not (math.isfinite(float(value)) and float(value) >= 0):
            raise InvalidParameterError(f"{name} must be non-negative and finite, got {value!r}")
    if callback is not None and not callable(callback):
        raise InvalidParameterError(f"callback must be callable, got {callback!r}")
    if start is None:
        u = problem.initial_position()
    elif isinstance(start, Vehicle):
        u = problem.position_from_vehicle(start)
    else:
        u = np.asarray(start, dtype=float).reshape(-1)
        if u.shape != (problem.n_params,) or not np.all(np.isfinite(u)):
            raise InvalidParameterError(f"start must be a Vehicle or a finite position of {problem.n_params} "
                                        f"entries, got {format_value(u)}")
    name = kind if isinstance(kind, str) else "custom"
    hyper = {k: jnp.asarray(float(v)) for k, v in dict(lr=learning_rate, final_fraction=final_lr_fraction,
                                                        total=max_steps, offset=step_offset).items()}
    static, data = problem.static, problem.data
    u = jnp.asarray(u, dtype=jnp.float64)
    opt_state = _strong(_make_optimizer(kind, hyper, lbfgs_memory).init(u))
    records = []
    best = (math.inf, int(step_offset), np.asarray(u))
    stopped_by, small = "max_steps", 0
    t0 = time.perf_counter()
    step = int(step_offset)
    try:
        while True:
            u_now = u
            u, opt_state, parts, gnorm, values = _step(static, kind, lbfgs_memory, data, hyper, u, opt_state)
            parts, gnorm, values = jax.device_get((parts, gnorm, values))
            cost, gnorm = float(parts.cost), float(gnorm)
            records.append((step, cost, float(parts.comfort), float(parts.penalty), float(parts.travel),
                            float(parts.load), gnorm, np.asarray(values)))  # one append: safe against Ctrl-C
            if not (math.isfinite(cost) and math.isfinite(gnorm)):
                stopped_by = "non_finite"
                break
            if cost < best[0]:
                best = (cost, step, np.asarray(u_now))
            if len(records) > 1 and ftol > 0:
                prev = records[-2][1]
                small = small + 1 if abs(cost - prev) <= ftol * abs(prev) else 0
            stop = None
            if gnorm <= gtol:
                stop = "gtol"
            elif ftol > 0 and small >= ftol_patience:
                stop = "ftol"
            elif step >= max_steps:
                stop = "max_steps"
            if callback is not None:
                info = StepInfo(step, int(max_steps), cost, float(parts.comfort), float(parts.penalty), gnorm,
                                best[0], best[1], best[2], time.perf_counter() - t0)
                if callback(info) is True and stop is None:
                    stop = "callback"
            if stop is not None:
                stopped_by = stop
                break
            step += 1
    except KeyboardInterrupt:
        stopped_by = "interrupted"
    columns = list(zip(*records)) if records else [()] * len(TuningHistory._fields)
    history = TuningHistory(np.asarray(columns[0], dtype=int),
                            *(np.asarray(c, dtype=float) for c in columns[1:7]),
                            np.asarray(columns[7], dtype=float).reshape(-1, problem.n_params))
    position = np.asarray(best[2])
    values = np.asarray(problem.values_from_position(position))
    vehicle = jax.device_get(problem.vehicle_from_values(values))
    vehicle = problem.vehicle.replace(k_s=np.asarray(vehicle.k_s), c_s=np.asarray(vehicle.c_s))
    metrics = problem.evaluate(vehicle)
    steps_done = step
    return TuningResult(vehicle, problem.vehicle, problem.parameter_names, values, position, metrics.cost,
                        problem.baseline_metrics.cost, metrics, problem.baseline_metrics,
                        problem.constraint_report(metrics, values), history, int(best[1]), int(steps_done),
                        stopped_by, stopped_by in ("gtol", "ftol"), name)
