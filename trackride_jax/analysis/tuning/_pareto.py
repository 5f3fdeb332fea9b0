"""Trade-off curves: optimal comfort against a travel or a road-holding limit, one compiled tuning.

For limits L_1 < ... < L_P of one constraint (the 3-sigma travel limit [m], or the allowed
rms dynamic / static wheel load), each point is the optimum of the problem with that limit.
All P problems share the cost's structure and differ only in one array of the compiled data,
so one compiled cost serves every point; the points run from the loosest limit to the
tightest, each starting at its neighbour's optimum (continuation), each stopping on the
stationarity test of :func:`tune`. (A ``jax.vmap`` of an L-BFGS step over the points runs every
point to the slowest one's line-search iteration count.) The result gives, per limit, the tuned values, the comfort
(C / C_baseline and in the measure's unit), the worst constrained quantity and whether the
design meets its limit, so an engineer sees what the last centimetre of travel buys.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import InvalidParameterError
from ..._validate import check_positive_vector
from ._problem import TuningProblem, _f64

PARETO_KINDS = {"travel": ("travel_limit", "m", "worst 3-sigma travel"),
                "load": ("load_fraction", "1", "worst rms dynamic / static wheel load")}
"""kind -> (problem data key, unit, what the worst value is)."""


class ParetoCurve(NamedTuple):
    """Optimal designs over a range of limits of one constraint (see the module docstring).

    Attributes:
        kind: ``"travel"`` or ``"load"``; unit: the limit's unit (m, or 1).
        limits: the limits, shape (P,).
        comfort_cost: C / C_baseline of each optimum (dimensionless), shape (P,).
        mission_comfort: the measure's mission value of each optimum (its unit, e.g. m/s^2).
        worst: the constrained quantity at each optimum (3-sigma travel [m] or load ratio), (P,).
        feasible: worst <= limit, shape (P,).
        values: tuned parameter values, shape (P, n_params) [N/m, N s/m]; parameter_names.
        converged: whether each point stopped on its stationarity test; steps: steps run.
    """

    kind: str
    unit: str
    limits: np.ndarray
    comfort_cost: np.ndarray
    mission_comfort: np.ndarray
    worst: np.ndarray
    feasible: np.ndarray
    values: np.ndarray
    parameter_names: tuple
    converged: np.ndarray
    steps: int

    def rows(self) -> list[dict]:
        """One dict per limit (for CSV), parameter labels with wheel 1 = leading wheel."""
        out = []
        for p in range(self.limits.size):
            row = {f"limit_{self.unit}": float(self.limits[p]), "comfort_cost": float(self.comfort_cost[p]),
                   "mission_comfort": float(self.mission_comfort[p]), f"worst_{self.unit}": float(self.worst[p]),
                   "feasible": bool(self.feasible[p]), "converged": bool(self.converged[p])}
            row.update({name: float(self.values[p, j]) for j, name in enumerate(self.parameter_names)})
            out.append(row)
        return out

    def plot(self, title: str = ""):
        """Comfort (C / C_baseline) against the limit; a matplotlib Figure."""
        from ...plotting._tuning import plot_pareto_curve

        return plot_pareto_curve(self, title)


def _with_limit(problem, kind, limit, weight):
    """A shallow copy of ``problem`` with one limit (and penalty weight) replaced: the same compiled
    cost where the problem already has that constraint (the limit is data, not structure), so no
    point recompiles; one constraint added otherwise (one compiled cost for every point)."""
    from ._constraints import TravelLimit, WheelLoadLimit
    from ._cost import optimistic_static

    q = copy.copy(problem)
    data = dict(problem.data)
    n = problem.vehicle.n_wheels
    if kind == "travel":
        new = TravelLimit(limit, problem.travel_sigmas, n_wheels=n)
        q.travel_limit = new.limit
    else:
        new = WheelLoadLimit(limit)
        q.load_fraction = new.limit
    present = any(type(c) is type(new) for c in problem.constraints)
    q.constraints = tuple(new if type(c) is type(new) else c for c in problem.constraints) if present else (
        problem.constraints + (new,))
    data.update({key: jnp.asarray(_f64(value)) for key, value in new.arrays().items()})
    q.penalty_weight = float(weight)
    data["penalty_weight"] = jnp.asarray(_f64(weight))  # typed as the problem's own data: no recompile
    q._data = data
    if not present:
        q._static = problem.static._replace(constraints=q.constraints)
        q._fast_static = optimistic_static(q._static, q.vehicle, data["stations"])
    return q


def pareto_curve(problem: TuningProblem, kind: str, limits, *, max_steps: int = 500, gtol: float = 1e-7,
                 penalty_rounds: int = 3) -> ParetoCurve:
    """Comfort-optimal designs for each limit of ``kind`` ("travel" [m] or "load").

    One compiled cost serves every point (the limit is data); the points are solved from the
    loosest limit to the tightest, each L-BFGS run (:func:`tune`) starting at the previous
    optimum, which is close (continuation). A point whose optimum still exceeds its limit is
    solved again from there with a ten times heavier penalty weight (at most
    ``penalty_rounds`` times); one that cannot meet it within the bounds is reported as not
    feasible.

    Args:
        problem: the :class:`TuningProblem` (its own limit of ``kind``, if any, is replaced by
            each of ``limits``; its other constraints stay).
        kind: ``"travel"`` (3-sigma suspension travel limit [m]) or ``"load"`` (rms dynamic /
            static wheel load).
        limits: the limits, positive (e.g. ``np.linspace(0.2, 0.45, 12)`` m).
        max_steps: most L-BFGS steps per point and round; gtol: the stationarity test of
            :func:`tune`.

    Returns:
        :class:`ParetoCurve` (points in the order of ``limits``).
    """
    from ._optimiser import tune

    if not isinstance(problem, TuningProblem):
        raise InvalidParameterError(f"problem must be a TuningProblem, got {type(problem).__name__}")
    if kind not in PARETO_KINDS:
        raise InvalidParameterError(f"kind must be one of {list(PARETO_KINDS)}, got {kind!r}")
    if problem.suspension is not None:
        raise InvalidParameterError("pareto_curve takes a problem with a linear damper; this one tunes a damper "
                                    "curve (suspension=...): tune it once per limit instead")
    _, unit, _ = PARETO_KINDS[kind]

    lim = check_positive_vector("limits", limits, unit)
    p = lim.size
    u = np.zeros((p, problem.n_params))
    converged = np.zeros(p, dtype=bool)
    steps = 0
    start = None
    for j in np.argsort(-lim):  # loosest first: each optimum starts the next, tighter, one
        weight = float(problem.penalty_weight)
        for round_ in range(int(penalty_rounds) + 1):
            q = _with_limit(problem, kind, lim[j], weight)
            res = tune(q, start=start, max_steps=max_steps, gtol=gtol)
            steps += res.steps
            start = res.position
            worst = problem.travel_sigmas * float(np.max(res.metrics.deflection)) if kind == "travel" else float(
                np.max(res.metrics.load_ratio))
            if worst <= lim[j]:
                break
            weight *= 10.0
        u[j], converged[j] = res.position, res.converged
    values, comfort_cost, mission, worst = _metrics(problem, kind, u)
    return ParetoCurve(kind, unit, lim, comfort_cost, mission, worst, worst <= lim, values,
                       problem.parameter_names, converged, int(steps))


def _metrics(problem, kind, u):
    """Exact metrics of each optimum, eagerly (the limit does not enter them)."""
    values = problem.values_in_bounds(u)
    p = values.shape[0]
    comfort_cost, mission, worst = (np.empty(p) for _ in range(3))
    for j in range(p):
        m = problem.evaluate(problem.vehicle.replace(**_fields(problem, values[j])))
        comfort_cost[j], mission[j] = m.comfort_cost, m.mission_comfort
        worst[j] = problem.travel_sigmas * float(np.max(m.deflection)) if kind == "travel" else float(np.max(m.load_ratio))
    return values, comfort_cost, mission, worst


def _fields(problem, values):
    from ._parametrisation import suspension_fields

    return suspension_fields(problem, jax.device_get(problem.vehicle_from_values(values)))
