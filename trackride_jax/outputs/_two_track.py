"""Exact stationary output variances of a two-track vehicle on a two-track terrain.

The contacts read h_c(t) = z_m(V t - lag_c) + g_c z_d(V t - lag_c), g_c = +1 left, -1 right
(``model._two_track_terrain``), with z_m and z_d independent single profiles. The response is
linear in h, so the variance of any output y = r X_a (r a row on X_a = [X; h]) is

    var(y) = var(response of x' = F_X x + D_X h_m, y = r [x; h_m], to z_m)
           + var(response of x' = F_X x + D_X G h_d, y = r_x x + r_h G h_d, to z_d),

G = diag(g_c), h_m, h_d each the one profile at every contact's lag: each term is the
package's single-profile covariance (``solvers._covariance.component_variances``, exact with
the contacts' delays, the zero lag steps between the left and the right wheel of a station
included), once with D_X and the rows' h-columns as they are and once with the right-side
columns negated.

**The symmetric split.** A left/right-symmetric vehicle (the same values on both sides) has
two invariant subspaces, q = P_s q_s + P_a q_a:

* symmetric, q_s = [y_h, theta_h, w_1 .. w_N] with y_Li = y_Ri = w_i: driven by z_m only
  (the left and right inputs are equal), it is exactly the 2+N model of one side with half the
  hull mass and pitch inertia (:func:`~trackride_jax.model._two_track.from_pitch_plane`);
* antisymmetric, q_a = [phi_h, v_1 .. v_N] with y_Li = v_i = -y_Ri: driven by z_d only.

The Galerkin projections M_s = P_s^T M P_s, C_s, K_s, B_s = P_s^T B E_s (E_s: a station's
profile to both of its contacts; E_a: to the left contact +1, the right one -1) are exact
because the subspaces are invariant, and the cross terms vanish (P_s^T K P_a = 0). Each
half-size problem has one contact per station, with the station lags (strictly increasing
when the stations' are), and distinct modes where the full vehicle has a left and a right
wheel-hop mode at the same frequency (which the modal closed form cannot take in one system).
An output's rows map to the halves as r P (positions and velocities) and r_h E.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import (
    InvalidParameterError,
    ModalIllConditionedError,
    NotStationaryError,
    SolveInaccurateError,
    is_concrete,
    require_x64,
)
from ..model._filters import ABSORBED_POWER, ISO_WD, WD, WE, WF, WK  # noqa: F401  (ISO_WD, WD: named here too)
from ..model._protocol import state_space_of
from ..model._system import filtered_system
from ..model._terrain import check_terrain_model, components_or_nan
from ..model._two_track import HULL_DOF, TwoTrackVehicle
from ..model._two_track_terrain import IdenticalTracks, IndependentTracks, TwoTrackTerrain
from ..solvers._auto import MODAL_ILL_CONDITIONED, OK, SOLVE_INACCURATE
from ..solvers._covariance import (
    component_variances,
    modal_only,
    resolve_auto,
    run_checked,
    sized_solver,
    weight_components,
)
from ..solvers._forcing import DEFAULT_MAX_SQUARINGS, FILTERED_MAX_SQUARINGS
from ..solvers._lyapunov import Auto, get_solver
from ..solvers._solution import Solution

TWO_TRACK_FILTERS = {"wk": WK, "wd": WD, "we": WE, "wf": WF, "absorbed_power": ABSORBED_POWER}
"""Weighting filters by name: ISO 2631-1 Wk (vertical), Wd (horizontal), We (rotational), Wf (vertical,
motion sickness), absorbed power."""


def difference_gains(vehicle: TwoTrackVehicle) -> jax.Array:
    """g_c per contact (shape (2N,)): +1 left, -1 right (z_L = z_m + z_d, z_R = z_m - z_d)."""
    return -vehicle.wheel_sides


def _second_order_state_space(mass, damping, stiffness, inputs):
    """F_X, D_X of M q'' + C q' + K q = B h, X interleaved [q_0, q_0', q_1, ...] (as ``_protocol``)."""
    nq = mass.shape[0]
    a_std = jnp.block([[jnp.zeros((nq, nq)), jnp.eye(nq)],
                       [-stiffness / mass[:, None], -damping / mass[:, None]]])
    b_std = jnp.concatenate([jnp.zeros_like(inputs), inputs / mass[:, None]], axis=0)
    idx = jnp.arange(nq)
    p = jnp.stack([idx, idx + nq], axis=1).reshape(-1)
    return a_std[p][:, p], b_std[p]


def split_projections(vehicle: TwoTrackVehicle):
    """(P_s (n_q, N+2), E_s (2N, N), P_a (n_q, N+1), E_a (2N, N)): the symmetric and antisymmetric
    coordinates and profile-to-contact maps of the module docstring (constants of the layout)."""
    n = vehicle.n_stations
    nq = vehicle.n_coordinates
    p_s = np.zeros((nq, n + 2))
    p_s[0, 0] = p_s[1, 1] = 1.0
    p_a = np.zeros((nq, n + 1))
    p_a[2, 0] = 1.0
    e_s = np.zeros((2 * n, n))
    e_a = np.zeros((2 * n, n))
    for i in range(n):
        left, right = HULL_DOF + 2 * i, HULL_DOF + 2 * i + 1
        p_s[left, 2 + i] = p_s[right, 2 + i] = 1.0
        p_a[left, 1 + i], p_a[right, 1 + i] = 1.0, -1.0
        e_s[2 * i, i] = e_s[2 * i + 1, i] = 1.0
        e_a[2 * i, i], e_a[2 * i + 1, i] = 1.0, -1.0
    return tuple(jnp.asarray(m) for m in (p_s, e_s, p_a, e_a))


def split_systems(vehicle: TwoTrackVehicle):
    """((F_s, D_s), (F_a, D_a), station lags): the symmetric and antisymmetric halves' state spaces
    (exact for a left/right-symmetric vehicle; module docstring)."""
    mass, damping, stiffness, inputs = vehicle.second_order_system()
    p_s, e_s, p_a, e_a = split_projections(vehicle)
    halves = []
    for p, e in ((p_s, e_s), (p_a, e_a)):
        m = jnp.diag(p.T @ (mass[:, None] * p))
        halves.append(_second_order_state_space(m, p.T @ damping @ p, p.T @ stiffness @ p, p.T @ inputs @ e))
    return halves[0], halves[1], vehicle.lag_distances[0::2]


def _rows_on_half(rows, p, e, nx_full):
    """Rows on the full X_a mapped to a half's X_a: r_x (P kron I_2), r_h E."""
    px = jnp.kron(p, jnp.eye(2))
    return jnp.concatenate([rows[:, :nx_full] @ px, rows[:, nx_full:] @ e], axis=1)


