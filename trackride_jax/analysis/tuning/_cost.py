"""The compiled cost of a tuning problem: every output of a design from one filter-extended
system, the comfort measure, the constraint penalty (jittable, exactly differentiable).

The design is read through the vehicle-model protocol: the hull-coordinate accelerations, the
suspension deflections (``suspension_deflection_matrix``) and the dynamic contact forces
(``contact_force_rows``) are output blocks of every evaluation, the measure (``_measures``) adds
its own, and each block is read back by name; the constraints (``_constraints``) read the
design's deflections, load ratios, statics and modes."""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import is_concrete
from ...model._protocol import contact_force_rows, coordinate_rows
from ...model._system import filtered_system, per_static_load, vehicle_state_space
from ...outputs._two_track import two_track_block_variances
from ...solvers._auto import MODAL_ILL_CONDITIONED, on_cpu
from ...solvers._covariance import elimination_for_repeated_modes, filters_repeat_modes, variance_with_status
from ...solvers._lyapunov import Auto
from ._constraints import Design, hinge_penalty, static_contact_loads
from ._parametrisation import _position_to_values, _values_to_suspension, _values_to_vehicle

_EXTRA_SQUARINGS = 1  # head-room over the squarings the bound designs need (norms may grow 2x)


# -- the problem --------------------------------------------------------------------------------

class _Static(NamedTuple):
    """Hashable structure of a problem (jit static argument)."""

    measure: Any  # a Measure (compares by structure: class, registry output, terms)
    n_wheels: int
    n_stations: int
    solver: Any  # carries max_squarings, sized for every design within the bounds
    constraints: tuple = ()  # Constraint objects (compare by class: their limits are data)
    one_component: bool = True  # every terrain has one exponential component (a gather, no weight matrix)
    linearisation: tuple | None = None  # (tol, max_iterations) of a nonlinear suspension's linearisation; None: linear
    damper_fields: tuple = ()  # the tuned damper-curve slopes of a nonlinear problem (``_parametrisation``)
    two_track: bool = False  # a two-track vehicle: the mean and difference profiles' forcing (``_two_track_variances``)
    split: bool = False  # two-track: every design is left/right symmetric, so the symmetric split is exact
    difference: bool = False  # two-track: some terrain has a difference profile (tracks not identical)

    @property
    def nonlinear(self) -> bool:
        """The design has a nonlinear suspension: every output is of its statistical linearisation."""
        return self.linearisation is not None

    @property
    def modal(self) -> bool:
        """A constraint reads the modes (an eigen-decomposition per design)."""
        return any(c.needs == "modes" for c in self.constraints)

    @property
    def static_limits(self) -> bool:
        """A constraint reads the static equilibrium."""
        return any(c.needs == "static" for c in self.constraints)


def hull_acceleration_rows(model):
    """Rows (n_hull, n_a) on X_a: the acceleration of each hull coordinate (``model.hull_coordinates``)."""
    rows = model.linear_system().augmented_rows()
    return rows[jnp.asarray([model.velocity_index(c) for c in model.hull_coordinates])]


def _named_blocks(static, model, stations):
    """[(name, rows, filter)]: the hull accelerations, the suspension deflections and the dynamic
    contact forces of every evaluation, then the measure's rows; unfiltered blocks first (the order
    of the outputs in both the combined system and the one-system-per-filter-copy split)."""
    blocks = [("hull", hull_acceleration_rows(model), None),
              ("deflection", coordinate_rows(model, model.suspension_deflection_matrix()), None),
              ("contact_force", contact_force_rows(model), None)]
    blocks += list(static.measure.blocks(model, stations))
    return [b for b in blocks if b[2] is None] + [b for b in blocks if b[2] is not None]


def _output_blocks(static, vehicle, stations):
    """(rows, filter) blocks of :func:`_named_blocks`."""
    return [(rows, f) for _, rows, f in _named_blocks(static, vehicle, stations)]


def _split_outputs(named, var):
    """Block name -> its variances var[..., lo:hi] (the layout from the blocks' row counts, static)."""
    out, start = {}, 0
    for name, rows, _ in named:
        k = rows.shape[0]
        out[name] = var[..., start:start + k]
        start += k
    return out


