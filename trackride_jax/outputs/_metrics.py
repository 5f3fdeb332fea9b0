"""Ride metrics engineers judge a suspension by, exact within the stationary framework.

Every metric is the rms of a linear output of the augmented state X_a = [X; h] (a row c with
var = c Z c^T), optionally passed through a rational weighting filter whose states are
appended to the vehicle block (``_filters``), so weighted values stay exact — no time
simulation. All functions are jittable, vmappable and differentiable in every Vehicle and
Terrain field; values are checked eagerly when concrete.

Sign conventions: displacements positive up; x [m] along the hull from the C.G., positive
rearwards (as ``wheel_x``); the vertical motion of the hull at station x is y_h + x theta_h.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfc

from ..solvers._covariance import (_system_matrices, check_inputs, modal_only, resolve_auto, run_checked, sizer,
                          variance_with_status)
from ..solvers._forcing import DEFAULT_MAX_SQUARINGS, FILTERED_MAX_SQUARINGS
from .._errors import InvalidParameterError, format_value, is_concrete
from ._response import safe_sqrt
from ..model._filters import ABSORBED_POWER, COMFORT_BANDS, WE, WK
from ..model._system import (HULL_PITCH_RATE, deflection_matrix, mass_damping_stiffness, static_wheel_loads,
                          vehicle_state_space)

FILTERS = {"wk": WK, "we": WE, "absorbed_power": ABSORBED_POWER}
STATION_NAMES = ("cg", "leading_wheel", "trailing_wheel")
DEFAULT_ABSORBED_POWER_LIMIT = 6.0  # W, the 6-watt ride-limiting criterion


# -- stations ----------------------------------------------------------------------------------

def resolve_stations(vehicle, station) -> jax.Array:
    """Longitudinal station(s) [m from the C.G., rearwards +] as a 1-D float64 array.

    ``station`` is a number [m], a name (``"cg"``, ``"leading_wheel"``, ``"trailing_wheel"``)
    or a sequence of those. A driver's seat is given by its x [m].
    """
    items = [station] if isinstance(station, (str, int, float)) or np.ndim(station) == 0 else list(station)
    if len(items) == 0:
        raise InvalidParameterError("station must name at least one station, got an empty sequence")
    out = []
    for item in items:
        if isinstance(item, str):
            if item == "cg":
                out.append(jnp.zeros(()))
            elif item == "leading_wheel":
                out.append(vehicle.wheel_x[0])
            elif item == "trailing_wheel":
                out.append(vehicle.wheel_x[-1])
            else:
                raise InvalidParameterError(
                    f"unknown station name {item!r}; valid names are {list(STATION_NAMES)} or a position in m")
        else:
            out.append(jnp.asarray(item, dtype=jnp.float64))
    x = jnp.stack(out)
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise InvalidParameterError(f"station positions must be finite [m], got {format_value(x)}")
    return x


# -- output rows on X_a = [X; h] ---------------------------------------------------------------

def _augmented_rows(vehicle):
    fx, dx = vehicle_state_space(vehicle)
    return jnp.concatenate([fx, dx], axis=1)  # row r: d(X_r)/dt in terms of X_a


def station_acceleration_rows(vehicle, x) -> jax.Array:
    """Rows (k, 3N+4): vertical hull acceleration y_h'' + x theta_h'' at stations x [m/s^2]."""
    rows = _augmented_rows(vehicle)
    return rows[1][None, :] + jnp.asarray(x)[:, None] * rows[HULL_PITCH_RATE][None, :]


def pitch_acceleration_row(vehicle) -> jax.Array:
    """Row (1, 3N+4): hull pitch acceleration theta_h'' [rad/s^2]."""
    return _augmented_rows(vehicle)[HULL_PITCH_RATE][None, :]


def suspension_deflection_rows(vehicle) -> jax.Array:
    """Rows (N, 3N+4): suspension deflection d_i = y_h + a_i theta_h - y_i [m] (compression +)."""
    n = vehicle.n_wheels
    t = deflection_matrix(vehicle)  # acts on q = [y_h, theta_h, y_1..y_N]
    rows = jnp.zeros((n, 3 * n + 4))
    return rows.at[:, 0:2 * n + 4:2].set(t)  # positions sit at the even indices of X


def dynamic_wheel_load_rows(vehicle) -> jax.Array:
    """Rows (N, 3N+4): dynamic force through k_w, k_wi (h_i - y_i) [N] (more load +)."""
    n = vehicle.n_wheels
    rows = jnp.zeros((n, 3 * n + 4))
    idx = jnp.arange(n)
    rows = rows.at[idx, 4 + 2 * idx].set(-vehicle.k_w)
    return rows.at[idx, 2 * n + 4 + idx].set(vehicle.k_w)


def wheel_acceleration_rows(vehicle) -> jax.Array:
    """Rows (N, 3N+4): road-wheel vertical acceleration y_i'' [m/s^2]."""
    n = vehicle.n_wheels
    return _augmented_rows(vehicle)[5 + 2 * jnp.arange(n)]


# -- variance kernels --------------------------------------------------------------------------

def filtered_system(fx, dx, blocks):
    """Vehicle block extended by rational filters; returns (F_ext, D_ext, output rows on [X; w; h]).

    ``blocks`` is a list of (rows on X_a (k, n_x + N), filter or None); a filter gets one copy
    per row, fed by that row (its input is c X_a, its output C w + D c X_a); rows without a
    filter are passed through.
    """
    nx = fx.shape[0]
    a_parts, b_parts = [], []
    for rows, filt in blocks:
        if filt is None:
            continue
        k = rows.shape[0]
        a_parts.append(jnp.kron(jnp.eye(k), jnp.asarray(filt.A)))
        b_parts.append(jnp.kron(jnp.eye(k), jnp.asarray(filt.B)[:, None]) @ rows)
    nw = sum(a.shape[0] for a in a_parts)
    if nw:
        a_w = jax.scipy.linalg.block_diag(*a_parts)
        b_w = jnp.concatenate(b_parts, axis=0)
        fx_ext = jnp.block([[fx, jnp.zeros((nx, nw))], [b_w[:, :nx], a_w]])
        dx_ext = jnp.concatenate([dx, b_w[:, nx:]], axis=0)
    else:
        fx_ext, dx_ext = fx, dx
    out, offset = [], 0
    for rows, filt in blocks:
        k = rows.shape[0]
        if filt is None:
            out.append(jnp.concatenate([rows[:, :nx], jnp.zeros((k, nw)), rows[:, nx:]], axis=1))
            continue
        n_f = filt.A.shape[0]
        c_w = jnp.zeros((k, nw)).at[:, offset:offset + k * n_f].set(jnp.kron(jnp.eye(k), jnp.asarray(filt.C)[None, :]))
        out.append(jnp.concatenate([filt.D * rows[:, :nx], c_w, filt.D * rows[:, nx:]], axis=1))
        offset += k * n_f
    return fx_ext, dx_ext, jnp.concatenate(out, axis=0)


def output_variance_unit(vehicle, alpha, speeds, rows, filter_name, formulation, solver):
    """(var, status): var of rows @ X_a (filtered by FILTERS[filter_name] if given) for unit sigma2,
    (S, k), NaN unless the status (``_auto``) is OK."""
    ext_fx, ext_dx, out_rows = _extended_system(vehicle, rows, filter_name)
    return variance_with_status(ext_fx, ext_dx, vehicle.lag_distances, alpha, speeds, out_rows,
                                formulation, solver, default_squarings=(
                                    DEFAULT_MAX_SQUARINGS if filter_name is None else FILTERED_MAX_SQUARINGS))


def _extended_system(vehicle, rows, filter_name):
    """(F, D, output rows) of the vehicle block, extended by FILTERS[filter_name] if given."""
    fx, dx = vehicle_state_space(vehicle)
    if filter_name is None:
        return fx, dx, rows
    return filtered_system(fx, dx, [(rows, FILTERS[filter_name])])


def _metric_rows(vehicle, stations, kind):
    return {
        "station_acceleration": lambda: station_acceleration_rows(vehicle, stations),
        "pitch_acceleration": lambda: pitch_acceleration_row(vehicle),
        "suspension_deflection": lambda: suspension_deflection_rows(vehicle),
        "dynamic_wheel_load": lambda: dynamic_wheel_load_rows(vehicle),
        "wheel_acceleration": lambda: wheel_acceleration_rows(vehicle),
    }[kind]()


@functools.partial(jax.jit, static_argnames=("kind", "filter_name", "formulation", "solver"))
def _metric_kernel(vehicle, terrain, speeds, stations, kind, filter_name, formulation, solver):
    rows = _metric_rows(vehicle, stations, kind)
    var, status = output_variance_unit(vehicle, terrain.alpha, speeds.reshape(-1), rows, filter_name,
                                       formulation, solver)
    var = terrain.sigma2 * jnp.where(var > 0, var, jnp.where(jnp.isnan(var), var, 0.0))
    return var.reshape(speeds.shape + (rows.shape[0],)), status


def _variance(vehicle, terrain, speeds, kind, filter_name=None, station=0.0, formulation="exact",
              solver="auto"):
    filtered = filter_name is not None
    # a filter-extended system has larger norms: its squarings are sized on it, not on F_X
    speeds, solver = check_inputs(vehicle, terrain, speeds, formulation, solver, size=not filtered)
    stations = resolve_stations(vehicle, station) if kind == "station_acceleration" else jnp.zeros(1)
    concrete = is_concrete(vehicle, terrain, speeds, stations)
    if filtered:  # squarings sized on the extended system, whose norms are larger than F_X's
        def extended(v):
            fx, dx, _ = _extended_system_jit(v, stations, kind, filter_name)
            return fx, dx
        size = sizer(extended, terrain, speeds, formulation, minimum=FILTERED_MAX_SQUARINGS)
        if concrete:
            solver = resolve_auto(solver, formulation)
            if not modal_only(formulation, solver):
                solver = size(solver, vehicle)
    else:
        size = sizer(_system_matrices, terrain, speeds, formulation)
    return run_checked(lambda v, s: _metric_kernel(v, terrain, speeds, stations, kind, filter_name, formulation, s),
                       solver, vehicle, size)


@functools.partial(jax.jit, static_argnames=("kind", "filter_name"))
def _extended_system_jit(vehicle, stations, kind, filter_name):
    return _extended_system(vehicle, _metric_rows(vehicle, stations, kind), filter_name)


# -- public metrics ----------------------------------------------------------------------------

_COMMON_ARGS = """
    Args:
        vehicle: the design; terrain: the random profile (sigma2 [m^2], alpha [rad/m]).
        speeds: speed(s) V [m/s], > 0, any shape.
        formulation: ``"exact"`` (default) or ``"paper"`` (eq. 12 as printed).
        solver: ``"auto"`` (default; exact for every design, see :class:`Auto`), ``"modal"``,
            ``"bartels-stewart"``, ``"kronecker"`` or a solver object."""


def rms_station_acceleration(vehicle, terrain, speeds, station=0.0, formulation="exact", solver="auto"):
    """rms vertical hull acceleration [m/s^2] at longitudinal station(s) (e.g. the driver's seat).
    {common}
        station: x [m from the C.G., rearwards +], a name (``"cg"``, ``"leading_wheel"``,
            ``"trailing_wheel"``) or a sequence of them.

    Returns:
        shape ``speeds.shape + (n_stations,)`` [m/s^2].
    """
    return safe_sqrt(_variance(vehicle, terrain, speeds, "station_acceleration", None, station, formulation, solver))


class ISOWeightedRMS(NamedTuple):
    """ISO 2631-1 frequency-weighted rms values.

    Attributes:
        vertical: Wk-weighted rms vertical acceleration at each station [m/s^2], shape
            ``speeds.shape + (n_stations,)``.
        pitch: We-weighted rms hull pitch acceleration [rad/s^2], shape ``speeds.shape``.
    """

    vertical: jax.Array
    pitch: jax.Array


def iso_weighted_rms(vehicle, terrain, speeds, station=0.0, formulation="exact", solver="auto"):
    """ISO 2631-1 weighted rms: Wk on vertical acceleration at station(s), We on pitch acceleration.

    Exact: the weighting filters (ISO 2631-1:1997 Annex A; see ``trackride_jax.model._filters``) are
    appended to the vehicle's state. Classify a value with :func:`comfort_reaction`.
    {common}
        station: as :func:`rms_station_acceleration`.

    Returns:
        :class:`ISOWeightedRMS`.
    """
    vert = _variance(vehicle, terrain, speeds, "station_acceleration", "wk", station, formulation, solver)
    pitch = _variance(vehicle, terrain, speeds, "pitch_acceleration", "we", 0.0, formulation, solver)
    return ISOWeightedRMS(safe_sqrt(vert), safe_sqrt(pitch[..., 0]))


def absorbed_power(vehicle, terrain, speeds, station=0.0, formulation="exact", solver="auto"):
    """Absorbed power [W] from vertical acceleration at station(s) (Pradko-Lee criterion).

    Mean square of H_AP(s) = 14.5 s (s+44)/((s+63)(s^2+24s+750)) applied to the vertical
    acceleration in ft/s^2 (public rational approximation of the vertical absorbed-power
    filter, as in Project Chrono's ride-quality module). 6 W is the customary ride limit.
    {common}
        station: as :func:`rms_station_acceleration`.

    Returns:
        shape ``speeds.shape + (n_stations,)`` [W].
    """
    return _variance(vehicle, terrain, speeds, "station_acceleration", "absorbed_power", station, formulation, solver)


def rms_suspension_deflection(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms suspension deflection y_h + a_i theta_h - y_i per wheel [m], shape ``speeds.shape + (N,)``.
    {common}
    """
    return safe_sqrt(_variance(vehicle, terrain, speeds, "suspension_deflection", None, 0.0, formulation, solver))


def _check_positive(name, value, unit):
    value = jnp.asarray(value, dtype=jnp.float64)
    if is_concrete(value) and not np.all(np.isfinite(np.asarray(value)) & (np.asarray(value) > 0)):
        raise InvalidParameterError(f"{name} must be positive and finite [{unit}], got {format_value(value)}")
    return value


def travel_exceedance_probability(vehicle, terrain, speeds, travel_limit, formulation="exact", solver="auto"):
    """Probability that |suspension deflection| exceeds ``travel_limit`` at a given instant, per wheel.

    The stationary response is zero-mean Gaussian, so P(|d_i| > L) = erfc(L / (sqrt(2) sigma_i)).
    {common}
        travel_limit: L [m], > 0, scalar or shape (N,) (one per wheel).

    Returns:
        shape ``speeds.shape + (N,)``, dimensionless.
    """
    limit = _check_positive("travel_limit", travel_limit, "m")
    sigma = rms_suspension_deflection(vehicle, terrain, speeds, formulation, solver)
    return erfc(limit / (jnp.sqrt(2.0) * sigma))


class WheelLoad(NamedTuple):
    """Road holding per wheel.

    Attributes:
        rms_dynamic: rms dynamic force through k_w [N], shape ``speeds.shape + (N,)``.
        static: static load per wheel [N], shape (N,) (:func:`static_wheel_loads`).
        ratio: rms_dynamic / static (dimensionless); above ~1/3 the wheel often unloads.
    """

    rms_dynamic: jax.Array
    static: jax.Array
    ratio: jax.Array


def wheel_load(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms dynamic wheel load through k_w per wheel and its ratio to the static load.
    {common}

    Returns:
        :class:`WheelLoad`.
    """
    rms = safe_sqrt(_variance(vehicle, terrain, speeds, "dynamic_wheel_load", None, 0.0, formulation, solver))
    static = static_wheel_loads(vehicle)
    return WheelLoad(rms, static, rms / static)


def rms_wheel_acceleration(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms vertical acceleration of each road wheel [m/s^2], shape ``speeds.shape + (N,)``.
    {common}
    """
    return safe_sqrt(_variance(vehicle, terrain, speeds, "wheel_acceleration", None, 0.0, formulation, solver))


for _f in (rms_station_acceleration, iso_weighted_rms, absorbed_power, rms_suspension_deflection,
           travel_exceedance_probability, wheel_load, rms_wheel_acceleration):
    _f.__doc__ = _f.__doc__.replace("{common}", _COMMON_ARGS.strip("\n"))


def comfort_reaction(weighted_rms) -> str:
    """ISO 2631-1 Annex C comfort reaction to a frequency-weighted rms acceleration [m/s^2].

    The standard's bands overlap (e.g. 0.5-0.63 m/s^2 is both "a little" and "fairly
    uncomfortable"); in an overlap both labels are returned, joined by " / ".

    Raises:
        InvalidParameterError: a negative or non-finite value.
    """
    a = float(weighted_rms)
    if not (math.isfinite(a) and a >= 0):
        raise InvalidParameterError(f"weighted_rms must be non-negative and finite [m/s^2], got {a!r}")
    labels = [label for lo, hi, label in COMFORT_BANDS if lo <= a < hi]
    return " / ".join(labels)


# -- ride-limiting speed -----------------------------------------------------------------------

class RideLimitingSpeed(NamedTuple):
    """The speed at which absorbed power reaches a threshold.

    Attributes:
        speed: the ride-limiting speed [m/s], or None when the threshold is not reached in
            the range (see ``reached`` and ``message``).
        reached: whether absorbed power reaches the threshold inside the speed range.
        threshold: the absorbed-power limit [W].
        speeds, power: the sweep used [m/s] and its absorbed power [W].
        message: a sentence saying what was found.
    """

    speed: float | None
    reached: bool
    threshold: float
    speeds: np.ndarray
    power: np.ndarray
    message: str


def ride_limiting_speed(vehicle, terrain, threshold=DEFAULT_ABSORBED_POWER_LIMIT, station=0.0,
                        speed_range=(0.5, 30.0), n_grid=60, formulation="exact", solver="auto",
                        xtol=1e-6) -> RideLimitingSpeed:
    """Lowest speed at which absorbed power at ``station`` reaches ``threshold`` (default 6 W).

    A batched sweep over ``n_grid`` speeds finds the first crossing; Brent's method on the
    exact absorbed power refines it to ``xtol`` [m/s]. Eager (returns Python values).

    Args:
        vehicle, terrain: the design and the course (rms roughness sqrt(sigma2) [m]).
        threshold: absorbed-power limit [W], > 0.
        station: one station (x [m] or name), as :func:`rms_station_acceleration`.
        speed_range: (lowest, highest) speed [m/s] searched, 0 < lowest < highest.
        n_grid: sweep points (>= 2).

    Returns:
        :class:`RideLimitingSpeed`; ``speed`` is None when the threshold is never reached,
        and equals the lowest speed when it is already exceeded there.
    """
    from scipy.optimize import brentq

    threshold = float(_check_positive("threshold", threshold, "W"))
    lo, hi = (float(s) for s in speed_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise InvalidParameterError(f"speed_range must be (lowest, highest) with 0 < lowest < highest [m/s], "
                                    f"got {tuple(speed_range)!r}")
    if int(n_grid) < 2:
        raise InvalidParameterError(f"n_grid must be an integer >= 2, got {n_grid!r}")
    if np.ndim(station) != 0:
        raise InvalidParameterError(f"station must be a single station for ride_limiting_speed, got {station!r}")
    grid = np.linspace(lo, hi, int(n_grid))
    power = np.asarray(absorbed_power(vehicle, terrain, grid, station, formulation, solver))[:, 0]
    above = np.nonzero(power >= threshold)[0]
    if above.size == 0:
        msg = (f"absorbed power stays below {threshold:g} W over {lo:g}-{hi:g} m/s "
               f"(highest {power.max():.3g} W at {grid[np.argmax(power)]:.3g} m/s): no ride-limiting speed in range")
        return RideLimitingSpeed(None, False, threshold, grid, power, msg)
    i = int(above[0])
    if i == 0:
        msg = f"absorbed power already exceeds {threshold:g} W at the lowest speed {lo:g} m/s ({power[0]:.3g} W)"
        return RideLimitingSpeed(lo, True, threshold, grid, power, msg)

    def excess(v):
        return float(absorbed_power(vehicle, terrain, v, station, formulation, solver)[0]) - threshold

    speed = brentq(excess, grid[i - 1], grid[i], xtol=xtol)
    msg = f"absorbed power reaches {threshold:g} W at {speed:.4g} m/s ({speed * 3.6:.4g} km/h)"
    return RideLimitingSpeed(float(speed), True, threshold, grid, power, msg)


# -- modal analysis ----------------------------------------------------------------------------

class ModalTable(NamedTuple):
    """Modes of the vehicle (eigenvalues of F_X), one row per mode, sorted by frequency.

    Attributes:
        natural_frequency_hz: undamped natural frequency |lambda| / 2 pi [Hz].
        damped_frequency_hz: Im(lambda) / 2 pi [Hz] (0 for an overdamped, real mode).
        damping_ratio: -Re(lambda) / |lambda| (dimensionless).
        kind: "hull bounce", "hull pitch" or "wheel hop", by the largest share of modal
            kinetic energy (hull bounce, hull pitch, all wheels).
        shapes: complex mode shapes on q = [y_h, theta_h, y_1..y_N], shape (modes, N+2),
            scaled so that the largest mass-weighted component is 1 (m, rad per unit).
        energy_share: kinetic-energy shares (bounce, pitch, wheels), shape (modes, 3).
        eigenvalues: lambda [1/s].
    """

    natural_frequency_hz: np.ndarray
    damped_frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    kind: list
    shapes: np.ndarray
    energy_share: np.ndarray
    eigenvalues: np.ndarray

    def rows(self):
        """The table as a list of dicts (for CSV / printing)."""
        return [dict(mode=i + 1, kind=self.kind[i], natural_frequency_hz=float(self.natural_frequency_hz[i]),
                     damped_frequency_hz=float(self.damped_frequency_hz[i]),
                     damping_ratio=float(self.damping_ratio[i])) for i in range(len(self.kind))]


def modal_analysis(vehicle) -> ModalTable:
    """Natural frequencies [Hz], damping ratios and mode shapes of the vehicle (eager, numpy).

    Complex eigenvalue pairs of F_X give one mode each (the one with Im > 0); real eigenvalues
    (overdamped) are listed individually with damping ratio 1.
    """
    from ..solvers._covariance import check_stationary  # noqa: F401  (shapes need a concrete vehicle)

    if not is_concrete(vehicle):
        raise InvalidParameterError("modal_analysis needs a concrete vehicle (call it outside jit)")
    fx = np.asarray(vehicle_state_space(vehicle).F_X)
    mass = np.asarray(mass_damping_stiffness(vehicle)[0])
    lam, vec = np.linalg.eig(fx)
    keep = lam.imag > 1e-9 * np.max(np.abs(lam)) + 0.0
    keep |= np.abs(lam.imag) <= 1e-9 * np.max(np.abs(lam))
    lam, vec = lam[keep], vec[:, keep]
    shapes = vec[0::2, :].T  # positions of q
    freq = np.abs(lam) / (2 * np.pi)
    order = np.argsort(freq)
    lam, shapes, freq = lam[order], shapes[order], freq[order]
    energy = mass[None, :] * np.abs(shapes) ** 2
    share = np.stack([energy[:, 0], energy[:, 1], energy[:, 2:].sum(axis=1)], axis=1)
    share = share / share.sum(axis=1, keepdims=True)
    kinds = [("hull bounce", "hull pitch", "wheel hop")[int(np.argmax(s))] for s in share]
    weights = np.sqrt(mass)[None, :] * np.abs(shapes)
    pivot = np.argmax(weights, axis=1)
    scale = shapes[np.arange(len(shapes)), pivot]
    shapes = shapes / scale[:, None]
    zeta = np.where(np.abs(lam) > 0, -lam.real / np.abs(lam), 0.0)
    return ModalTable(freq, np.abs(lam.imag) / (2 * np.pi), zeta, kinds, shapes, share, lam)


# -- PSDs of named metrics ---------------------------------------------------------------------

PSD_METRICS = {  # name -> (rows kind, filter, unit of the output)
    "station_acceleration": ("station_acceleration", None, "m/s^2"),
    "wk_vertical": ("station_acceleration", "wk", "m/s^2"),
    "absorbed_power": ("station_acceleration", "absorbed_power", "W^0.5"),
    "pitch_acceleration": ("pitch_acceleration", None, "rad/s^2"),
    "we_pitch": ("pitch_acceleration", "we", "rad/s^2"),
    "suspension_deflection": ("suspension_deflection", None, "m"),
    "dynamic_wheel_load": ("dynamic_wheel_load", None, "N"),
    "wheel_acceleration": ("wheel_acceleration", None, "m/s^2"),
}


def _filter_response(filt, omega):
    a, b, c = (jnp.asarray(m) for m in (filt.A, filt.B, filt.C))
    eye = jnp.eye(a.shape[0])
    return jax.vmap(lambda w: c @ jnp.linalg.solve(1j * w * eye - a, b.astype(jnp.complex128)) + filt.D)(omega)


def metric_psd(vehicle, terrain, speed, omega, metric="station_acceleration", station=0.0):
    """Two-sided PSD of a named metric's output(s) on a frequency grid, exact with the delays.

    Its integral over -inf..inf (twice over 0..inf) is the metric's variance (for
    ``"absorbed_power"`` the output is the filter output whose mean square is the power, so
    the PSD is in W s/rad).

    Args:
        vehicle, terrain: as elsewhere; speed: V [m/s], scalar.
        omega: circular frequency grid [rad/s], 1-D, non-empty, >= 0.
        metric: one of ``PSD_METRICS`` (``"station_acceleration"``, ``"wk_vertical"``,
            ``"absorbed_power"``, ``"pitch_acceleration"``, ``"we_pitch"``,
            ``"suspension_deflection"``, ``"dynamic_wheel_load"``, ``"wheel_acceleration"``).
        station: for the station metrics, as :func:`rms_station_acceleration`.

    Returns:
        shape (len(omega), n_outputs) [unit^2 s/rad] (unit in ``PSD_METRICS[metric][2]``).
    """
    from ..verify._frequency import output_psd

    if metric not in PSD_METRICS:
        raise InvalidParameterError(f"unknown metric {metric!r}; valid choices are {list(PSD_METRICS)}")
    kind, filter_name, _ = PSD_METRICS[metric]
    rows = {
        "station_acceleration": lambda: station_acceleration_rows(vehicle, resolve_stations(vehicle, station)),
        "pitch_acceleration": lambda: pitch_acceleration_row(vehicle),
        "suspension_deflection": lambda: suspension_deflection_rows(vehicle),
        "dynamic_wheel_load": lambda: dynamic_wheel_load_rows(vehicle),
        "wheel_acceleration": lambda: wheel_acceleration_rows(vehicle),
    }[kind]()
    psd = output_psd(vehicle, terrain, speed, omega, rows)
    if filter_name is not None:
        psd = psd * jnp.abs(_filter_response(FILTERS[filter_name], jnp.asarray(omega, dtype=jnp.float64)))[:, None] ** 2
    return psd