def _weighted(weights, unit):
    """sum_k w_k unit_k for weights (K,) (one terrain: (S, k)) or (T, K) (T terrains: (T, S, k)); real."""
    if weights.ndim == 1:
        return weight_components(weights, unit)
    out = jnp.tensordot(weights, unit, axes=1)
    return jnp.real(out) if jnp.iscomplexobj(out) else out


def _profile_variance(fx, dx, lags, weights, wavenumbers, speeds, rows, filt, solver):
    """(var, status) of rows on [x; h] (optionally weighted by the filter object ``filt``) driven by one
    profile with autocorrelation sum_k w_k e^{-a_k |ds|}: var (S, k) for weights (K,), (T, S, k) for (T, K)."""
    if filt is not None:
        fx, dx, rows = filtered_system(fx, dx, [(rows, filt)])
    unit, status = component_variances(fx, dx, lags, wavenumbers, speeds, rows, "exact", solver,
                                       default_squarings=FILTERED_MAX_SQUARINGS if filt is not None
                                       else DEFAULT_MAX_SQUARINGS)
    return _weighted(weights, unit), status


def _one_profile(fx, dx, lags, terrain, speeds, rows, filt, solver):
    """(var (S, k), status) of rows on [x; h] (optionally weighted by ``filt``, a name) driven by one profile."""
    c, a = components_or_nan(terrain)
    return _profile_variance(fx, dx, lags, c, a, speeds, rows, None if filt is None else TWO_TRACK_FILTERS[filt],
                             solver)