def _one_filter_copy_each(blocks):
    """The blocks as systems of one filter copy each, with the copy's state slice in the combined
    system: [(blocks, (start, stop))], the unfiltered rows riding on the first system."""
    plain = [(r, f) for r, f in blocks if f is None]
    single = [(r[i:i + 1], f) for r, f in blocks if f is not None for i in range(r.shape[0])]
    systems, offset = [], 0
    for j, (row, f) in enumerate(single):
        n_f = f.A.shape[0]
        systems.append(((plain if j == 0 else []) + [(row, f)], (offset, offset + n_f)))
        offset += n_f
    return systems


def _two_track_variances(static, data, vehicle):
    """:func:`_variances` of a two-track design: every block through the two-track kernel
    (``outputs._two_track.two_track_block_variances``: the mean profile's and the difference profile's
    single-profile variances added, by the symmetric split where every design is symmetric), the
    terrains as weights on the wave-numbers of each profile (``mean_*``, ``difference_*`` data)."""
    named = _named_blocks(static, vehicle, data["stations"])
    mean = (data["mean_weights"], data["mean_alphas"])
    difference = (data["difference_weights"], data["difference_alphas"]) if static.difference else None
    var, status = two_track_block_variances(vehicle, data["speeds"], [(rows, f) for _, rows, f in named], mean,
                                            difference, static.split, static.solver)
    refused = jnp.any(status == MODAL_ILL_CONDITIONED) if _is_optimistic(static.solver) else jnp.asarray(False)
    return _split_outputs(named, jnp.maximum(var, 0.0)), refused


def _variances(static, data, vehicle):
    """Variances of every output block, name -> shape (T, S, k) (terrain, speed, row) in SI units^2,
    and whether the modal-only solver refused the design."""
    if static.two_track:
        return _two_track_variances(static, data, vehicle)
    fx, dx = vehicle_state_space(vehicle)
    nx = fx.shape[0]
    named = _named_blocks(static, vehicle, data["stations"])
    blocks = [(rows, f) for _, rows, f in named]
    filters = [(f, r.shape[0]) for r, f in blocks if f is not None]
    balance = data["balance"]  # of the combined system: [vehicle states, filter states, terrain input]
    if _is_optimistic(static.solver) and filters_repeat_modes(filters):
        # tune's modal-only step: Wk with We, or one filter at several stations, repeat modes in one
        # system, but the measure needs each filtered output's variance only (never a covariance
        # between two filters' outputs), so one system per filter copy (a principal block of the
        # combined, block lower triangular system, with its slice of the balancing) takes the modal form
        systems = [(filtered_system(fx, dx, part), jnp.concatenate([balance[:nx], balance[nx + lo:nx + hi],
                                                                    balance[-1:]]))
                   for part, (lo, hi) in _one_filter_copy_each(blocks)]
        solver = static.solver
    else:
        systems = [(filtered_system(fx, dx, blocks), balance)]
        # Wk with We, or one filter at several stations, repeat modes for every design: no modal branch
        solver = elimination_for_repeated_modes(static.solver, filters)

    def per_alpha(alpha):  # modal: the closed form; other solvers: the balanced, sized block elimination
        parts = [variance_with_status(fx_ext, dx_ext, vehicle.lag_distances, alpha, data["speeds"], rows,
                                      "exact", solver, balance=bal) for (fx_ext, dx_ext, rows), bal in systems]
        return jnp.concatenate([v for v, _ in parts], axis=-1), jnp.stack([st for _, st in parts])

    unit, status = jax.vmap(per_alpha)(data["alphas"])  # (A, S, O): unit components, one per distinct wave-number
    refused = jnp.any(status == MODAL_ILL_CONDITIONED) if _is_optimistic(solver) else jnp.asarray(False)
    if static.one_component:
        var = data["sigma2s"][:, None, None] * unit[data["alpha_index"]]
    else:  # terrain t = sum_a W[t, a] (unit component a): the response is linear in the correlation
        var = jnp.tensordot(data["component_weights"], unit, axes=1)
        var = jnp.real(var) if jnp.iscomplexobj(var) else var  # conjugate pairs of oscillatory components
    return _split_outputs(named, jnp.maximum(var, 0.0)), refused


