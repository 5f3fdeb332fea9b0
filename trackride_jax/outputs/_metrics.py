"""Ride metrics engineers judge a suspension by, exact within the stationary framework.

Every metric is an output of the registry (``outputs._registry``): the rms of a linear output
of the augmented state X_a = [X; h] (a row c with var = c Z c^T), optionally passed through a
rational weighting filter whose states are appended to the vehicle block (``model._filters``),
so weighted values stay exact - no time simulation. All functions are jittable, vmappable and
differentiable in every Vehicle and terrain-model field; values are checked eagerly when
concrete.

Sign conventions: displacements positive up; x [m] along the hull from the C.G., positive
rearwards (as ``wheel_x``); the vertical motion of the hull at station x is y_h + x theta_h.
"""

from __future__ import annotations

import functools
import math
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfc

from .._errors import InvalidParameterError, is_concrete
from .._validate import check_positive
from ..model._filters import COMFORT_BANDS
from ..model._protocol import state_space_of
from ..model._system import filtered_system, per_static_load, static_wheel_loads
from ..model._terrain import components_or_nan
from ..model._two_track_terrain import TwoTrackTerrain
from ..solvers._covariance import (
    check_inputs,
    check_system,
    component_variances,
    elimination_for_repeated_modes,
    modal_only,
    resolve_auto,
    run_checked,
    sizer,
    system_matrices,
    weight_components,
)
from ..solvers._forcing import DEFAULT_MAX_SQUARINGS, FILTERED_MAX_SQUARINGS
from ..solvers._solution import Solution
from ._registry import (  # noqa: F401
    FILTERS,
    OUTPUTS,
    STATION_NAMES,
    dynamic_wheel_load_rows,
    get_output,
    pitch_acceleration_row,
    resolve_stations,
    station_acceleration_rows,
    suspension_deflection_rows,
    wheel_acceleration_rows,
)
from ._response import safe_sqrt
from ._two_track import terrain_for_two_track, two_track_output_variance

DEFAULT_ABSORBED_POWER_LIMIT = 6.0  # W, the 6-watt ride-limiting criterion


# -- variance kernels --------------------------------------------------------------------------

def _extended_system(vehicle, rows, filter_name):
    """(F, D, output rows) of the vehicle block, extended by FILTERS[filter_name] if given."""
    fx, dx = state_space_of(vehicle)
    if filter_name is None:
        return fx, dx, rows
    return filtered_system(fx, dx, [(rows, FILTERS[filter_name])])


def _squarings_default(filter_name):
    return DEFAULT_MAX_SQUARINGS if filter_name is None else FILTERED_MAX_SQUARINGS


def _group_rows(vehicle, stations, specs):
    return jnp.concatenate([spec.rows(vehicle, stations) for spec in specs], axis=0)


@functools.partial(jax.jit, static_argnames=("specs", "filter_name", "formulation", "solver"))
def _metric_kernel(vehicle, terrain, speeds, stations, specs, filter_name, formulation, solver):
    """Variances (speeds.shape + (k,)) of the rows of ``specs`` (all with filter ``filter_name``), and the status."""
    rows = _group_rows(vehicle, stations, specs)
    ext_fx, ext_dx, out_rows = _extended_system(vehicle, rows, filter_name)
    c, a = components_or_nan(terrain)
    unit, status = component_variances(ext_fx, ext_dx, vehicle.lag_distances, a, speeds.reshape(-1), out_rows,
                                       formulation, solver, default_squarings=_squarings_default(filter_name))
    unit = jnp.where(unit > 0, unit, jnp.where(jnp.isnan(unit), unit, 0.0))
    var = weight_components(c, unit)
    return var.reshape(speeds.shape + (rows.shape[0],)), status


@functools.partial(jax.jit, static_argnames=("specs", "filter_name"))
def _extended_system_jit(vehicle, stations, specs, filter_name):
    return _extended_system(vehicle, _group_rows(vehicle, stations, specs), filter_name)


