"""The optimiser: optax Adam (cosine schedule) or L-BFGS (optax directions, a strong Wolfe line
search), one compiled program of the cost, stopping rules, Ctrl-C, history."""

from __future__ import annotations

import functools
import math
import time
import warnings
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import scipy.optimize

from ..._errors import InvalidParameterError, format_value
from ..._validate import check_choice as _choice
from ..._validate import check_positive_setting as _positive
from ...model._protocol import is_vehicle_model
from ...model._vehicle import Vehicle
from ._cost import _objective_jit
from ._parametrisation import _position_to_values, suspension_fields
from ._problem import ConstraintReport, TuningMetrics, TuningProblem
from ._spec import ADAM_B2, OPTIMIZERS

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
        stop_contact: the largest stop-contact probability of a nonlinear suspension over wheels,
            stops, speeds and terrains (0 for a linear problem), or None (a history read back
            without it).
    """

    step: np.ndarray
    cost: np.ndarray
    comfort: np.ndarray
    penalty: np.ndarray
    travel: np.ndarray
    load: np.ndarray
    grad_norm: np.ndarray
    values: np.ndarray
    stop_contact: np.ndarray | None = None


class StepInfo(NamedTuple):
    """What a callback receives after each evaluation.

    Attributes:
        step: steps taken.
        max_steps: the planned total.
        cost: the cost at the current iterate (also comfort, penalty, grad_norm).
        best_cost: the best cost so far (also best_step, and best_position: its unconstrained
            position, a numpy array).
        elapsed_s: wall time of this call [s].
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
        suspension: the tuned :class:`~trackride_jax.NonlinearSuspension` of a damper-curve problem
            (``vehicle`` is then its linear part, c_s the curve's mean low-speed slope); None for a
            linear problem.
        history: :class:`TuningHistory`.
        best_step: step of the best iterate; steps: steps taken in total (with ``step_offset``).
        stopped_by: ``"max_steps"``, ``"gtol"``, ``"ftol"``, ``"callback"``,
            ``"interrupted"`` (KeyboardInterrupt), ``"non_finite"`` or ``"line_search"`` (no
            L-BFGS trial lowered the cost, nor after a restart of its memory along the gradient).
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
    suspension: object = None


def _cosine(count, hyper):
    """Cosine decay of the learning rate from lr to lr * final_fraction over the planned steps."""
    t = jnp.clip((count + hyper["offset"]) / jnp.maximum(hyper["total"], 1.0), 0.0, 1.0)
    f = hyper["final_fraction"]
    return hyper["lr"] * (f + (1.0 - f) * 0.5 * (1.0 + jnp.cos(jnp.pi * t)))


def _make_optimizer(kind, hyper, memory_size):
    """The optax transformation of a step: Adam with the cosine schedule, the L-BFGS preconditioner
    (its direction; the step length comes from ``_wolfe_step``) or a user's transformation."""
    if kind == "adam":
        return optax.chain(optax.scale_by_adam(b1=0.9, b2=ADAM_B2),
                           optax.scale_by_schedule(lambda c: -_cosine(c, hyper)))
    if kind == "lbfgs":
        return optax.scale_by_lbfgs(memory_size=memory_size)
    return kind  # a user's optax.GradientTransformation


@functools.partial(jax.jit, static_argnums=0)
def _evaluate_position(static, data, u):
    """The cost's diagnostics (``_Parts``) and gradient at position u, the gradient's norm and u's
    parameter values: the one compiled program of the cost that a run uses (every optimiser, every
    line-search trial)."""
    fun = functools.partial(_objective_jit, static, data)
    (_, parts), grad = jax.value_and_grad(fun, has_aux=True)(u)
    return parts, grad, jnp.linalg.norm(grad), _position_to_values(data, u)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _transform(kind, memory_size, hyper, grad, opt_state, u):
    """The optimiser's update from the gradient at u (no evaluation of the cost)."""
    updates, opt_state = _make_optimizer(kind, hyper, memory_size).update(grad, opt_state, u)
    return updates, _strong(opt_state)


def _strong(tree):
    """The same PyTree with strongly typed array leaves (so that the jitted programs never recompile)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(jnp.asarray(x).dtype), tree)


class _Evaluation(NamedTuple):
    parts: object  # _Parts of the cost (numpy scalars)
    grad: np.ndarray  # d cost / d u
    grad_norm: float
    values: np.ndarray  # the parameter values at u


class _Evaluator:
    """The cost at a position (host values), with the modal-only structure first.

    With the default solver (``"auto"``, on the CPU) the cost is compiled with the modal closed form
    alone (``problem._fast_static``: about half the compile time of the per-design choice with its
    block-elimination fallback); the first evaluation in which the modal form refuses a design is
    repeated with the full choice, which then serves the rest of the run.
    """

    def __init__(self, problem):
        self.static, self.fast, self.data = problem.static, problem._fast_static, problem.data

    def __call__(self, u) -> _Evaluation:
        x = jnp.asarray(u, dtype=jnp.float64)
        if self.fast is not None:
            out = self._at(self.fast, x)
            if not bool(out.parts.refused):
                return out
            self.fast = None
        return self._at(self.static, x)

    def _at(self, static, x) -> _Evaluation:
        parts, grad, gnorm, values = jax.device_get(_evaluate_position(static, self.data, x))
        return _Evaluation(parts, np.asarray(grad, dtype=float), float(gnorm), np.asarray(values))


LINE_SEARCH_TRIALS = 20
"""The most trial points of one L-BFGS line search."""

APPROXIMATE_WOLFE_TOL = 1e-6
"""Relative cost rise the approximate Wolfe conditions allow (Hager & Zhang's epsilon)."""


def _wolfe_step(evaluate, u, direction, at_u):
    """The L-BFGS step along ``direction`` d from u: (u + alpha d, its evaluation), or None where no
    trial point qualifies.

    alpha is the first step length, tried from 1, that meets the strong Wolfe conditions
    (sufficient decrease c1 = 1e-4, curvature c2 = 0.9; Nocedal & Wright, Numerical Optimization,
    2nd ed., algorithms 3.5-3.6, as ``scipy.optimize.line_search`` implements them), each trial one
    evaluation of the compiled cost. Where no trial meets them within ``LINE_SEARCH_TRIALS`` (near
    an optimum the cost's rounding, ~1e-14 of it, hides the decrease the conditions ask for while
    its exact gradient still points the way), the trial that meets the approximate Wolfe conditions
    (Hager & Zhang, SIAM J. Optim. 16(1), 2005: cost at most ``APPROXIMATE_WOLFE_TOL`` |cost| above
    the cost at u, c2 phi'(0) <= phi'(alpha) <= (2 c1 - 1) phi'(0)) with the least |phi'(alpha)|,
    else the trial of least cost below the cost at u. A trial whose cost or gradient is not finite
    counts as a cost of +inf.
    """
    trials = {}

    def at(x):
        key = x.tobytes()
        if key not in trials:
            trials[key] = (x.copy(), evaluate(x))
        return trials[key][1]

    def value(x):
        c, g = float(at(x).parts.cost), at(x).grad
        return c if math.isfinite(c) and np.all(np.isfinite(g)) else math.inf

    def slope(x):
        g = at(x).grad
        return g if np.all(np.isfinite(g)) else np.zeros_like(g)

    c1, c2 = 1e-4, 0.9
    cost0, slope0 = float(at_u.parts.cost), float(at_u.grad @ direction)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # LineSearchWarning, and the interpolation's overflow at +inf trials
        alpha = scipy.optimize.line_search(value, slope, u, direction, gfk=at_u.grad, old_fval=cost0, c1=c1,
                                           c2=c2, maxiter=LINE_SEARCH_TRIALS)[0]
    if alpha is not None and math.isfinite(alpha) and alpha > 0:
        x = u + alpha * direction
        return x, at(x)
    rise = APPROXIMATE_WOLFE_TOL * abs(cost0)
    tried = [(x, ev, value(x), float(ev.grad @ direction)) for x, ev in trials.values()]
    approximate = [(abs(d), i) for i, (_, _, c, d) in enumerate(tried)
                   if c <= cost0 + rise and c2 * slope0 <= d <= (2 * c1 - 1) * slope0]
    lower = [(c, i) for i, (_, _, c, _) in enumerate(tried) if c < cost0]
    if not (approximate or lower):
        return None
    x, ev, _, _ = tried[min(approximate or lower)[1]]
    return x, ev


def _lbfgs_move(evaluate, optimizer, memory_size, hyper, u, at_u, preconditioned, state):
    """One L-BFGS move from u: the line search (``_wolfe_step``) along -P g (``preconditioned``:
    optax's P g, ``state`` the optimiser state after it); where that is no descent direction or
    finds no lower cost, the memory restarts and the search runs once more along the first step's
    scaled gradient. -> (position, its evaluation, the optimiser state: ``state`` or the restarted
    one), or None where neither search lowered the cost (the cost does not decrease to its
    rounding along the gradient)."""
    direction = -preconditioned
    if float(direction @ at_u.grad) < 0:
        moved = _wolfe_step(evaluate, u, direction, at_u)
        if moved is not None:
            return (*moved, state)
    state = _strong(optimizer.init(jnp.asarray(u)))
    updates, state = _transform("lbfgs", memory_size, hyper, jnp.asarray(at_u.grad), state, jnp.asarray(u))
    moved = _wolfe_step(evaluate, u, -np.asarray(updates), at_u)
    return None if moved is None else (*moved, state)


def tune(problem: TuningProblem, optimizer="lbfgs", *, max_steps: int = 500, learning_rate: float = 0.1,
         final_lr_fraction: float = 0.02, gtol: float = 1e-7, ftol: float = 1e-11, ftol_patience: int = 10,
         lbfgs_memory: int = 10, start=None, step_offset: int = 0, callback: Callable | None = None) -> TuningResult:
    """Minimise the problem's cost with optax; deterministic, one compiled program of the cost.

    Every evaluation of the cost - each step's and each L-BFGS line-search trial's - is one call
    of a single jitted program (the cost's value, diagnostics and gradient at a position,
    ``_evaluate_position``); the optimiser's update is a second, small program without the cost.
    L-BFGS takes its direction from ``optax.scale_by_lbfgs`` and its step length from a strong
    Wolfe line search run on the host (``_wolfe_step``): the accepted trial is the next
    step's evaluation, so a step costs one evaluation where the first trial is taken.

    With the default solver (``"auto"``, on the CPU) the cost is compiled with the modal closed
    form alone, about half the compile time of the per-design choice with its block-elimination
    fallback; the first evaluation (line-search trials included) in which the modal form refuses a
    design is repeated with the full choice, which then serves the rest of the run. Where output
    filters repeat a mode (Wk with We, one filter at several stations), which the modal form
    cannot take in one system, the modal cost solves one system per filter copy (the measure
    needs no covariance between two filters' outputs; the full choice keeps block elimination on
    the combined system). Timings are in benchmarks/RESULTS.md.

    The default stops on stationarity: the gradient in the unconstrained position u, which is
    d cost / d log p scaled by span * s (1 - s) (s the sigmoid of the box map), so it is a
    projected gradient - it vanishes at an interior optimum and at a bound the cost pushes
    against, as the KKT conditions require - at most ``gtol``; or the relative cost change
    at most ``ftol`` for ``ftol_patience`` steps in a row. Measured on a 5-wheel problem with
    two terrains and active travel and load constraints (benchmarks/RESULTS.md): L-BFGS
    stops on ``gtol`` after 211 steps at scipy L-BFGS-B's optimum to 1e-14, while Adam with
    300 steps stopped 0.13 % above it; hence L-BFGS is the default.

    Args:
        problem: a :class:`TuningProblem`.
        optimizer: ``"lbfgs"`` (default; ``optax.scale_by_lbfgs`` directions with a strong
            Wolfe line search, see above; ``learning_rate`` unused), ``"adam"`` (b1 = 0.9, b2 = ``ADAM_B2`` = 0.9, learning
            rate ``learning_rate`` in the unconstrained coordinates, cosine-decayed to
            ``final_lr_fraction`` of it at ``max_steps``) or an
            ``optax.GradientTransformation`` (called as ``update(grad, state, params)``).
        max_steps: total steps (counted from 0, including ``step_offset``), >= 0.
        learning_rate: Adam step size (> 0) in u: 0.05 changes a mid-range parameter by about
            5 % per step.
        final_lr_fraction: learning rate at the last step / learning_rate, in (0, 1].
        gtol: stop when the gradient norm in u is <= gtol (>= 0).
        ftol: stop when abs(cost_k - cost_{k-1}) <= ftol * abs(cost_{k-1}) for ``ftol_patience``
            consecutive steps (>= 0; 0 disables it). The default 1e-11 is the accuracy the cost is
            verified to against independent references: below it a step changes nothing the
            cost resolves. (With 1e-13 the default ``trackride tune`` on the paper vehicle ran
            to ``max_steps`` = 500 while its cost had settled to 12 digits by step 460, the
            gradient norm stalling at 3e-7..2e-6 above ``gtol``.)
        start: starting point: None (the baseline), a Vehicle, or an unconstrained position
            (e.g. ``result.position`` or a checkpoint) of length ``problem.n_params``.
        step_offset: steps already taken (resume: the step counter and the learning-rate
            schedule continue from it; optimiser moments restart).
        callback: called with a :class:`StepInfo` after each evaluation; returning True stops
            the run (``stopped_by="callback"``). A ``KeyboardInterrupt`` raised in it (or
            by Ctrl-C during the run) stops the run and returns the best result so far
            (``stopped_by="interrupted"``).

    Returns:
        :class:`TuningResult`; the tuned design is the best iterate by cost, its values
        inside the bounds exactly (so ``start=result.vehicle`` restarts).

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
    elif is_vehicle_model(start):
        u = problem.position_from_vehicle(start)
    else:
        u = np.asarray(start, dtype=float).reshape(-1)
        if u.shape != (problem.n_params,) or not np.all(np.isfinite(u)):
            raise InvalidParameterError(f"start must be a Vehicle or a finite position of {problem.n_params} "
                                        f"entries, got {format_value(u)}")
    name = kind if isinstance(kind, str) else "custom"
    hyper = {k: jnp.asarray(float(v)) for k, v in dict(lr=learning_rate, final_fraction=final_lr_fraction,
                                                        total=max_steps, offset=step_offset).items()}
    evaluate = _Evaluator(problem)
    optimizer = _make_optimizer(kind, hyper, lbfgs_memory)
    u = np.asarray(u, dtype=float)
    opt_state = _strong(optimizer.init(jnp.asarray(u)))
    records = []
    best = (math.inf, int(step_offset), u)
    stopped_by, small = "max_steps", 0
    t0 = time.perf_counter()
    step = int(step_offset)
    try:
        at_u = evaluate(u)
        while True:
            parts, gnorm = at_u.parts, at_u.grad_norm
            cost = float(parts.cost)
            records.append((step, cost, float(parts.comfort), float(parts.penalty), float(parts.travel),
                            float(parts.load), gnorm, at_u.values,
                            float(parts.stop_contact)))  # one append: safe against Ctrl-C
            if not (math.isfinite(cost) and math.isfinite(gnorm)):
                stopped_by = "non_finite"
                break
            if cost < best[0]:
                best = (cost, step, u)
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
            updates, opt_state = _transform(kind, lbfgs_memory, hyper, jnp.asarray(at_u.grad), opt_state,
                                            jnp.asarray(u))
            if kind == "lbfgs":
                moved = _lbfgs_move(evaluate, optimizer, lbfgs_memory, hyper, u, at_u, np.asarray(updates),
                                    opt_state)
                if moved is None:
                    stopped_by = "line_search"
                    break
                u, at_u, opt_state = moved
            else:
                u = np.asarray(optax.apply_updates(jnp.asarray(u), updates))
                at_u = evaluate(u)
            step += 1
    except KeyboardInterrupt:
        stopped_by = "interrupted"
    columns = list(zip(*records)) if records else [()] * len(TuningHistory._fields)
    history = TuningHistory(np.asarray(columns[0], dtype=int),
                            *(np.asarray(c, dtype=float) for c in columns[1:7]),
                            np.asarray(columns[7], dtype=float).reshape(-1, problem.n_params),
                            np.asarray(columns[8], dtype=float))
    position = np.asarray(best[2])
    # exactly inside the bounds: exp(log lo + span sigmoid(u)) can round one unit past a bound
    values = problem.values_in_bounds(position)
    vehicle = jax.device_get(problem.vehicle_from_values(values))
    vehicle = problem.vehicle.replace(**suspension_fields(problem, vehicle))
    suspension = jax.device_get(problem.suspension_from_values(values))
    metrics = problem.evaluate(vehicle, suspension)
    steps_done = step
    return TuningResult(vehicle, problem.vehicle, problem.parameter_names, values, position, metrics.cost,
                        problem.baseline_metrics.cost, metrics, problem.baseline_metrics,
                        problem.constraint_report(metrics, values), history, int(best[1]), int(steps_done),
                        stopped_by, stopped_by in ("gtol", "ftol"), name, suspension)