def _terrain_data(static, data, t, speed):
    """The problem's data for terrain t alone at one speed [m/s] (the variances of one linearised design)."""
    out = dict(data, speeds=speed[None])
    if static.two_track:  # each profile's terrain weights (T, K)
        for name in ("mean_weights", "difference_weights"):
            if name in data:
                out[name] = data[name][t:t + 1]
    if static.one_component:
        out["sigma2s"], out["alpha_index"] = data["sigma2s"][t:t + 1], data["alpha_index"][t:t + 1]
    else:
        out["component_weights"] = data["component_weights"][t:t + 1]
    return out


def _linearised_variances(static, data, vehicle, suspension):
    """The outputs of a nonlinear suspension's statistical linearisation at every terrain and speed.

    At each (terrain, speed) the Gaussian equivalent linearisation (``outputs._linearisation``:
    the fixed point of c_eq, k_eq and the mean, differentiable by the implicit function theorem)
    gives the equivalent linear vehicle, whose output blocks are those of :func:`_variances`
    (one solve for all of them); the stop-contact probabilities are the Gaussian tails of its
    deflections about their mean offset. Returns (block name -> variances (T, S, k), (bump,
    rebound) stop-contact probabilities (T, S, N), the mean deflection offsets mu_d (T, S, N) [m],
    whether the modal-only solver refused a design).
    """
    from ...outputs._linearisation import NOT_FINITE, equivalent_design

    tol, max_iterations = static.linearisation
    speeds = data["speeds"]
    blocks, refused = [], jnp.asarray(False)
    contact = {"bump": [], "rebound": []}
    means = []
    for t, terrain in enumerate(data["terrains"]):
        eq, mu_d, status = jax.vmap(lambda v: equivalent_design(vehicle, suspension, terrain, v, static.solver, tol,
                                                                max_iterations, static.split))(speeds)

        def at_speed(eq, v, t=t):
            out, ref = _variances(static, _terrain_data(static, data, t, v), eq)
            return {name: var[0, 0] for name, var in out.items()}, ref

        out, ref = jax.vmap(at_speed)(eq, speeds)
        blocks.append(out)
        means.append(mu_d)
        sigma_d = jnp.sqrt(out["deflection"])
        for side in contact:
            stop = getattr(suspension, f"{side}_stop")
            contact[side].append(jnp.zeros_like(sigma_d) if stop is None else stop.contact_probability(mu_d, sigma_d))
        refused = refused | jnp.any(ref)
        if _is_optimistic(static.solver):  # a modal refusal inside the fixed point: its covariance is NaN
            refused = refused | jnp.any(status == NOT_FINITE)
    outputs = {name: jnp.stack([b[name] for b in blocks]) for name in blocks[0]}
    return outputs, (jnp.stack(contact["bump"]), jnp.stack(contact["rebound"])), jnp.stack(means), refused


# -- tune's optimistic evaluation ---------------------------------------------------------------
# An undecided Auto compiles, in the cost's value and gradient, the modal closed form *and* its
# Bartels-Stewart fallback under a ``cond``. ``tune`` instead compiles the cost with the modal form
# alone (``Auto(method="modal")``: a design it refuses gives NaN, as in an eager call's first pass)
# and evaluates again with the full choice - the one an undecided Auto gives - whenever a modal
# evaluation (a step's or a line-search trial's) was refused, and for the rest of the run. Every
# evaluation returns its refusal in ``_Parts.refused`` (``_optimiser._Evaluator``), so the program
# stays pure (no host callback: the persistent compilation cache can keep it). The values are the
# modal branch's, equal to the cond's up to rounding.


def _is_optimistic(solver):
    return isinstance(solver, Auto) and solver.method == "modal"