def _group_variance(vehicle, terrain, speeds, stations, specs, filter_name, formulation, solver, concrete,
                    throw=True):
    """One kernel for ``specs`` (checked inputs): squarings sized on the system the kernel solves."""
    if filter_name is None:
        size = sizer(system_matrices, terrain, speeds, formulation)
    else:  # a filter-extended system has larger norms: its squarings are sized on it, not on F_X
        def extended(v):
            fx, dx, _ = _extended_system_jit(v, stations, specs, filter_name)
            return fx, dx
        size = sizer(extended, terrain, speeds, formulation, minimum=FILTERED_MAX_SQUARINGS)
        # one filter on k >= 2 rows appends k copies of its poles: repeated modes for every design
        copies = sum(spec.n_rows(vehicle.n_wheels, stations.shape[0]) for spec in specs)
        solver = elimination_for_repeated_modes(solver, [(FILTERS[filter_name], copies)])
        if concrete:
            solver = resolve_auto(solver, formulation)
            if not modal_only(formulation, solver):
                solver = size(solver, vehicle)
    return run_checked(lambda v, s: _metric_kernel(v, terrain, speeds, stations, specs, filter_name, formulation, s),
                       solver, vehicle, size, formulation, throw, speeds.ndim)


def _stations_for(vehicle, specs, station):
    return resolve_stations(vehicle, station) if any(s.per == "station" for s in specs) else jnp.zeros(1)


def _two_track_variances(vehicle, terrain, speeds, specs, station, formulation, solver, throw):
    """:func:`_variances` of a two-track vehicle: ``two_track_output_variance`` (the mean and the
    difference profile, exact) once per weighting filter, the outputs of one filter in one call."""
    terrain = terrain_for_two_track(vehicle, terrain, formulation)
    speeds = jnp.asarray(speeds, dtype=jnp.float64)
    stations = _stations_for(vehicle, specs, station)
    groups: dict = {}
    for spec in specs:
        groups.setdefault(spec.filter, []).append(spec)
    out, statuses = {}, []
    for filt, group in groups.items():
        rows = _group_rows(vehicle, stations, tuple(group))
        var = two_track_output_variance(vehicle, terrain, speeds.reshape(-1), rows, filter=filt, solver=solver,
                                        throw=throw)
        if not throw:  # the worst status of the filters' solves, per speed
            var, status = var
            statuses.append(jnp.reshape(status, speeds.shape))
        var = var.reshape(speeds.shape + (rows.shape[0],))
        start = 0
        for spec in group:
            k = spec.n_rows(vehicle.n_wheels, stations.shape[0])
            out[spec.name] = var[..., start:start + k]
            start += k
    if throw:
        return out
    return Solution(out, jnp.max(jnp.stack(statuses), axis=0))


def _variances(vehicle, terrain, speeds, specs, station=0.0, formulation="exact", solver="auto", throw=True):
    """{name: variance (speeds.shape + (k,))} of the registry outputs ``specs``, checked once.

    The unfiltered outputs share one kernel (one covariance solve); each filtered output has
    its own (its filter states extend the system). Units: the signal's unit squared.
    ``throw=False``: ``Solution(that dict, status per speed)``, the worst status of the kernels.

    A two-track vehicle (``n_tracks = 2``) rides on a :class:`TwoTrackTerrain`, or on a
    single-track terrain model read as the same profile under both tracks (coherence 1, exact);
    its variances are ``two_track_output_variance``'s (formulation ``"exact"``; with
    ``throw=False`` the status is OK where every variance is finite, not stationary elsewhere).
    A two-track terrain given to a one-track model is refused.
    """
    if getattr(vehicle, "n_tracks", 1) == 2 or isinstance(terrain, TwoTrackTerrain):
        return _two_track_variances(vehicle, terrain, speeds, specs, station, formulation, solver, throw)
    filtered = [s for s in specs if s.filter is not None]
    unfiltered = tuple(s for s in specs if s.filter is None)
    speeds, solver = check_inputs(vehicle, terrain, speeds, formulation, solver, size=False)
    stations = _stations_for(vehicle, specs, station)
    concrete = is_concrete(vehicle, terrain, speeds, stations)
    out, statuses = {}, []

    def unpack(result):
        if throw:
            return result
        statuses.append(result.status)
        return result.value

    if unfiltered:  # sized on F_X here; each filter-extended kernel on its own system
        solver_u = check_system(solver, system_matrices, vehicle, terrain, speeds, formulation)
        var = unpack(_group_variance(vehicle, terrain, speeds, stations, unfiltered, None, formulation, solver_u,
                                     concrete, throw))
        start = 0
        for spec in unfiltered:
            k = spec.n_rows(vehicle.n_wheels, stations.shape[0])
            out[spec.name] = var[..., start:start + k]
            start += k
    for spec in filtered:
        out[spec.name] = unpack(_group_variance(vehicle, terrain, speeds, stations, (spec,), spec.filter, formulation,
                                                solver, concrete, throw))
    if throw:
        return out
    status = statuses[0]
    for other in statuses[1:]:
        status = jnp.maximum(status, other)
    return Solution(out, status)