def profile_systems(vehicle, rows, split):
    """((F, D, lags, rows) driven by the mean profile, the same driven by the difference profile) of
    one two-track design: the halves of the symmetric split (``split=True``; left/right-symmetric
    designs only) or the whole vehicle with the right-side inputs and h-columns negated for the
    difference profile (module docstring). The one forcing of every two-track variance (traceable)."""
    if split:
        (fs, ds), (fa, da), lags = split_systems(vehicle)
        p_s, e_s, p_a, e_a = split_projections(vehicle)
        nx = vehicle.n_states
        return (fs, ds, lags, _rows_on_half(rows, p_s, e_s, nx)), (fa, da, lags, _rows_on_half(rows, p_a, e_a, nx))
    fx, dx = state_space_of(vehicle)
    lags = vehicle.lag_distances
    g = difference_gains(vehicle)
    nx = fx.shape[0]
    rows_d = jnp.concatenate([rows[:, :nx], rows[:, nx:] * g[None, :]], axis=1)
    return (fx, dx, lags, rows), (fx, dx * g[None, :], lags, rows_d)


def two_track_variance_and_status(vehicle, terrain, speeds, rows, split, solver, filt=None):
    """(var (S, k), status) of rows @ X_a of one two-track design (traceable, no checks): the mean
    profile's and the difference profile's single-profile variances added (module docstring), by
    the symmetric split (``split=True``) or the general solve; the status is the worse of the two."""
    mean, diff = terrain.mean_terrain(), terrain.difference_terrain()
    first_system, second_system = profile_systems(vehicle, rows, split)
    first = first_system + (mean,)
    second = None if diff is None else second_system + (diff,)

    def solve(parts, speeds):
        fx, dx, lags, rows, profile = parts
        return _one_profile(fx, dx, lags, profile, speeds, rows, filt, solver)

    if second is None:
        return solve(first, speeds)
    return _one_after_the_other(solve, first, second, speeds)


def two_track_block_variances(vehicle, speeds, blocks, mean, difference, split, solver):
    """(var (T, S, k_total), status) of several output blocks of one two-track design on T terrains.

    The tuning cost's form of :func:`two_track_variance_and_status` (the same forcing,
    :func:`profile_systems`): ``blocks`` is a list of (rows (k, n_x + 2N), filter object or None); the
    terrains are given per profile as (weights (T, K), wave-numbers (K,)) on wave-numbers shared by
    all of them, ``mean`` for the mean profile and ``difference`` for the difference profile (None:
    every terrain has identical tracks). The columns are the blocks' rows in order. Every solve (each
    profile for the unfiltered rows together, and for each filtered row on its own, so that no two
    copies of a filter repeat a mode) runs one after the other (``_one_after_the_other``); the status
    is the worst. Traceable, no checks; exactly differentiable.
    """
    k_total = sum(int(r.shape[0]) for r, _ in blocks)
    plain = [i for i, (_, f) in enumerate(blocks) if f is None]
    starts = np.cumsum([0] + [int(r.shape[0]) for r, _ in blocks])
    units = []  # (rows, filter, first column)
    if plain:
        units.append((jnp.concatenate([blocks[i][0] for i in plain], axis=0), None, None))
    for i, (rows, f) in enumerate(blocks):
        if f is not None:
            units += [(rows[j:j + 1], f, int(starts[i]) + j) for j in range(rows.shape[0])]
    plain_columns = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in plain]) if plain else None
    profiles = [(0, mean)] + ([] if difference is None else [(1, difference)])
    parts = []
    for rows, f, column in units:
        systems = profile_systems(vehicle, rows, split)
        for which, components in profiles:
            parts.append((systems[which], components, f, column))

    def branch(k):
        f, column = parts[k][2:]

        def run(ops):
            fx, dx, lags, rows = ops[0][k]
            weights, wavenumbers = ops[1][k]
            var, status = _profile_variance(fx, dx, lags, weights, wavenumbers, ops[2], rows, f, solver)
            out = jnp.zeros(var.shape[:-1] + (k_total,), var.dtype)
            cols = plain_columns if column is None else np.array([column])
            return out.at[..., cols].set(var), status
        return run

    operands = (tuple(p[0] for p in parts), tuple(p[1] for p in parts), speeds)
    branches = [branch(k) for k in range(len(parts))]
    if len(branches) == 1:
        return branches[0](operands)
    out, status = jax.lax.map(lambda k: jax.lax.switch(k, branches, operands), jnp.arange(len(branches)))
    return jnp.sum(out, axis=0), jnp.max(status, axis=0)