def optimistic_static(static, vehicle, stations):
    """The problem's structure with the modal-only solver, or None where it does not apply.

    It applies on the CPU to an undecided Auto (the default). Output filters that repeat a mode
    (Wk with We, one filter at several stations) then take one system per filter copy
    (``_variances``); the full step keeps block elimination on the combined system there.
    """
    solver = static.solver
    if not (isinstance(solver, Auto) and solver.method is None and on_cpu()):
        return None
    filters = []

    def rows_of(v, s):
        blocks = _output_blocks(static, v, s)
        filters.extend(f for _, f in blocks)
        return [r for r, _ in blocks]

    jax.eval_shape(rows_of, vehicle, stations)  # the filters, without computing a row
    if any(f is not None and filters_repeat_modes([(f, 1)]) for f in filters):
        return None  # a filter whose own poles repeat (none of the package's)
    return static._replace(solver=dataclasses.replace(solver, method="modal"))


class _Parts(NamedTuple):
    cost: jax.Array
    comfort: jax.Array  # normalised (1 at the baseline)
    penalty: jax.Array
    travel: jax.Array  # worst 3 sigma_d / L over wheels, speeds, terrains (0 if unconstrained)
    load: jax.Array  # worst sigma_F / (f F_static) (0 if unconstrained)
    refused: jax.Array  # the modal-only solver refused the design (always False otherwise)
    stop_contact: jax.Array = 0.0  # largest stop-contact probability of a nonlinear suspension (0 for a linear one)


def _coordinate_column(model, name):
    """Column of coordinate ``name`` in the hull block, or None for a model without it (static)."""
    names = [model.coordinates[i].name for i in model.hull_coordinates]
    return names.index(name) if name in names else None


def _evaluate_vehicle(static, data, vehicle, suspension=None):
    """All metrics of a design (jittable): a dict of arrays. A nonlinear problem's design is the
    linear ``vehicle`` and its ``suspension``, every response output that of its linearisation."""
    n = static.n_wheels
    contact = mean_defl = None
    if static.nonlinear:
        outputs, contact, mean_defl, refused = _linearised_variances(static, data, vehicle, suspension)
    else:
        outputs, refused = _variances(static, data, vehicle)
    hull = outputs["hull"]
    ib, ip = _coordinate_column(vehicle, "hull_bounce"), _coordinate_column(vehicle, "hull_pitch")
    nan = jnp.full(hull.shape[:-1], jnp.nan)
    bounce_v = hull[..., ib] if ib is not None else nan
    pitch_v = hull[..., ip] if ip is not None else nan
    defl = jnp.sqrt(outputs["deflection"])
    load = jnp.sqrt(outputs["contact_force"])
    ms = static.measure.mean_square(outputs, vehicle, data)
    mission = jnp.sum(data["terrain_weights"][:, None] * data["speed_weights"][None, :] * ms)
    comfort = mission / data["baseline_comfort"]
    static_load = static_contact_loads(vehicle)
    ratio = per_static_load(load, static_load)
    design = Design(vehicle, defl, ratio, static_load, contact, mean_defl)
    penalty = data["penalty_weight"] * hinge_penalty(static.constraints, data, design)
    worst = {type(c).__name__: c.worst(data, design) for c in static.constraints}
    zero = jnp.asarray(0.0)
    if static.modal:  # lowest hull-mode frequency, lowest wheel-mode damping ratio
        hull_f, wheel_z = design.modes
    else:
        hull_f = wheel_z = jnp.asarray(jnp.nan)
    if static.static_limits:
        _, s_pos, sag, trim = design.static
        static_out = dict(static_position=s_pos, hull_sag=sag, pitch_trim=trim)
    else:
        static_out = dict(static_position=jnp.full(n, jnp.nan), hull_sag=jnp.asarray(jnp.nan),
                          pitch_trim=jnp.asarray(jnp.nan))
    if contact is not None:
        contact_out = dict(bump_contact=contact[0], rebound_contact=contact[1], mean_deflection=mean_defl,
                           stop_contact=jnp.maximum(jnp.max(contact[0]), jnp.max(contact[1])))
    else:
        contact_out = dict(stop_contact=zero)
    return dict(ms=ms, mission=mission, comfort=comfort, penalty=penalty, cost=comfort + penalty,
                bounce=jnp.sqrt(bounce_v), pitch=jnp.sqrt(pitch_v), deflection=defl, load_ratio=ratio,
                static_load=static_load, travel_g=worst.get("TravelLimit", zero),
                load_g=worst.get("WheelLoadLimit", zero), hull_frequency=hull_f, wheel_damping=wheel_z,
                refused=refused, **static_out, **contact_out)