output_variances = _variances  # the name other folders use (analysis reads the registry outputs this way)


def _variance(vehicle, terrain, speeds, name, station=0.0, formulation="exact", solver="auto"):
    spec = get_output(name)
    return _variances(vehicle, terrain, speeds, (spec,), station, formulation, solver)[spec.name]


def report(spec, vehicle, var):
    """The value a registry output reports from its signal variance(s) ``var`` (..., k): rms or
    mean square, divided by ``spec.scale`` per row, reduced by ``spec.reduce``."""
    value = var if spec.mean_square else safe_sqrt(var)
    if spec.scale is not None:
        scale = spec.scale(vehicle)
        value = per_static_load(value, scale**2 if spec.mean_square else scale)
    if spec.reduce == "max":
        value = jnp.max(value, axis=-1, keepdims=True)
    return value


def ride_metric(vehicle, terrain, speeds, output, station=0.0, formulation="exact", solver="auto",
                throw: bool = True) -> jax.Array:
    """Any registry output (``trackride_jax.OUTPUTS``) at each speed, exact and differentiable.

    Args:
        vehicle: the design; terrain: the terrain model (e.g. ``Terrain(sigma2 [m^2], alpha [rad/m])``).
        speeds: speed(s) V [m/s], > 0, any shape.
        output: a registry name (``"bounce"``, ``"wk_vertical"``, ``"deflection"``, ...; see
            ``OUTPUTS``) or an :class:`~trackride_jax.OutputSpec`.
        station: for station outputs: x [m from the C.G., rearwards +], a name (``"cg"``,
            ``"leading_wheel"``, ``"trailing_wheel"``) or a sequence of them.
        formulation, solver, throw: as :func:`~trackride_jax.rms_hull_accelerations`.

    Returns:
        shape ``speeds.shape + (k,)`` in the output's unit (``OUTPUTS[output].unit``): k = 1,
        N (per wheel) or the number of stations; 1 for a ``reduce="max"`` output (with
        ``throw=False`` inside a :class:`~trackride_jax.Solution`).
    """
    spec = get_output(output)
    if not throw:
        result = _variances(vehicle, terrain, speeds, (spec,), station, formulation, solver, throw=False)
        return Solution(report(spec, vehicle, result.value[spec.name]), result.status)
    return report(spec, vehicle, _variance(vehicle, terrain, speeds, spec, station, formulation, solver))


def ride_metrics(vehicle, terrain, speeds, outputs, station=0.0, formulation="exact", solver="auto",
                 throw: bool = True) -> dict:
    """Several registry outputs at once: ``{name: values}`` as :func:`ride_metric` gives them.

    Inputs are checked once; the unfiltered outputs share one covariance solve. With
    ``throw=False`` a :class:`~trackride_jax.Solution` ``(that dict, status per speed)``.
    """
    specs = tuple(get_output(o) for o in ((outputs,) if isinstance(outputs, str) else outputs))
    var = _variances(vehicle, terrain, speeds, specs, station, formulation, solver, throw)
    if not throw:
        return Solution({spec.name: report(spec, vehicle, var.value[spec.name]) for spec in specs}, var.status)
    return {spec.name: report(spec, vehicle, var[spec.name]) for spec in specs}


