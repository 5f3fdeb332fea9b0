"""The tuning problem: validated settings, the parametrisation's arrays, the baseline, and the
exact metrics and constraint report of any design."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import InvalidParameterError, format_value, is_concrete, require_x64
from ..._validate import check_bounds as _bounds
from ..._validate import check_choice as _choice
from ..._validate import check_positive_setting as _positive
from ..._validate import check_weights as _weights
from ...model._protocol import is_vehicle_model
from ...model._suspension_elements import NonlinearSuspension
from ...model._terrain import Terrain, TerrainModel, check_terrain_model
from ...model._two_track_terrain import TwoTrackTerrain
from ...model._vehicle import Vehicle
from ...outputs._linearisation import DEFAULT_MAX_ITERATIONS, DEFAULT_TOL, symmetric_split
from ...outputs._registry import FILTERS, resolve_stations
from ...outputs._two_track import terrain_for_two_track, two_track_sizer
from ...solvers._covariance import check_stationary
from ...solvers._forcing import squarings_for
from ...solvers._lyapunov import get_solver
from ._constraints import (
    BINDING_MARGIN,
    CONSTRAINT_TYPES,
    Constraint,
    ConstraintStatus,  # noqa: F401 (re-exported: the report rows)
    HullFrequencyLimit,
    HullSagLimit,
    PitchTrimLimit,
    StopContactLimit,
    StopTravel,
    TravelLimit,
    WheelDampingLimit,
    WheelLoadLimit,
)
from ._cost import (
    _EXTRA_SQUARINGS,
    _cost_at_position,
    _cost_at_values,
    _evaluate,
    _forcing_matrix_jit,
    _named_blocks,
    _rows_norm,
    _Static,
    objective_log_and_grad,
    optimistic_static,
)
from ._measures import MEASURES, HullMeasure, IsoMeasure, make_measure
from ._parametrisation import (
    BLOWOFF_OF,
    DAMPER_FIELDS,
    KNEE_FIELDS,
    _position_to_values,
    _suspension_names,
    _values_to_suspension,
    _values_to_vehicle,
)
from ._spec import DEFAULT_C_BOUNDS, DEFAULT_K_BOUNDS, DEFAULT_KNEE_BOUNDS, PARAMETRISATIONS, MissionProfile

SIDES = ("symmetric", "per_side")
"""How a two-track vehicle's tuned parameters cover its two sides (``TuningProblem(sides=...)``)."""