def _objective_values(static, data, values):
    out = _evaluate_vehicle(static, data, _values_to_vehicle(static, data, values),
                            _values_to_suspension(static, data, values))
    return out["cost"], _Parts(out["cost"], out["comfort"], out["penalty"], out["travel_g"], out["load_g"],
                               out["refused"], out["stop_contact"])


def _objective(static, data, u):
    return _objective_values(static, data, _position_to_values(data, u))


@functools.partial(jax.jit, static_argnums=0)
def _objective_jit(static, data, u):
    """(cost, parts) at position u: one compiled function whose trace every caller shares (the
    tuning run's value and gradient, :meth:`TuningProblem.objective`)."""
    return _objective(static, data, u)


def _cost_at_position(static, data, u):
    return _objective_jit(static, data, u)[0]


@functools.partial(jax.jit, static_argnums=0)
def _cost_at_values(static, data, values):
    return _objective_values(static, data, values)[0]


@functools.partial(jax.jit, static_argnums=0)
def _objective_log_and_grad(static, data, log_values):
    """(cost, d cost / d log values, refused) at log parameter values."""
    (value, parts), grad = jax.value_and_grad(lambda x: _objective_values(static, data, jnp.exp(x)),
                                              has_aux=True)(log_values)
    return value, grad, parts.refused


def _modal_first(static, fast, concrete, function, refused_of, *args):
    """``function(structure, *args)`` with the modal-only structure ``fast`` first where the inputs
    are ``concrete`` (half the compile time, as ``tune``'s step), again with the full ``static``
    where ``refused_of(output)`` says the modal form refused the design; traced inputs, or ``fast``
    None, take the full choice."""
    if fast is not None and concrete:
        out = function(fast, *args)
        if not bool(refused_of(out)):
            return out
    return function(static, *args)


def objective_log_and_grad(static, fast, data, log_values):
    """(cost, d cost / d log values) for an outside optimiser, modal form first (``_modal_first``)."""
    return _modal_first(static, fast, is_concrete(log_values), _objective_log_and_grad, lambda out: out[2],
                        data, log_values)[:2]


@functools.partial(jax.jit, static_argnums=0)
def _forcing_matrix_jit(static, vehicle, stations, beta):
    """[[F_ext, D_ext 1], [0, -beta]]: the forcing exponentials' matrix with all terrain inputs at 1."""
    fx, dx = vehicle_state_space(vehicle)
    fx_ext, dx_ext, _ = filtered_system(fx, dx, _output_blocks(static, vehicle, stations))
    nx = fx_ext.shape[0]
    m = jnp.zeros((nx + 1, nx + 1))
    return m.at[:nx, :nx].set(fx_ext).at[:nx, nx].set(dx_ext.sum(axis=1)).at[nx, nx].set(-beta)


_PARAMETER_KEYS = ("k_map", "c_map", "log_lo", "log_span", "suspension", "c_bump_blowoff_ratio",
                   "c_rebound_blowoff_ratio")  # not needed to evaluate a design


def _evaluate(static, fast, data, vehicle, suspension=None):
    """Metrics of a design (eager); the parametrisation's arrays are left out of the jit key.

    Like ``tune``'s step, a concrete design is evaluated with the modal-only structure ``fast``
    (``optimistic_static``) first and again with the full solver choice only when the modal form
    refused it (``_modal_first``).
    """
    data = {k: v for k, v in data.items() if k not in _PARAMETER_KEYS}
    return _modal_first(static, fast, is_concrete(vehicle, suspension), _evaluate_jit, lambda out: out["refused"],
                        data, vehicle, suspension)


@functools.partial(jax.jit, static_argnums=0)
def _evaluate_jit(static, data, vehicle, suspension=None):
    return _evaluate_vehicle(static, data, vehicle, suspension)


def _rows_norm(m):
    return float(np.max(np.sum(np.abs(np.asarray(m)), axis=0)))