# -- public metrics ----------------------------------------------------------------------------

_COMMON_ARGS = """
    Args:
        vehicle: the design (:class:`Vehicle`).
        terrain: the random profile, any terrain model (:class:`Terrain`: sigma2 [m^2],
            alpha [rad/m]; :class:`ISO8608Terrain`, ...).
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
    return safe_sqrt(_variance(vehicle, terrain, speeds, "station_acceleration", station, formulation, solver))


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
    var = _variances(vehicle, terrain, speeds, (get_output("wk_vertical"), get_output("we_pitch")), station,
                     formulation, solver)
    return ISOWeightedRMS(safe_sqrt(var["wk_vertical"]), safe_sqrt(var["we_pitch"][..., 0]))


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
    return _variance(vehicle, terrain, speeds, "absorbed_power", station, formulation, solver)


def rms_suspension_deflection(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms suspension deflection y_h + a_i theta_h - y_i per wheel [m], shape ``speeds.shape + (N,)``.
    {common}
    """
    return safe_sqrt(_variance(vehicle, terrain, speeds, "deflection", 0.0, formulation, solver))


def travel_exceedance_probability(vehicle, terrain, speeds, travel_limit, formulation="exact", solver="auto"):
    """Probability that abs(suspension deflection) exceeds ``travel_limit`` at a given instant, per wheel.

    The stationary response is zero-mean Gaussian, so P(abs(d_i) > L) = erfc(L / (sqrt(2) sigma_i)).
    {common}
        travel_limit: L [m], > 0, scalar or shape (N,) (one per wheel).

    Returns:
        shape ``speeds.shape + (N,)``, dimensionless.
    """
    limit = check_positive("travel_limit", travel_limit, "m")
    if limit.shape not in ((), (vehicle.n_wheels,)):
        raise InvalidParameterError(f"travel_limit must be a scalar or one value per wheel, shape ({vehicle.n_wheels},) "
                                    f"[m], got shape {limit.shape}")
    return exceedance_probability(rms_suspension_deflection(vehicle, terrain, speeds, formulation, solver), limit)


def exceedance_probability(sigma, limit):
    """P(abs(x) > limit) = erfc(limit / (sqrt(2) sigma)) for a zero-mean Gaussian x of rms sigma (same units)."""
    return erfc(limit / (jnp.sqrt(2.0) * sigma))