def _one_after_the_other(solve, first, second, speeds):
    """solve(first) + solve(second), the statuses the worse, the second solved after the first.

    The two profiles' solves share nothing, so in one compiled program XLA would run them at the
    same time; with jaxlib 0.10 on the CPU two batched LAPACK factorisations at once (one per
    profile) can deadlock the process (``_auto.design_map``). A two-step ``lax.map`` over a
    ``switch`` runs one profile's solve after the other, forwards and in reverse mode.
    """
    branches = [lambda ops: solve(ops[0], ops[2]), lambda ops: solve(ops[1], ops[2])]
    out, status = jax.lax.map(lambda i: jax.lax.switch(i, branches, (first, second, speeds)), jnp.arange(2))
    return out[0] + out[1], jnp.maximum(status[0], status[1])


_kernel = jax.jit(two_track_variance_and_status, static_argnames=("split", "solver", "filt"))


def terrain_for_two_track(vehicle, terrain, formulation="exact") -> TwoTrackTerrain:
    """The :class:`TwoTrackTerrain` a two-track vehicle rides on, for the package's metric functions.

    ``terrain`` itself when it is one (its gauge must be the vehicle's where the coherence between
    the tracks is a function of it, i.e. other than identical or independent tracks), or a single-track terrain model read as the same profile
    under both tracks (coherence 1, ``IdenticalTracks``: exact, no fit). Raises
    InvalidParameterError for a two-track terrain given to a one-track model (``n_tracks = 1``)
    and for a formulation other than ``"exact"``.
    """
    if getattr(vehicle, "n_tracks", 1) != 2:
        raise InvalidParameterError(f"terrain: a TwoTrackTerrain (left and right profiles) needs a two-track vehicle "
                                    f"model; {type(vehicle).__name__} reads one profile, so give it a single-track "
                                    f"terrain model (e.g. the TwoTrackTerrain's .terrain)")
    if formulation != "exact":
        raise InvalidParameterError(f"formulation: the two-track model has the exact formulation only, got "
                                    f"{formulation!r}")
    if isinstance(terrain, TwoTrackTerrain):
        gauge = getattr(vehicle, "gauge", None)
        reads_gauge = not isinstance(terrain.coherence, (IdenticalTracks, IndependentTracks))
        if reads_gauge and gauge is not None and is_concrete(gauge):
            g = np.asarray(gauge, dtype=float).reshape(-1)  # one design, or every design of a stack
            off = ~np.isclose(g, terrain.gauge, rtol=1e-9)
            if np.any(off):
                i = int(np.argmax(off))
                who = f"gauge of design {i}" if np.ndim(gauge) else "vehicle's gauge"
                raise InvalidParameterError(f"terrain: the two-track terrain's gauge {terrain.gauge:g} m differs from "
                                            f"the {who} {g[i]:g} m (the coherence between the tracks is a function of "
                                            f"the gauge); build it with gauge={g[i]:g}")
        return terrain
    check_terrain_model(terrain)
    return TwoTrackTerrain(terrain, "identical", gauge=1.0)  # rho = 1 for any gauge: the gauge is not read