class TuningMetrics(NamedTuple):
    """Exact metrics of one design on the problem's mission (arrays are numpy).

    Attributes:
        speeds: mission speeds [m/s], shape (S,).
        comfort: the measure per terrain and speed, shape (T, S), in the measure's unit (the
            registry's for a registry output): the rms sqrt(M) (``"hull"``: sqrt of bounce^2 +
            (r pitch)^2 [m/s^2]; ``"iso"`` [m/s^2]), or M itself for a mean-square measure
            (``"absorbed_power"`` [W]).
        mission_comfort: the mission value of the measure: sqrt of the weighted mean square, or
            the weighted mean of a mean-square measure, in the same unit.
        comfort_cost: C / C_baseline (1 at the baseline, dimensionless).
        penalty: the constraint penalty (dimensionless); cost: comfort_cost + penalty.
        bounce, pitch: rms acceleration of the coordinates ``hull_bounce`` [m/s^2] and
            ``hull_pitch`` [rad/s^2] (at the C.G.), shape (T, S); NaN for a model without one.
        deflection: rms suspension deflection [m], shape (T, S, N).
        load_ratio: rms dynamic wheel load / static load (dimensionless), shape (T, S, N).
        static_load: static wheel loads of the design [N], shape (N,).
        hull_frequency: lowest natural frequency of the hull modes [Hz] and wheel_damping: lowest
            damping ratio of the wheel modes, when a modal constraint is set (else NaN).
        static_position: each wheel's static position above its rebound stop [m], shape (N,);
            hull_sag [m] and pitch_trim [rad] at rest, when a static limit is set (else NaN;
            :func:`~trackride_jax.static_equilibrium` gives them for any design).
        bump_contact, rebound_contact: a nonlinear suspension's stop-contact probabilities (its
            statistical linearisation's Gaussian tails; 0 without that stop), shape (T, S, N);
            None for a linear problem.
        mean_deflection: a nonlinear suspension's mean deflection offset from the static position
            [m] (+: compressed; its linearisation's mean), shape (T, S, N); None for a linear
            problem (whose mean offset is 0). The travel constraints add its magnitude to the
            z-sigma deflection.

    For a nonlinear suspension every response quantity (comfort, bounce, pitch, deflection,
    load_ratio) is that of its statistical linearisation at each terrain and speed, and the
    modal ones are those of the linear part (c_s = (c_bump + c_rebound) / 2).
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
    hull_frequency: float = math.nan
    wheel_damping: float = math.nan
    static_position: np.ndarray | None = None
    hull_sag: float = math.nan
    pitch_trim: float = math.nan
    bump_contact: np.ndarray | None = None
    rebound_contact: np.ndarray | None = None
    mean_deflection: np.ndarray | None = None


_EDGE = 1e-12  # closest approach of a restart position to a bound, as a fraction of the log box
_ON_BOUND_ULPS = 8  # a value this many float64 rounding units (relative) past a bound is on it: a mean's rounding


def _snap_to_bounds(values, lower, upper):
    """``values`` with those on a bound or within ``_ON_BOUND_ULPS`` rounding units past it set to the
    bound itself (values further out are kept, for the caller to refuse)."""
    tol = _ON_BOUND_ULPS * np.finfo(np.float64).eps
    values = np.where((values < lower) & (values >= lower * (1 - tol)), lower, values)
    return np.where((values > upper) & (values <= upper * (1 + tol)), upper, values)




def _binding(item) -> str:
    return " (binding)" if item.met and item.margin < BINDING_MARGIN else ""


class ConstraintReport(NamedTuple):
    """Met/violated constraints of a design.

    Attributes:
        items: one :class:`ConstraintStatus` per constrained wheel and kind.
        all_met: True when every constraint is met (True when there are none).
        at_bounds: names of parameters within 1 % (in log scale) of a bound.
        sigmas: (z of the symmetric travel limit, z of each stop): 3 unless a travel
            exceedance probability was set.
    """

    items: tuple
    all_met: bool
    at_bounds: tuple
    sigmas: tuple = (3.0, 3.0)

    def lines(self) -> list[str]:
        """Human-readable lines (one per constraint); wheels and terrains numbered from 1 (wheel 1 the
        leading wheel, terrain 1 the problem's first), as everything a person reads."""
        from ._constraints import KINDS

        out = [KINDS[it.kind].line(it, self.sigmas) for it in self.items]  # each constraint's own line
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
        vehicle: the baseline design, a :class:`~trackride_jax.Vehicle` or any registered vehicle
            model (its suspension parameters, k_s and c_s, are the starting point; every other
            field stays as given).
        terrains: one :class:`~trackride_jax.Terrain` or a sequence (default: the paper's
            sigma2 = 0.01 m^2, alpha = 1.5 rad/m). A two-track vehicle also takes
            :class:`~trackride_jax.TwoTrackTerrain` objects (their gauge the vehicle's where the
            coherence reads it), mixed freely with single-track terrain models, each of which it
            reads as the same profile under both tracks (coherence 1: the 2+N numbers, no roll), as
            the public two-track functions do. A two-track terrain for a one-track model is refused.
        mission: a :class:`MissionProfile` (default: 1-18 m/s, uniform), or a sequence of
            speeds [m/s] (uniform shares).
        terrain_weights: share of time on each terrain (>= 0, positive sum; default uniform).
        measure: ``"hull"``, ``"iso"`` or ``"absorbed_power"`` (see the module docstring), or the name of
            any registry output (``trackride_jax.OUTPUTS``): then M is the mean over its rows (the
            largest for a ``reduce="max"`` output) of the reported value squared (of the value itself
            for a mean-square output such as ``"absorbed_power"``).
            Or a :class:`~trackride_jax.Measure` object (``OutputMeasure``,
            ``HullMeasure``, ``IsoMeasure``, or one of your own); a name is turned into one with
            ``pitch_length`` and ``iso_pitch_factor``.
        pitch_length: r [m] of the ``"hull"`` measure, > 0; default sqrt(I_h / m_h).
        station: station(s) of the ``"iso"`` / ``"absorbed_power"`` measures: x [m from the
            C.G., rearwards +] or a name (as :func:`trackride_jax.rms_station_acceleration`).
        iso_pitch_factor: k_e [m/rad] adding We-weighted pitch to ``"iso"`` (None: vertical only).
        travel_limit: suspension travel L [m], > 0, scalar or one per wheel: ``abs(mu_d) + 3 sigma_d <= L``
            (mu_d the mean deflection offset: 0 for a linear problem, the linearisation's mean with
            ``suspension=``); None: no constraint.
        load_fraction: f, > 0: rms dynamic wheel load <= f * static load; None: no constraint.
        k_bounds: (lower, upper) suspension stiffness [N/m], 0 < lower < upper (default
            ``DEFAULT_K_BOUNDS`` = 50-500 kN/m). The model has no static sag: comfort alone
            drives k to the lower bound, so set it to what the hull's static deflection allows.
        c_bounds: (lower, upper) damping of damped wheels [N s/m], 0 < lower < upper (default
            ``DEFAULT_C_BOUNDS`` = 2-100 kN s/m).
        parametrisation: ``"independent"``, ``"shared"`` or ``"grouped"``.
        groups: for ``"grouped"``: a sequence of non-empty sequences of wheel indices
            (Python, 0-based: 0 = leading wheel) covering every wheel exactly once. Reports,
            parameter labels and the CLI number wheels from 1 (``k_s[1]`` = leading wheel).
            For a two-track vehicle the parametrisation's "wheels" are its stations (``sides``
            ``"symmetric"``) or its units in contact order L1, R1, L2, ... (``"per_side"``).
        undamped_wheels: wheel indices with no damper (c fixed at 0), in the parametrisation's
            wheels (as ``groups``); default: those whose baseline c_s is 0 (on both sides, for a
            two-track station).
        sides: a two-track vehicle's parameters over its two sides: ``"symmetric"`` (default: one
            k_s and one c_s per station, or per group of stations, each applied to the left and the
            right wheel; labels ``k_s[1]`` = the leading station) or ``"per_side"`` (one per unit,
            labels ``k_s[L1]``, ``k_s[R1]``, ...). Symmetric parameters on a left/right-symmetric
            baseline keep every design symmetric, and the cost then takes the symmetric split (two
            half-size systems, the modal closed form); per-side parameters, or a baseline whose
            other fields differ between the sides, take the general solve of the whole vehicle. An
            asymmetric baseline starts from the geometric mean over each station's two wheels. None
            (default) for a one-track model, which refuses it.
        min_hull_frequency: lower limit of the lowest hull-mode natural frequency [Hz] (None:
            none). 0.5 Hz keeps the hull modes out of the motion-sickness band of ISO 2631-1
            Annex D (0.1-0.5 Hz), the limit ``trackride tune`` sets by default.
        min_wheel_damping: lower limit of the lowest wheel-mode damping ratio (0 < zeta < 1;
            None: none).
        total_travel: wheel travel from the rebound stop to the bump stop [m] (scalar or one per
            wheel; None: none). With it the static position s_i, the spring's compression from its
            rebound stop (``suspension_compression`` of :func:`~trackride_jax.static_equilibrium`,
            preload included), uses travel: the bump side needs mu_d + 3 sigma_d + s_i <= T_i, the
            rebound side 3 sigma_d - mu_d <= s_i (mu_d as for ``travel_limit``, + compressed), so
            soft springs that sag into the bump travel are penalised.
        preload: torsion-bar preload per wheel [N] (scalar or (N,)); None (default): the
            vehicle's own ``preload`` field (0 N when it has none: the unloaded wheel rests on its
            rebound stop with the spring relaxed). Given, it replaces the vehicle's preload for
            every design of the problem (baseline and tuned), so the static position, sag, trim
            and static wheel loads of the constraints are those of
            :func:`~trackride_jax.static_equilibrium` for the tuned vehicle.
        travel_exceedance: instead of 3 sigma, the largest probability p that a wheel is at a
            stop at a given instant (Gaussian response, 0 < p < 0.5). With ``travel_limit`` (a
            symmetric travel +-L) the limit becomes z sigma_d <= L with z = Phi^-1(1 - p / 2)
            (P(abs(d) > L) = p); with ``total_travel`` each stop gets z = Phi^-1(1 - p) (P(d beyond
            that stop) = p). None: z = 3 for both (p = 0.27 % two-sided, 0.135 % per stop).
        max_hull_sag: largest static drop of the C.G. [m] (ride height; None: none).
        max_pitch_trim: largest abs(static pitch trim) [rad] (None: none).
        penalty_weight: mu of the quadratic penalty (> 0, dimensionless; default 1e3).
        constraint_margin: m, the relative safety margin of the penalty target (0 <= m < 1;
            default 0.01).
        constraints: further :class:`~trackride_jax.Constraint` objects
            (``TravelLimit``, ``WheelLoadLimit``, ...; a subclass of your own), penalised after
            those of the keywords; each class at most once (its keyword or its object). The
            keywords ``travel_limit`` ... ``max_pitch_trim`` build the same objects
            (``travel_exceedance`` sets their z), so both spell one problem.
        suspension: a :class:`~trackride_jax.NonlinearSuspension` (a damper curve per wheel, bump
            and rebound stops; for a two-track model per unit as its ``unit_value_shapes`` say,
            tuned per station on both sides or per side as ``sides``): the design's
            damper is then the curve (the vehicle's ``c_s`` is unused and reported as the curve's
            mean low-speed slope (c_bump + c_rebound) / 2), and every response quantity of the
            measure and the response constraints is that of its statistical linearisation
            (:func:`~trackride_jax.linearise`) at each terrain and speed, differentiated through the
            fixed point (implicit function theorem). The static and modal constraints read the
            linear part (k_s, and c_s the mean slope). None (default): the linear damper c_s.
        parameters: the tuned fields, a sequence of names: for a linear damper a subset of
            (``"k_s"``, ``"c_s"``) (default both); with ``suspension`` a subset of (``"k_s"``,
            ``"c_bump"``, ``"c_rebound"``, ``"c_bump_blowoff"``, ``"c_rebound_blowoff"``)
            ``"v_knee_bump"``, ``"v_knee_rebound"``) (default ``k_s``, ``c_bump``, ``c_rebound``),
            each per group of the parametrisation, every damper slope within ``c_bounds`` and every
            knee velocity within ``knee_bounds``. A blow-off slope or a knee needs a finite knee on
            its side of every tuned wheel; a blow-off slope not tuned keeps its ratio to its
            low-speed slope, a knee not tuned stays where it is.
        knee_bounds: (lower, upper) knee velocity [m/s] of a tuned ``v_knee_bump`` /
            ``v_knee_rebound``, 0 < lower < upper (default ``DEFAULT_KNEE_BOUNDS`` = 0.02-5 m/s).
        max_stop_contact: with ``suspension``: the largest probability that a wheel is on its bump
            or rebound stop (0 < p < 1; :class:`~trackride_jax.StopContactLimit`), at every
            terrain and speed; None: no limit.
        solver: ``"auto"`` (default), ``"modal"``, ``"bartels-stewart"`` or ``"kronecker"``.
            ``"auto"`` decides per design, inside the compiled cost, as everywhere in the
            package (:class:`~trackride_jax.Auto`): the closed form in modal coordinates (no
            matrix exponential, no Lyapunov solve; fastest) where the filter-extended system's
            eigenbasis is well conditioned and its modes distinct (ISO weightings at several
            stations, or Wk with We, share their band-limiting poles and repeat eigenvalues for
            every design: such a cost compiles block elimination only), block elimination with a
            balanced, sized forcing otherwise (Bartels-Stewart on a CPU, Kronecker on
            accelerators). ``"modal"`` always takes the closed form and gives NaN where it
            cannot be exact. Same results to rounding. On a CPU whose cores are shared, the
            Kronecker operator's LU (324 x 324 for seven wheels) goes through multi-threaded
            LAPACK and slows down several-fold.

    Raises:
        InvalidParameterError: any invalid setting; also a baseline k_s / c_s (or damper slope)
            outside the bounds. NotStationaryError: the baseline has no stationary response.

    Example:
        >>> import trackride_jax as tr
        >>> curve = tr.NonlinearSuspension(tr.DamperCurve.with_ratio(22520.0, 3.0),
        ...                                tr.BumpStop(0.10, 5e5), tr.ReboundStop(0.10, 5e5))
        >>> problem = tr.TuningProblem(tr.paper_vehicle(), tr.Terrain(0.0025, 1.5), [5.0, 10.0, 15.0],
        ...                            suspension=curve, max_stop_contact=0.05)
        >>> result = tr.tune(problem, "adam", max_steps=40)   # result.suspension: the tuned curve
    """

    def __init__(self, vehicle: Vehicle, terrains=None, mission=None, *, terrain_weights=None, measure="hull",
                 pitch_length=None, station=0.0, iso_pitch_factor=None, travel_limit=None, load_fraction=None,
                 k_bounds=DEFAULT_K_BOUNDS, c_bounds=DEFAULT_C_BOUNDS, parametrisation="independent", groups=None,
                 undamped_wheels=None, penalty_weight=1.0e3, constraint_margin=1.0e-2, solver="auto",
                 min_hull_frequency=None, min_wheel_damping=None, total_travel=None, preload=None,
                 max_hull_sag=None, max_pitch_trim=None, travel_exceedance=None, constraints=None,
                 suspension=None, parameters=None, max_stop_contact=None, sides=None,
                 knee_bounds=DEFAULT_KNEE_BOUNDS):
        require_x64()
        if not is_vehicle_model(vehicle) or not is_concrete(vehicle):
            raise InvalidParameterError(
                f"vehicle must be a concrete trackride_jax.Vehicle (or another VehicleModel), got "
                f"{type(vehicle).__name__}")
        if vehicle.batch_shape != ():
            raise InvalidParameterError("vehicle must be a single design, not a stacked one")
        n = vehicle.n_wheels
        two_track = getattr(vehicle, "n_tracks", 1) == 2
        # terrains and mission
        if terrains is None:
            terrains = (Terrain(0.01, 1.5),)
        elif isinstance(terrains, (TerrainModel, TwoTrackTerrain)):
            terrains = (terrains,)
        terrains = tuple(terrains)
        if not terrains or not all(isinstance(t, (TerrainModel, TwoTrackTerrain)) for t in terrains):
            raise InvalidParameterError(
                f"terrains must be a terrain model (e.g. Terrain, or a TwoTrackTerrain for a two-track vehicle) or a "
                f"non-empty sequence of them, got {terrains!r}")
        for i, t in enumerate(terrains):
            if isinstance(t, TwoTrackTerrain):
                try:  # a two-track vehicle (its gauge where the coherence reads it); refused for a one-track model
                    terrain_for_two_track(vehicle, t)
                except InvalidParameterError as exc:
                    raise InvalidParameterError(f"terrains[{i}]: {exc}") from None
                single = t.terrain
            else:
                single = t
            check_terrain_model(single, f"terrains[{i}]")
            if not float(single.variance) > 0:
                what = "sigma2" if isinstance(single, Terrain) else "the variance"
                raise InvalidParameterError(f"{what} of every terrain must be positive [m^2], got "
                                            f"{float(single.variance)!r}")
        if mission is None:
            mission = MissionProfile()
        elif not isinstance(mission, MissionProfile):
            mission = MissionProfile(mission)
        self.vehicle = vehicle
        self.terrains = terrains
        self.mission = mission
        self.suspension = self._check_suspension(suspension, vehicle)
        self.tuned_fields = self._tuned_fields(parameters, vehicle, self.suspension)
        if self.suspension is not None:  # the linear part: c_s is the curve's mean low-speed slope
            d = self.suspension.damper
            nominal = np.broadcast_to(0.5 * (np.asarray(d.c_bump) + np.asarray(d.c_rebound)), (n,)).astype(float)
            vehicle = vehicle.replace(**{_suspension_names(vehicle)[0][1]: nominal})
            self.vehicle = vehicle
        self.terrain_weights = _weights("terrain_weights", terrain_weights, len(terrains))
        # measure: a Measure object, or a name with the settings of the old keywords
        if iso_pitch_factor is not None:
            iso_pitch_factor = float(_positive("iso_pitch_factor", iso_pitch_factor, "m/rad"))
        if pitch_length is None:
            pitch_length = HullMeasure.default_pitch_length(vehicle)
        if pitch_length is not None:
            pitch_length = float(_positive("pitch_length", pitch_length, "m", allow_none=False))
        given = measure
        measure = make_measure(measure, pitch_length=pitch_length, iso_pitch_factor=iso_pitch_factor).prepare(vehicle)
        self.measure_object = measure
        self.measure = given if isinstance(given, str) else measure.name
        self.measure_spec = getattr(measure, "spec", None) if self.measure not in MEASURES else None
        self.pitch_length = measure.pitch_length if isinstance(measure, HullMeasure) else pitch_length
        self.iso_pitch_factor = measure.pitch_factor if isinstance(measure, IsoMeasure) else iso_pitch_factor
        self.station = station
        stations = np.asarray(resolve_stations(vehicle, station), dtype=float)
        # constraints: the old keywords' objects (in the penalty's order), then those given
        if travel_exceedance is None:
            self.travel_exceedance, travel_z, stop_z = None, 3.0, 3.0
        else:
            from scipy.stats import norm

            p = float(_positive("travel_exceedance", travel_exceedance, "probability"))
            if not p < 0.5:
                raise InvalidParameterError(f"travel_exceedance must lie in (0, 0.5) (a probability), got "
                                            f"{travel_exceedance!r}")
            self.travel_exceedance = p
            travel_z, stop_z = float(norm.isf(p / 2)), float(norm.isf(p))
        keywords = dict(travel_limit=travel_limit, load_fraction=load_fraction, min_hull_frequency=min_hull_frequency,
                        min_wheel_damping=min_wheel_damping, total_travel=total_travel, max_hull_sag=max_hull_sag,
                        max_pitch_trim=max_pitch_trim, max_stop_contact=max_stop_contact)
        parts = []
        for cls in CONSTRAINT_TYPES:
            c = cls.from_keyword(keywords[cls.keyword], n)
            if c is not None:
                if isinstance(c, TravelLimit):
                    c.sigmas = travel_z
                elif isinstance(c, StopTravel):
                    c.sigmas = stop_z
                parts.append(c)
        if isinstance(constraints, Constraint):  # one object: the list of it
            constraints = [constraints]
        elif constraints is not None and not isinstance(constraints, (list, tuple)):
            raise InvalidParameterError(f"constraints must be a list of Constraint objects, got "
                                        f"{type(constraints).__name__}")
        for c in () if constraints is None else constraints:
            if not isinstance(c, Constraint):
                raise InvalidParameterError(f"constraints must be Constraint objects, got {type(c).__name__}")
            if any(type(c) is type(other) for other in parts):
                raise InvalidParameterError(f"constraints: {c.keyword} is given twice (a keyword and a "
                                            f"{type(c).__name__}, or two of them)")
            parts.append(c)
        parts = [c.prepare(vehicle, self) for c in parts]
        self.constraints = tuple(parts)
        by_type = {type(c): c for c in parts}

        def limit(cls):
            c = by_type.get(cls)
            return None if c is None else c.limit

        self.travel_limit = limit(TravelLimit)
        self.load_fraction = limit(WheelLoadLimit)
        self.min_hull_frequency = limit(HullFrequencyLimit)
        self.min_wheel_damping = limit(WheelDampingLimit)
        self.total_travel = limit(StopTravel)
        self.max_hull_sag = limit(HullSagLimit)
        self.max_pitch_trim = limit(PitchTrimLimit)
        self.max_stop_contact = limit(StopContactLimit)
        self.travel_sigmas = by_type[TravelLimit].sigmas if TravelLimit in by_type else travel_z
        self.stop_sigmas = by_type[StopTravel].sigmas if StopTravel in by_type else stop_z
        if preload is not None:  # overrides the vehicle's own preload (the designs carry it)
            if "preload" not in vehicle.parameters:
                raise InvalidParameterError(f"preload: {type(vehicle).__name__} has no preload parameter")
            try:
                pre = np.broadcast_to(np.asarray(preload, dtype=float), (n,)).astype(float)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"preload must be a number or one per wheel [N], got {preload!r}") from None
            if not np.all(np.isfinite(pre) & (pre >= 0)):
                raise InvalidParameterError(f"preload must be non-negative and finite [N], got {format_value(pre)}")
            vehicle = vehicle.replace(preload=pre)
            self.vehicle = vehicle
        own = getattr(vehicle, "preload", None) if "preload" in vehicle.parameters else None
        self.preload = None if own is None else np.asarray(own, dtype=float)
        self.penalty_weight = float(_positive("penalty_weight", penalty_weight, "dimensionless", allow_none=False))
        margin = float(constraint_margin) if np.ndim(constraint_margin) == 0 else math.nan
        if not (math.isfinite(margin) and 0 <= margin < 1):
            raise InvalidParameterError(f"constraint_margin must be in [0, 1), got {constraint_margin!r}")
        self.constraint_margin = margin
        # bounds, parametrisation
        self.k_bounds = _bounds("k_bounds", k_bounds, "N/m")
        self.c_bounds = _bounds("c_bounds", c_bounds, "N s/m")
        self.knee_bounds = _bounds("knee_bounds", knee_bounds, "m/s")
        self.parametrisation = _choice("parametrisation", parametrisation, PARAMETRISATIONS)
        self.sides = self._sides(sides, vehicle)
        # the parametrisation's wheels: the units (one-track models, per_side), or the stations, each both sides
        if self.sides == "symmetric":
            units = [[2 * i, 2 * i + 1] for i in range(vehicle.n_stations)]
            self.parameter_wheel_labels = tuple(str(i + 1) for i in range(vehicle.n_stations))
        else:
            units = [[i] for i in range(n)]
            self.parameter_wheel_labels = tuple(vehicle.wheel_labels) if two_track else tuple(str(i + 1) for i in range(n))
        self._units = units
        n_p = len(units)
        expand = np.zeros((n, n_p))
        for j, u in enumerate(units):
            expand[u, j] = 1.0
        self.groups = self._groups(parametrisation, groups, n_p)
        self.undamped_wheels = self._undamped(undamped_wheels, vehicle, n_p, self.suspension, units)
        damped = [i for i in range(n_p) if i not in self.undamped_wheels]
        (k_name, c_name), (k_unit, c_unit) = _suspension_names(vehicle)  # the model's schema
        damping_fields = tuple(f for f in self.tuned_fields if f != k_name)  # c_s, or the damper's slopes
        k_groups = self.groups if k_name in self.tuned_fields else []
        c_groups = [[i for i in g if i in damped] for g in self.groups] if damping_fields else []
        c_groups = [g for g in c_groups if g]
        self.k_groups, self.c_groups = tuple(map(tuple, k_groups)), tuple(map(tuple, c_groups))
        self._check_blowoffs(damping_fields, self.c_groups)
        k_map = np.zeros((n_p, len(k_groups)))
        for j, g in enumerate(k_groups):
            k_map[list(g), j] = 1.0
        c_map = np.zeros((n_p, len(c_groups)))
        for j, g in enumerate(c_groups):
            c_map[list(g), j] = 1.0
        k_map, c_map = expand @ k_map, expand @ c_map  # each parameter wheel's value on its units
        labels = self.parameter_wheel_labels
        self.parameter_names = tuple(self._name(k_name, g, labels) for g in k_groups) + tuple(
            self._name(f, g, labels) for f in damping_fields for g in c_groups)
        # per value: its unit and the name of its bounds (a knee velocity [m/s] has its own)
        kinds = [(k_unit, "k_bounds")] * len(k_groups) + [
            ("m/s", "knee_bounds") if f in KNEE_FIELDS else (c_unit, "c_bounds") for f in damping_fields
            for _ in c_groups]
        self.parameter_units = tuple(u for u, _ in kinds)
        self._bound_names = tuple(b for _, b in kinds)
        lo = np.array([getattr(self, b)[0] for b in self._bound_names])
        hi = np.array([getattr(self, b)[1] for b in self._bound_names])
        self.lower, self.upper = lo, hi
        self.solver = get_solver(solver)
        # data (dynamic jit arguments)
        # terrains as exponential components: one unit solve per distinct wave-number, weighted per terrain
        # (complex for oscillatory components: conjugate pairs, weighted and summed to a real variance)
        tracks = [terrain_for_two_track(vehicle, t) for t in terrains] if two_track else None
        # a two-track vehicle: the mean profile's terrains stand for the components below (the two profiles' own
        # arrays are added after); a single-track terrain is the same profile under both tracks (coherence 1)
        components = [tuple(_host_array(x) for x in (t.mean_terrain() if two_track else t).exponential_components())
                      for t in (tracks if two_track else terrains)]
        one_component = all(a.shape == (1,) for _, a in components)
        alphas, index, weights = _component_weights(components)
        f64 = _f64
        data = dict(
            speeds=f64(mission.speeds), speed_weights=f64(mission.shares), alphas=_host_array(alphas),
            alpha_index=np.asarray(index.reshape(-1) if one_component else np.zeros(len(terrains)), dtype=np.int64),
            sigma2s=f64([float(c[0]) for c, _ in components] if one_component else np.ones(len(terrains))),
            component_weights=_host_array(weights), terrain_weights=f64(self.terrain_weights),
            stations=f64(stations), margin=f64(margin),
            penalty_weight=f64(self.penalty_weight),
            baseline_comfort=f64(1.0), k_map=f64(k_map), c_map=f64(c_map), log_lo=f64(np.log(lo)),
            log_span=f64(np.log(hi) - np.log(lo)), balance=np.ones(1))
        for part in (measure, *self.constraints):  # each part's numbers: data, not structure
            data.update({key: f64(value) for key, value in part.arrays().items()})
        difference = False
        if two_track:  # each profile's terrains as weights (T, K) on its distinct wave-numbers (K,)
            for name, parts in (("mean", [t.mean_terrain() for t in tracks]),
                                ("difference", [t.difference_terrain() for t in tracks])):
                present = [q for q in parts if q is not None]
                if not present:
                    continue
                difference = difference or name == "difference"
                a_p, w_p = _profile_weights(parts)
                data[f"{name}_alphas"], data[f"{name}_weights"] = _host_array(a_p), _host_array(w_p)
        linearisation = None
        if self.suspension is not None:  # the baseline curve, the blow-off ratios, the terrains of the fixed point
            damper = self.suspension.damper
            for blowoff, slope in BLOWOFF_OF.items():
                low = np.broadcast_to(np.asarray(getattr(damper, slope), dtype=float), (n,))
                high = np.broadcast_to(np.asarray(getattr(damper, blowoff), dtype=float), (n,))
                data[f"{blowoff}_ratio"] = f64(np.where(low > 0, high / np.where(low > 0, low, 1.0), 0.0))
            linearisation = (DEFAULT_TOL, DEFAULT_MAX_ITERATIONS)
        data = {key: jnp.asarray(value) for key, value in data.items()}
        data["baseline"] = vehicle
        if self.suspension is not None:
            data["suspension"] = self.suspension
            data["terrains"] = tuple(terrains)
        self._data = data
        self._static = _Static(measure, n, len(stations), self.solver, self.constraints, one_component,
                               linearisation, damping_fields if self.suspension is not None else (),
                               two_track=two_track, difference=difference)
        # starting point: the baseline projected on the parametrisation (checked in bounds)
        self.initial_values = self._project(vehicle, self.suspension)
        base_design = self.vehicle_from_values(self.initial_values)
        check_stationary(vehicle)
        check_stationary(base_design)
        if two_track:  # the split where every design is symmetric: symmetric parameters on a symmetric baseline
            split = self.sides == "symmetric" and bool(base_design.is_symmetric())
            if split and self.suspension is not None:  # and the curve's and stops' fields not tuned alike on both sides
                split = symmetric_split(base_design, jax.device_get(self.suspension_from_values(self.initial_values)))
            self._static = self._static._replace(split=split)
            squarings = self._two_track_squarings(tracks, stations, split)
        else:
            balance, squarings = self._balance_and_squarings(stations, alphas)
            data["balance"] = jnp.asarray(np.asarray(balance, dtype=np.float64))
        self.solver = dataclasses.replace(self.solver, max_squarings=squarings)
        self._static = self._static._replace(solver=self.solver)
        # the same structure with the modal form alone, for the eager evaluations (None where it does not apply)
        self._fast_static = optimistic_static(self._static, vehicle, data["stations"])
        base = self._evaluate_design(vehicle, self.suspension)
        if not float(base["mission"]) > 0:
            raise InvalidParameterError("the baseline comfort measure is zero: nothing to tune")
        static_load = np.asarray(base["static_load"])
        if self.load_fraction is not None and not np.all(static_load > 0):
            raise InvalidParameterError(
                f"load_fraction needs positive static wheel loads, got {format_value(static_load)} N")
        data["baseline_comfort"] = jnp.asarray(np.asarray(base["mission"], dtype=np.float64))
        self.baseline_comfort = float(base["mission"])
        self.baseline_metrics = self.evaluate(vehicle)

    def _evaluate_design(self, vehicle, suspension=None):
        """The compiled metrics of a concrete design: a two-track design that is not left/right symmetric
        takes the general solve (the problem's symmetric split is exact for symmetric designs only)."""
        static, fast = self._static, self._fast_static
        if static.split and not vehicle.is_symmetric():
            static = static._replace(split=False)
            fast = None if fast is None else fast._replace(split=False)
        return _evaluate(static, fast, self._data, vehicle, suspension)

    def _two_track_squarings(self, tracks, stations, split):
        """The static number of squarings of the two-track forcing exponentials: the need of the
        baseline and of the stiffest, most damped design within the bounds (``outputs._two_track``'s
        sizing, for each profile, each terrain and each weighting filter of the outputs), plus head-room."""
        n = self.vehicle.n_wheels
        (k_name, c_name), _ = _suspension_names(self.vehicle)
        big = self.vehicle.replace(**{k_name: np.full(n, self.k_bounds[1]), c_name: np.full(n, self.c_bounds[1])})
        names = {id(f): name for name, f in FILTERS.items()}
        used = [f for _, _, f in _named_blocks(self._static, self.vehicle, jnp.asarray(stations)) if f is not None]
        filters = {None} | ({names[id(f)] for f in used} if all(id(f) in names for f in used) else set(FILTERS))
        solver = dataclasses.replace(self.solver, max_squarings=None)
        need = 0
        for track in tracks:
            for filt in sorted(filters, key=str):
                size = two_track_sizer(track, np.asarray(self.mission.speeds), split, filt)
                for v in (self.vehicle, big):
                    need = max(need, getattr(size(solver, v), "max_squarings", None) or 0)
        return need + _EXTRA_SQUARINGS

    # -- construction helpers
    @staticmethod
    def _sides(sides, vehicle):
        """``sides`` of a two-track vehicle (default ``"symmetric"``); None for a one-track model."""
        if getattr(vehicle, "n_tracks", 1) != 2:
            if sides is not None:
                raise InvalidParameterError(f"sides is for a two-track vehicle; {type(vehicle).__name__} has one "
                                            f"track, got sides={sides!r}")
            return None
        return _choice("sides", "symmetric" if sides is None else sides, SIDES)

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
    def _check_suspension(suspension, vehicle):
        """The nonlinear suspension (None: a linear problem), checked against the vehicle."""
        if suspension is None:
            return None
        if not isinstance(suspension, NonlinearSuspension) or not is_concrete(suspension):
            raise InvalidParameterError(f"suspension must be a concrete trackride_jax.NonlinearSuspension, got "
                                        f"{type(suspension).__name__}")
        suspension.check_wheels(vehicle)
        # one value per suspension unit in every field, in the model's contact order: one structure and shape
        # for every design
        suspension = suspension.per_unit(vehicle)
        n = vehicle.n_wheels
        return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, dtype=jnp.float64), (n,)), suspension)

    @staticmethod
    def _tuned_fields(parameters, vehicle, suspension):
        """The tuned fields: the model's stiffness and damping (linear), or its stiffness and the damper
        curve's slopes (nonlinear; default stiffness, c_bump and c_rebound)."""
        (k_name, c_name), _ = _suspension_names(vehicle)
        valid = (k_name, c_name) if suspension is None else (k_name, *DAMPER_FIELDS)
        if parameters is None:
            return (k_name, c_name) if suspension is None else (k_name, "c_bump", "c_rebound")
        if isinstance(parameters, str):
            parameters = (parameters,)
        try:
            given = tuple(str(p) for p in parameters)
        except TypeError:
            raise InvalidParameterError(f"parameters must be a sequence of field names {list(valid)}, got "
                                        f"{parameters!r}") from None
        unknown = [p for p in given if p not in valid]
        if unknown or not given or len(set(given)) != len(given):
            hint = "" if suspension is not None or not set(unknown) & set(DAMPER_FIELDS) else \
                " (the damper curve's slopes need suspension=NonlinearSuspension(...))"
            raise InvalidParameterError(f"parameters must be distinct names among {list(valid)}, got "
                                        f"{list(given)!r}{hint}")
        return tuple(p for p in valid if p in given)  # the values' order

    def _check_blowoffs(self, damping_fields, c_groups):
        """A tuned blow-off slope or knee needs a finite knee on every damped wheel of its side."""
        if self.suspension is None:
            return
        d = self.suspension.damper
        n = self.vehicle.n_wheels
        for blowoff, knee in (("c_bump_blowoff", "v_knee_bump"), ("c_rebound_blowoff", "v_knee_rebound"),
                              ("v_knee_bump", "v_knee_bump"), ("v_knee_rebound", "v_knee_rebound")):
            if blowoff not in damping_fields:
                continue
            v = np.broadcast_to(np.asarray(getattr(d, knee), dtype=float), (n,))
            wheels = sorted(i for g in c_groups for i in g if not np.isfinite(v[i]))
            if wheels:
                raise InvalidParameterError(f"parameters: {blowoff} is tuned but {knee} is infinite (no blow-off) at "
                                            f"wheel(s) {wheels} (0-based); give those wheels a knee or leave "
                                            f"{blowoff} out")

    @staticmethod
    def _undamped(undamped, vehicle, n, suspension=None, units=None):
        """The parameter wheels (0..n-1) without a damper; ``units``: each one's suspension units
        (default one unit each); by default those whose units all have c_s = 0."""
        if undamped is None:
            units = [[i] for i in range(n)] if units is None else units
            if suspension is not None:  # no damper: both low-speed slopes 0 (per unit, the problem's suspension)
                d = suspension.damper
                zero = (np.asarray(d.c_bump) == 0) & (np.asarray(d.c_rebound) == 0)
                return tuple(i for i in range(n) if np.all(zero[units[i]]))
            damping = np.asarray(getattr(vehicle, _suspension_names(vehicle)[0][1]))
            return tuple(i for i in range(n) if np.all(damping[units[i]] == 0))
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
    def _name(field, group, labels):
        """``field`` for a group of every parameter wheel, else ``field[labels of the group]`` (wheel 1 = leading
        wheel; a two-track vehicle's station numbers, or its units' labels L1, R1, ... per side)."""
        if len(group) == len(labels) and len(labels) > 1:
            return field
        return f"{field}[{','.join(labels[i] for i in group)}]"

    def _project(self, vehicle, suspension=None):
        """Values of the parameters that represent ``vehicle`` (and, for a nonlinear problem, its
        ``suspension``; default the problem's) (geometric mean over each group; a group of equal
        values is that value exactly, so a design's values, bounds included, round-trip)."""
        (k_name, c_name), _ = _suspension_names(self.vehicle)
        n = self.vehicle.n_wheels
        blocks = [(k_name, np.asarray(getattr(vehicle, k_name), dtype=float), self.k_groups)]
        if self.suspension is None:
            blocks.append((c_name, np.asarray(getattr(vehicle, c_name), dtype=float), self.c_groups))
        else:
            damper = (self.suspension if suspension is None else suspension).damper
            blocks += [(f, np.broadcast_to(np.asarray(getattr(damper, f), dtype=float), (n,)), self.c_groups)
                       for f in self._static.damper_fields]
        values = []
        for field, arr, groups in blocks:
            for g in groups:
                vals = arr[[u for i in g for u in self._units[i]]]
                if not np.all(vals > 0):
                    raise InvalidParameterError(
                        f"{field} of wheel(s) {list(g)} must be positive to start from, got {format_value(vals)}"
                        + (" (give undamped_wheels for wheels without a damper)" if field != k_name else ""))
                # exp(log p) is not p to the last bit (exp(log 2000.0) = 1999.9999999999998)
                values.append(float(vals[0]) if np.all(vals == vals[0]) else float(np.exp(np.mean(np.log(vals)))))
        values = _snap_to_bounds(np.array(values), self.lower, self.upper)
        for i, name in enumerate(self.parameter_names):
            if not self.lower[i] <= values[i] <= self.upper[i]:
                bname = self._bound_names[i]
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
        (k_name, c_name), _ = _suspension_names(self.vehicle)
        k_big = self.k_bounds[1]
        if self.suspension is not None:  # a stop's equivalent rate adds to k_s (up to its rate at contact)
            k_big += sum(float(np.max(np.asarray(stop.rate))) for _, stop in self.suspension.stops())
        big = self.vehicle.replace(**{k_name: np.full(n, k_big), c_name: np.full(n, self.c_bounds[1])})
        beta = float(np.max(np.abs(alphas))) * float(np.max(self.mission.speeds))  # |a|: oscillatory components
        lags = np.asarray(self.vehicle.lag_distances)
        steps = np.diff(lags)  # one contact: no delay between inputs
        delta = (float(np.max(steps)) if steps.size else 0.0) / float(np.min(self.mission.speeds))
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
        """Unconstrained position u from parameter values (within the bounds) [N/m, N s/m].

        A value on a bound (or within a few rounding units of it, as an optimiser's result may
        be) maps to the finite position x = 1e-12 from that end of the box (abs(u) = 27.6), so any
        result, a bound-hugging one included, restarts.
        """
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != (self.n_params,):
            raise InvalidParameterError(f"values must have {self.n_params} entries {list(self.parameter_names)}, "
                                        f"got shape {values.shape}")
        slack = 1e-12
        if not np.all(np.isfinite(values) & (values >= self.lower * (1 - slack)) & (values <= self.upper * (1 + slack))):
            raise InvalidParameterError(f"values must lie within the bounds, got {format_value(values)} "
                                        f"(lower {format_value(self.lower)}, upper {format_value(self.upper)})")
        x = (np.log(values) - np.log(self.lower)) / (np.log(self.upper) - np.log(self.lower))
        x = np.clip(x, _EDGE, 1.0 - _EDGE)
        return np.log(x) - np.log1p(-x)

    def position_from_vehicle(self, vehicle: Vehicle, suspension=None) -> np.ndarray:
        """Unconstrained position of a design (projected on the parametrisation; must be in bounds); for a
        nonlinear problem the damper slopes are those of ``suspension`` (default the problem's)."""
        return self.position_from_values(self._project(vehicle, suspension))

    def values_from_position(self, u):
        """Parameter values [N/m for k_s, N s/m for c_s] at position u (jittable)."""
        return _position_to_values(self._data, jnp.asarray(u, dtype=jnp.float64))

    def values_in_bounds(self, u) -> np.ndarray:
        """Parameter values [N/m, N s/m] at concrete position(s) u, shape (..., n_params), inside the
        bounds exactly (numpy): those of :meth:`values_from_position` (which can round one unit past
        a bound), clipped to the bounds, and the bound itself where u is at or beyond the position a
        value on that bound starts from (x <= 2e-12 of the log box from its end, see
        :meth:`position_from_values`). So a result on a bound is the bound's value, and a design
        saved, read back and restarted from keeps it exactly."""
        from scipy.special import expit

        u = np.asarray(u, dtype=np.float64)
        if u.shape[-1:] != (self.n_params,):
            raise InvalidParameterError(f"u must have {self.n_params} entries {list(self.parameter_names)} in its "
                                        f"last axis, got shape {u.shape}")
        values = np.asarray(self.values_from_position(u))  # elementwise: any leading axes
        values = np.clip(values, self.lower, self.upper)
        values = np.where(expit(u) <= 2 * _EDGE, self.lower, values)
        return np.where(expit(-u) <= 2 * _EDGE, self.upper, values)

    def vehicle_from_values(self, values) -> Vehicle:
        """The design with these parameter values (k_s, c_s per the parametrisation; jittable). For a
        nonlinear problem its linear part: the tuned k_s, and c_s = (c_bump + c_rebound) / 2 of the
        tuned curve (:meth:`suspension_from_values` is the curve itself)."""
        return _values_to_vehicle(self._static, self._data, jnp.asarray(values, dtype=jnp.float64))

    def suspension_from_values(self, values):
        """The nonlinear suspension with these parameter values (None for a linear problem; jittable): the
        baseline's curve with the tuned slopes (a blow-off slope not tuned keeps its ratio to its
        low-speed slope), knees and stops as given."""
        return _values_to_suspension(self._static, self._data, jnp.asarray(values, dtype=jnp.float64))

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
        ``log(lower) <= log values <= log(upper)`` (e.g. scipy L-BFGS-B). Concrete values take the
        modal closed form alone first, and the full solver choice where it refuses the design.
        """
        return objective_log_and_grad(self._static, self._fast_static, self._data,
                                      jnp.asarray(log_values, dtype=jnp.float64))

    def evaluate(self, vehicle: Vehicle, suspension=None) -> TuningMetrics:
        """Exact metrics of any design with the baseline's structure (eager, numpy out). For a nonlinear
        problem, of the statistical linearisation of ``vehicle`` (its c_s unused) with ``suspension``
        (default the problem's), which must have the baseline's stops."""
        if type(vehicle) is not type(self.vehicle) or vehicle.n_wheels != self.vehicle.n_wheels:
            raise InvalidParameterError(f"vehicle must be a {type(self.vehicle).__name__} with the baseline's number "
                                        f"of wheels, got {type(vehicle).__name__}")
        if self.suspension is None:
            if suspension is not None:
                raise InvalidParameterError("suspension: this problem has a linear damper (c_s); give suspension= to "
                                            "TuningProblem to tune a damper curve")
        else:
            suspension = self.suspension if suspension is None else self._check_suspension(suspension, vehicle)
            if jax.tree.structure(suspension) != jax.tree.structure(self.suspension):
                raise InvalidParameterError("suspension must have the baseline suspension's stops (bump_stop, "
                                            "rebound_stop present or absent alike)")
        out = jax.device_get(self._evaluate_design(vehicle, suspension))
        ms = np.asarray(out["ms"])
        rms = not self.measure_object.reported_mean_square
        mission = float(out["mission"])
        return TuningMetrics(np.asarray(self.mission.speeds), np.sqrt(ms) if rms else ms,
                             math.sqrt(mission) if rms else mission, float(out["comfort"]), float(out["penalty"]),
                             float(out["cost"]), np.asarray(out["bounce"]), np.asarray(out["pitch"]),
                             np.asarray(out["deflection"]), np.asarray(out["load_ratio"]),
                             np.asarray(out["static_load"]), float(out["hull_frequency"]),
                             float(out["wheel_damping"]), np.asarray(out["static_position"]), float(out["hull_sag"]),
                             float(out["pitch_trim"]), *(np.asarray(out[k]) if k in out else None
                                                          for k in ("bump_contact", "rebound_contact",
                                                                    "mean_deflection")))

    def constraint_report(self, metrics: TuningMetrics, values=None) -> ConstraintReport:
        """Each constraint's worst value over speeds and terrains, met/violated, with its margin."""
        speeds = np.asarray(self.mission.speeds)
        ordered = sorted(self.constraints, key=lambda c: c.report_rank)  # stable: the report's sections
        items = [item for c in ordered for item in c.report(metrics, speeds)]
        if getattr(self.vehicle, "n_tracks", 1) == 2:  # a two-track vehicle's wheels: L1, R1, ... (side, station)
            labels = self.vehicle.wheel_labels
            items = [it._replace(label=labels[it.wheel]) if 0 <= it.wheel < len(labels) else it for it in items]
        at_bounds = ()
        if values is not None:
            x = (np.log(values) - np.log(self.lower)) / (np.log(self.upper) - np.log(self.lower))
            at_bounds = tuple(n for n, xi in zip(self.parameter_names, x) if xi < 0.01 or xi > 0.99)
        return ConstraintReport(tuple(items), all(it.met for it in items), at_bounds,
                                (self.travel_sigmas, self.stop_sigmas))

    def settings(self) -> dict:
        """The settings as plain Python values (for checkpoints: a resume must use the same)."""
        out = dict(measure=self.measure, parametrisation=self.parametrisation,
                    k_groups=[list(g) for g in self.k_groups], c_groups=[list(g) for g in self.c_groups],
                    k_bounds=list(self.k_bounds), c_bounds=list(self.c_bounds),
                    speeds=[float(v) for v in self.mission.speeds],
                    speed_weights=[float(w) for w in self.mission.shares],
                    terrains=[_terrain_setting(t) for t in self.terrains],
                    terrain_weights=[float(w) for w in self.terrain_weights],
                    travel_limit=None if self.travel_limit is None else [float(x) for x in self.travel_limit],
                    load_fraction=self.load_fraction, pitch_length=self.pitch_length,
                    stations=np.asarray(self._data["stations"], dtype=float).tolist(),
                    iso_pitch_factor=self.iso_pitch_factor, penalty_weight=self.penalty_weight,
                    constraint_margin=self.constraint_margin, parameter_names=list(self.parameter_names))
        if self.sides is not None:  # listed for a two-track vehicle
            out["sides"] = self.sides
        if self.suspension is not None:  # listed for a damper-curve problem (older checkpoints lack it)
            out["suspension"] = {name: {k: _plain_list(v) for k, v in table.items()}
                                 for name, table in self.suspension.to_dict().items()}
        for key in ("min_hull_frequency", "min_wheel_damping", "total_travel", "preload", "max_hull_sag",
                    "max_pitch_trim", "travel_exceedance", "max_stop_contact"):  # listed when set (older checkpoints lack them)
            value = getattr(self, key)
            if value is not None:
                out[key] = value if np.ndim(value) == 0 else [float(x) for x in np.asarray(value)]
        if "knee_bounds" in self._bound_names:  # only where a knee is tuned (earlier checkpoints lack it)
            out["knee_bounds"] = list(self.knee_bounds)
        return out


def _f64(x):
    """A float64 numpy array for the problem's data: strongly typed once it is a jax array (a weakly
    typed scalar would be another jit signature, so the compiled cost would compile again)."""
    return np.asarray(x, dtype=np.float64)


def _host_array(x):
    """A float64 numpy array, or complex128 for oscillatory terrain components (never a dropped imaginary part)."""
    x = np.asarray(x)
    return x.astype(np.complex128) if np.iscomplexobj(x) else x.astype(np.float64)


def _plain_list(x):
    """A float or a list of floats (JSON-friendly; an infinite knee is inf)."""
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else [float(v) for v in arr]


def _terrain_setting(t):
    """A terrain as plain values: [sigma2, alpha] of a first-order terrain, [class name, components ...]
    of another, and of a two-track terrain its coherence, gauge and single terrain's setting."""
    if isinstance(t, TwoTrackTerrain):
        return ["TwoTrackTerrain", [_plain_number(x) if not isinstance(x, str) else x for x in t.coherence.key()],
                float(t.gauge), _terrain_setting(t.terrain)]
    if isinstance(t, Terrain):
        return [float(t.sigma2), float(t.alpha)]
    return [type(t).__name__] + [[_plain_number(x) for x in np.asarray(part)] for part in t.exponential_components()]


def _plain_number(x):
    """float, or [real, imag] for a complex value (JSON-friendly settings)."""
    return [float(np.real(x)), float(np.imag(x))] if np.iscomplexobj(x) else float(x)


def _component_weights(components):
    """(distinct wave-numbers (K,), each component's index into them before the folding, weights (T, K))
    of T terrains' exponential components ((c, a) per terrain, None: a zero row). The cost keeps
    Re(sum_a W_a U_a) and U(conj a) = conj U(a), so the conjugate pairs of oscillatory components are
    folded (``_fold_conjugates``)."""
    present = [c for c in components if c is not None]
    alphas, index = np.unique(np.concatenate([a for _, a in present]), return_inverse=True)
    weights = np.zeros((len(components), alphas.size), dtype=np.result_type(alphas, *[c for c, _ in present]))
    start = 0
    for t, comp in enumerate(components):
        if comp is None:
            continue
        c, a = comp
        np.add.at(weights[t], index[start:start + a.size], c)
        start += a.size
    if np.iscomplexobj(alphas) or np.iscomplexobj(weights):
        alphas, weights = alphas.astype(np.complex128), weights.astype(np.complex128)
        alphas, weights = _fold_conjugates(alphas, weights)
    return alphas, index, weights


def _profile_weights(parts):
    """(distinct wave-numbers (K,), weights (T, K)) of T terrain models (None: a zero row), the
    conjugate pairs of oscillatory components folded (:func:`_component_weights`)."""
    components = [None if q is None else tuple(_host_array(x) for x in q.exponential_components()) for q in parts]
    alphas, _, weights = _component_weights(components)
    return alphas, weights


def _fold_conjugates(alphas, weights):
    """Drop each wave-number with Im a < 0 whose conjugate is present, moving its weight onto it.

    Re(w+ U + w- conj U) = Re((w+ + conj w-) U) for any weights, so the folded sum is the same real
    variance with half the complex solves (the cost takes the real part). The pairs are those of
    ``solvers._covariance.conjugate_pairs``.
    """
    from ...solvers._covariance import conjugate_pairs

    pairs = conjugate_pairs(alphas)
    if pairs is None:
        return alphas, weights
    kept, source, flip = pairs
    folded = weights[:, kept].copy()
    for k in np.nonzero(flip)[0]:
        folded[:, source[k]] += np.conj(weights[:, k])
    return alphas[kept], folded