def lift_off_probability(ratio):
    """Share of time the Gaussian dynamic wheel load exceeds the static one, for ratio = rms dynamic / static."""
    from scipy.special import erfc

    r = np.asarray(ratio, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(r > 0, 0.5 * erfc(1.0 / (math.sqrt(2.0) * np.where(r > 0, r, 1.0))), 0.0)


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

    @property
    def lift_off_probability(self):
        """Share of time the (Gaussian) dynamic load exceeds the static one, per speed and wheel:
        erfc(1 / (sqrt(2) ratio)) / 2; above ~0.1 % the linear model (wheels always in contact) is
        out of its range (see ``trackride_jax.outputs._diagnostics``)."""

        return lift_off_probability(self.ratio)


def wheel_load(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms dynamic wheel load through k_w per wheel and its ratio to the static load.
    {common}

    Returns:
        :class:`WheelLoad`.
    """
    rms = safe_sqrt(_variance(vehicle, terrain, speeds, "wheel_load", 0.0, formulation, solver))
    static = static_wheel_loads(vehicle)
    return WheelLoad(rms, static, per_static_load(rms, static))


def rms_wheel_acceleration(vehicle, terrain, speeds, formulation="exact", solver="auto"):
    """rms vertical acceleration of each road wheel [m/s^2], shape ``speeds.shape + (N,)``.
    {common}
    """
    return safe_sqrt(_variance(vehicle, terrain, speeds, "wheel_acceleration", 0.0, formulation, solver))


for _f in (rms_station_acceleration, iso_weighted_rms, absorbed_power, rms_suspension_deflection,
           travel_exceedance_probability, wheel_load, rms_wheel_acceleration):
    # the shared Args block at the placeholder's place, after one blank line, at the docstring's indentation
    _f.__doc__ = re.sub(r"\n\s*\{common\}", lambda _m: "\n\n" + _COMMON_ARGS.strip("\n"), _f.__doc__)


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


# -- modal analysis ----------------------------------------------------------------------------

class ModalTable(NamedTuple):
    """Modes of the vehicle (eigenvalues of F_X), one row per mode, sorted by frequency.

    Attributes:
        natural_frequency_hz: undamped natural frequency abs(lambda) / 2 pi [Hz].
        damped_frequency_hz: Im(lambda) / 2 pi [Hz] (0 for an overdamped, real mode).
        damping_ratio: -Re(lambda) / abs(lambda) (dimensionless).
        kind: the hull coordinate's name ("hull bounce", "hull pitch") or "wheel hop", by the
            largest share of modal kinetic energy (each hull coordinate, all other coordinates).
        shapes: complex mode shapes on the model's coordinates q ([y_h, theta_h, y_1..y_N] for
            the 2+N model), shape (modes, n_q), scaled so that the largest mass-weighted
            component is 1 (m, rad per unit).
        energy_share: kinetic-energy shares (each hull coordinate, then the wheels), shape
            (modes, n_hull + 1): (bounce, pitch, wheels) for the 2+N model.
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
    fx = np.asarray(vehicle.linear_system().F_X)
    mass = np.asarray(vehicle.second_order_system().mass)
    lam, vec = np.linalg.eig(fx)
    keep = lam.imag > 1e-9 * np.max(np.abs(lam)) + 0.0
    keep |= np.abs(lam.imag) <= 1e-9 * np.max(np.abs(lam))
    lam, vec = lam[keep], vec[:, keep]
    shapes = vec[0::2, :].T  # positions of q
    freq = np.abs(lam) / (2 * np.pi)
    order = np.argsort(freq)
    lam, shapes, freq = lam[order], shapes[order], freq[order]
    energy = mass[None, :] * np.abs(shapes) ** 2
    hull = list(vehicle.hull_coordinates)
    rest = [i for i in range(vehicle.n_coordinates) if i not in hull]
    share = np.stack([energy[:, i] for i in hull] + [energy[:, rest].sum(axis=1)], axis=1)
    share = share / share.sum(axis=1, keepdims=True)
    names = tuple(vehicle.coordinates[i].name.replace("_", " ") for i in hull) + ("wheel hop",)
    kinds = [names[int(np.argmax(s))] for s in share]
    weights = np.sqrt(mass)[None, :] * np.abs(shapes)
    pivot = np.argmax(weights, axis=1)
    scale = shapes[np.arange(len(shapes)), pivot]
    shapes = shapes / scale[:, None]
    zeta = np.where(np.abs(lam) > 0, -lam.real / np.abs(lam), 0.0)
    return ModalTable(freq, np.abs(lam.imag) / (2 * np.pi), zeta, kinds, shapes, share, lam)


# -- PSDs of named metrics ---------------------------------------------------------------------

_PSD_NAMES = ("station_acceleration", "wk_vertical", "absorbed_power", "pitch_acceleration", "we_pitch",
              "suspension_deflection", "dynamic_wheel_load", "wheel_acceleration")
PSD_METRICS = {name: (get_output(name).signal, get_output(name).filter, get_output(name).signal_unit)
               for name in _PSD_NAMES}
"""The PSD names of version 0.1: name -> (signal, filter, unit of the signal). :func:`metric_psd`
takes these and every other registry output without ``reduce``."""


def _filter_response(filt, omega):
    return _filter_response_kernel(*(jnp.asarray(m, dtype=jnp.float64) for m in (filt.A, filt.B, filt.C, filt.D)),
                                   omega)


@jax.jit
def _filter_response_kernel(a, b, c, d, omega):
    """C (j omega I - A)^-1 B + D on a frequency grid, one compiled program."""
    eye = jnp.eye(a.shape[0])
    return jax.vmap(lambda w: c @ jnp.linalg.solve(1j * w * eye - a, b.astype(jnp.complex128)) + d)(omega)


def metric_psd(vehicle, terrain, speed, omega, metric="station_acceleration", station=0.0, spectra="fitted"):
    """Two-sided PSD of a registry output's signal(s) on a frequency grid, exact with the delays.

    Its integral over -inf..inf (twice over 0..inf) is the output's variance (for
    ``"absorbed_power"`` the signal is the filter output whose mean square is the power, so
    the PSD is in W s/rad; for a scaled output such as ``"wheel_load_ratio"`` it is the PSD of
    the ratio).

    A two-track vehicle on a ``TwoTrackTerrain`` takes the PSDs of its mean and difference
    profiles (:func:`~trackride_jax.output_psd`): ``spectra="fitted"`` (default) those the
    variances are computed from, so that the integral is again the variance ``ride_metric``
    reports; ``"true"`` the single track's PSD with the coherence model itself.

    Args:
        vehicle, terrain: as elsewhere; speed: V [m/s], scalar.
        omega: circular frequency grid [rad/s], 1-D, non-empty, >= 0.
        metric: a registry output (``OUTPUTS``, e.g. ``"station_acceleration"``,
            ``"wk_vertical"``, ``"absorbed_power"``, ``"we_pitch"``, ``"deflection"``) or one of
            the names of ``PSD_METRICS`` (``"pitch_acceleration"``, ``"suspension_deflection"``,
            ``"dynamic_wheel_load"``); not a ``reduce="max"`` output (a maximum has no PSD).
        station: for the station metrics, as :func:`rms_station_acceleration` (a point (x, y, z)
            [m] or a named station for the two-track model).
        spectra: ``"fitted"`` (default) or ``"true"``: the two-track terrain's mean and difference
            spectra (see above); a single-track terrain does not read it.

    Returns:
        shape (len(omega), n_outputs) [signal unit^2 s/rad] (``OUTPUTS[metric].signal_unit``).
    """
    from ._psd import output_psd

    try:
        spec = get_output(metric)
    except InvalidParameterError:
        raise InvalidParameterError(f"unknown metric {metric!r}; valid choices are "
                                    f"{list(PSD_METRICS) + [n for n in OUTPUTS if n not in PSD_METRICS]}") from None
    if spec.reduce is not None:
        raise InvalidParameterError(f"metric {metric!r} is the {spec.reduce} over the wheels and has no PSD; "
                                    f"ask for its signal {spec.signal!r}")
    stations = resolve_stations(vehicle, station) if spec.per == "station" else jnp.zeros(1)
    rows = spec.rows(vehicle, stations)
    psd = output_psd(vehicle, terrain, speed, omega, rows, spectra=spectra)
    if spec.filter is not None:
        response = _filter_response(FILTERS[spec.filter], jnp.asarray(omega, dtype=jnp.float64))
        psd = psd * jnp.abs(response)[:, None] ** 2
    if spec.scale is not None:
        psd = per_static_load(psd, spec.scale(vehicle)[None, :] ** 2)
    return psd


def metric_psd_one_sided_hz(vehicle, terrain, speed, frequency_hz, metric="station_acceleration", station=0.0,
                            spectra="fitted"):
    """One-sided PSD per Hz of a registry output's signal(s): G(f) = 4 pi S(2 pi f).

    The engineer's convention (what ``trackride psd`` writes and plots): its integral over
    0 <= f < inf [Hz] is the variance. :func:`metric_psd` is the same spectrum two-sided per rad/s.

    Args:
        vehicle, terrain, speed, metric, station, spectra: as :func:`metric_psd`.
        frequency_hz: frequency grid f [Hz], 1-D, >= 0.

    Returns:
        shape (len(frequency_hz), n_outputs) [signal unit^2 / Hz] (W / Hz for absorbed power).
    """
    f = jnp.asarray(frequency_hz, dtype=jnp.float64)
    return 4.0 * jnp.pi * metric_psd(vehicle, terrain, speed, 2.0 * jnp.pi * f, metric, station, spectra)