def two_track_output_variance(vehicle: TwoTrackVehicle, terrain: TwoTrackTerrain, speeds, rows, *, filter=None,
                              solver="auto", split=None, throw: bool = True):
    """Stationary variances of outputs rows @ X_a of a two-track vehicle on a two-track terrain.

    Args:
        vehicle: a :class:`~trackride_jax.model._two_track.TwoTrackVehicle` (one design).
        terrain: a :class:`~trackride_jax.model._two_track_terrain.TwoTrackTerrain`.
        speeds: V [m/s], shape (S,), each > 0.
        rows: (k, n_x + 2N) rows on X_a = [X; h] (``model._two_track``'s row functions), h the
            terrain height under each contact (L1, R1, ...).
        filter: None, or the name of a weighting filter in ``TWO_TRACK_FILTERS`` (``"wk"``,
            ``"wd"``, ``"we"``, ``"wf"``, ``"absorbed_power"``) applied to every row.
        solver: ``"auto"`` (default: per system the modal closed form where it is exact, block
            elimination otherwise; an eager call runs the modal form first and reruns a refused
            design by block elimination, as the package's public functions do), another solver
            name or object (``solvers._lyapunov``).
        split: True: the symmetric split (two half-size problems; for a left/right-symmetric
            vehicle only); False: the general solve of the whole vehicle; None (default): the
            split when the vehicle is concrete and symmetric, the general solve otherwise.
        throw: True (default): an eager call raises the diagnosis of a design without an exact
            result; False: a :class:`~trackride_jax.Solution` of the variances (NaN there) and the
            status per speed (the worst over the systems solved).

    Returns:
        var, shape (S, k) [output units squared, or their filtered counterparts]; with
        ``throw=False`` inside a :class:`~trackride_jax.Solution`. Inside ``jit`` a design without
        a stationary response gives NaN.

    Raises:
        InvalidParameterError: bad arguments; ``split=True`` for a concrete asymmetric vehicle.
        NotStationaryError, ModalIllConditionedError, SolveInaccurateError: from the solve (eager).
    """
    require_x64()
    if not isinstance(vehicle, TwoTrackVehicle):
        raise InvalidParameterError(f"vehicle must be a TwoTrackVehicle, got {type(vehicle).__name__}")
    if not isinstance(terrain, TwoTrackTerrain):
        raise InvalidParameterError(f"terrain must be a TwoTrackTerrain, got {type(terrain).__name__}")
    speeds = jnp.atleast_1d(jnp.asarray(speeds, dtype=jnp.float64))
    if speeds.ndim != 1:
        raise InvalidParameterError(f"speeds must be a 1-D array [m/s], got shape {speeds.shape}")
    if is_concrete(speeds) and not np.all(np.isfinite(np.asarray(speeds)) & (np.asarray(speeds) > 0)):
        raise InvalidParameterError(f"speeds must be positive and finite [m/s], got {np.asarray(speeds)}")
    rows = jnp.atleast_2d(jnp.asarray(rows, dtype=jnp.float64))
    if rows.ndim != 2 or rows.shape[1] != vehicle.augmented_size:
        raise InvalidParameterError(f"rows must have shape (k, {vehicle.augmented_size}) (on X_a = [X; h]), "
                                    f"got {rows.shape}")
    concrete = is_concrete(vehicle)
    if split is None:
        split = concrete and vehicle.is_symmetric()
    elif split and concrete and not vehicle.is_symmetric():
        raise InvalidParameterError("split=True needs a left/right-symmetric vehicle (equal values on both sides); "
                                    "this one is not: use split=False or None")
    if filter is not None and filter not in TWO_TRACK_FILTERS:
        raise InvalidParameterError(f"filter: unknown weighting {filter!r}; valid names are {list(TWO_TRACK_FILTERS)}")
    solver = get_solver(solver)
    eager = concrete and is_concrete(terrain, speeds, rows)
    if eager:
        solver = resolve_auto(solver)  # the modal form first on the CPU; refused designs again below
        solver = _sized(solver, vehicle, terrain, speeds, bool(split), filter)
    out, status = _kernel(vehicle, terrain, speeds, rows, bool(split), solver, filter)
    # the modal form refused the design (e.g. the paired left/right wheel-hop modes of the general solve) or
    # gave a non-finite result (a fitted coherence's steep components of large decay rate): block elimination
    if eager and isinstance(solver, Auto) and solver.method == "modal" and int(np.max(np.asarray(status))) in (
            MODAL_ILL_CONDITIONED, SOLVE_INACCURATE):
        solver = _sized(dataclasses.replace(solver, method="elimination"), vehicle, terrain, speeds, bool(split),
                        filter)
        out, status = _kernel(vehicle, terrain, speeds, rows, bool(split), solver, filter)
    if not throw:
        return Solution(out, jnp.broadcast_to(jnp.asarray(status), speeds.shape))
    if is_concrete(status):
        _raise_for(int(np.max(np.asarray(status))))
    return out


def _sizing_systems(vehicle, split, filt):
    """[(F, D, lags)] of the systems the kernel solves (both halves for the split), extended by the
    weighting filter ``filt`` if given; with a leading design axis for a stack."""
    def one(v):
        if split:
            (fs, ds), (fa, da), lags = split_systems(v)
            systems = [(fs, ds, lags), (fa, da, lags)]
        else:
            fx, dx = state_space_of(v)
            systems = [(fx, dx, v.lag_distances)]
        if filt is not None:
            systems = [filtered_system(fx, dx, [(jnp.zeros((1, fx.shape[0] + dx.shape[1])),
                                                 TWO_TRACK_FILTERS[filt])])[:2] + (lags,) for fx, dx, lags in systems]
        return systems
    return jax.vmap(one)(vehicle) if vehicle.batch_shape else one(vehicle)


_sizing_systems_jit = jax.jit(_sizing_systems, static_argnames=("split", "filt"))


def _sized(solver, vehicle, terrain, speeds, split, filt):
    """The solver with the forcing exponentials' squarings sized to these concrete inputs (the larger
    need of the two halves for the split; the largest of every design of a stack)."""
    parts = [t for t in (terrain.mean_terrain(), terrain.difference_terrain()) if t is not None]
    alpha = np.concatenate([np.abs(np.asarray(t.exponential_components()[1])) for t in parts])
    minimum = FILTERED_MAX_SQUARINGS if filt is not None else DEFAULT_MAX_SQUARINGS
    best = solver
    for fx, dx, lags in _sizing_systems_jit(vehicle, split, filt):
        sized = sized_solver(solver, np.asarray(fx), np.asarray(dx), np.asarray(lags), np.asarray(speeds), alpha,
                             "exact", minimum)
        if (getattr(sized, "max_squarings", None) or 0) > (getattr(best, "max_squarings", None) or 0):
            best = sized
    return best


def two_track_split(vehicle) -> bool:
    """Whether the symmetric split applies: a concrete left/right-symmetric design (for a stack, every
    design symmetric); False for a traced or an asymmetric one (the general solve)."""
    return bool(is_concrete(vehicle) and vehicle.is_symmetric())


def two_track_sizer(terrain, speeds, split=False, filt=None):
    """``size(solver, vehicle)``: the solver with the forcing's squarings sized for a concrete two-track
    design or stack on ``terrain`` at the concrete ``speeds`` [m/s] (as ``solvers._covariance.sizer``)."""
    return lambda solver, vehicle: _sized(solver, vehicle, terrain, speeds, split, filt)


def run_two_track(kernel, vehicle, terrain, speeds, solver="auto", split=False, filt=None, throw=True,
                  speed_axes=0):
    """``kernel(vehicle, solver) -> (result, status)`` for one two-track design or a stack, checked as
    the package's public functions check theirs (``solvers._covariance.run_checked``).

    Eager: solver ``"auto"`` runs the modal form first and reruns the designs it refuses (for a stack,
    those alone) by block elimination, the forcing's squarings sized to these inputs (the halves of the
    split and every design of a stack); ``throw=True`` raises the diagnosis of the first design without
    an exact result, ``throw=False`` returns a :class:`~trackride_jax.Solution` with the status per
    design and speed (``speed_axes`` = ``speeds.ndim``). Traced: NaN for such a design.

    Args:
        kernel: the compiled kernel; terrain: the :class:`TwoTrackTerrain` it reads.
        speeds: the flat speeds [m/s] (concrete for the sizing).
        split: whether the kernel uses the symmetric split; filt: its weighting filter's name or None.
    """
    solver = get_solver(solver)
    size = two_track_sizer(terrain, speeds, split, filt)
    if is_concrete(vehicle) and is_concrete(terrain, speeds):
        solver = resolve_auto(solver)
        if not modal_only("exact", solver):
            solver = size(solver, vehicle)
    return run_checked(kernel, solver, vehicle, size, "exact", throw, speed_axes)


def _raise_for(code):
    if code == OK:
        return
    if code == MODAL_ILL_CONDITIONED:
        raise ModalIllConditionedError("vehicle: solver='modal' cannot solve this two-track design exactly (nearly "
                                       "repeated modes, e.g. the left and right wheel-hop modes of a symmetric "
                                       "vehicle in the general solve); use solver='auto' or split=True")
    if code == SOLVE_INACCURATE:
        raise SolveInaccurateError("vehicle: the Lyapunov solve of this two-track design did not converge")
    raise NotStationaryError("vehicle: the two-track design has an undamped, free or unstable mode (no stationary "
                             "response); check c_s, k_s and k_w on both sides")
