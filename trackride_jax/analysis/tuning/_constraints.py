"""Constraints of a tuning problem: each one small object, composed by :class:`TuningProblem`.

A constraint is everything about one limit in one place: its keyword and CLI flag, the
validation of its limit, the dimensionless ratios g (met where g <= 1) that the compiled cost
penalises, its rows of the :class:`ConstraintReport` and the line each row prints. The limit is
data of the compiled cost (``arrays``), not structure: two problems whose constraints differ only
in their limits share one compiled program (a trade-off curve changes one array), and two
constraints compare equal when their class is the same.

The penalty of a constraint is ``sum over its items of max(0, g - 1 + m)^2`` (m the problem's
``constraint_margin``), summed over the problem's constraints in their order and multiplied by
``penalty_weight``. Ratios are evaluated at every terrain and speed of the mission for the
response constraints (per wheel), once for the static and modal ones.

* :class:`TravelLimit`: ``z sigma_d,i / L_i`` (``travel_limit`` L [m]; z = 3 unless a travel
  exceedance probability is set).
* :class:`WheelLoadLimit`: ``sigma_F,i / (f F_static,i)`` (``load_fraction`` f).
* :class:`HullFrequencyLimit`: ``f_min / f_hull`` (``min_hull_frequency`` [Hz], a lower limit on
  the lowest hull-mode natural frequency).
* :class:`WheelDampingLimit`: ``zeta_min / zeta_wheel`` (``min_wheel_damping``, a lower limit on the
  lowest wheel-mode damping ratio).
* :class:`StopTravel`: ``(z sigma_d,i + s_i) / T_i`` (bump stop) and ``1 + (z sigma_d,i - s_i) / T_i``
  (rebound stop) with s_i the static position above the rebound stop (``total_travel`` T [m]).
* :class:`HullSagLimit`: ``sag / max`` (``max_hull_sag`` [m]); :class:`PitchTrimLimit`:
  ``abs(trim) / max`` (``max_pitch_trim`` [rad]).
* :class:`StopContactLimit`: ``P_i / p_max`` per wheel and stop, P the Gaussian stop-contact
  probability of a nonlinear suspension's statistical linearisation (``max_stop_contact``).

The model is read through the vehicle-model protocol only (``trackride_jax.model._protocol``):
the static equilibrium solves K q_s = ``static_load(g)``, the static position is
``-T q_s`` with T the ``suspension_deflection_matrix``, the modes' hull share is
``hull_energy_share`` of the first-order form.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import InvalidParameterError
from ..._validate import check_positive_setting as _positive
from ...model._protocol import hull_energy_share, state_space_of
from ...model._system import GRAVITY


class ConstraintStatus(NamedTuple):
    """One constraint at its worst speed and terrain.

    Attributes:
        kind: ``"travel"`` (3 sigma deflection [m] vs travel limit [m]), ``"bump"`` (3 sigma +
            static position above the rebound stop vs total travel [m]), ``"rebound"`` (3 sigma
            vs the static position [m]; margin relative to the total travel), ``"hull_sag"`` [m],
            ``"pitch_trim"`` (abs(trim) [rad]), ``"wheel_load"``
            (rms dynamic / static load vs the fraction, dimensionless), ``"hull_frequency"``
            (lowest hull-mode natural frequency [Hz], a lower limit), ``"wheel_damping"``
            (lowest wheel-mode damping ratio, a lower limit), ``"bump_stop_contact"`` or
            ``"rebound_stop_contact"`` (a nonlinear suspension's stop-contact probability vs its
            limit, dimensionless).
        wheel: wheel index (Python, 0-based: 0 = leading wheel; printed as wheel index + 1);
            -1 for the modal constraints (speed NaN, terrain -1: they hold at every speed).
        value, limit: worst value and its limit (units as ``kind``).
        margin: 1 - value / limit (positive: met, with that relative room; negative: violated).
        met: value <= limit.
        speed: speed of the worst value [m/s]; terrain: index of its terrain (0-based; printed as
            terrain index + 1).
        label: the wheel's label where the model names its wheels (a two-track vehicle's ``"L1"``,
            ``"R1"``, ...: side and station, 1 = leading), printed instead of wheel index + 1; ``""``
            otherwise.
        offset: the travel kinds' mean deflection offset mu_d [m] at the worst speed and terrain
            (a nonlinear suspension's linearisation; 0 for linear springs and dampers), which the
            value includes.
    """

    kind: str
    wheel: int
    value: float
    limit: float
    margin: float
    met: bool
    speed: float
    terrain: int
    label: str = ""
    offset: float = 0.0


BINDING_MARGIN = 0.02  # a met constraint with less relative room than this is reported as binding


# -- what a constraint reads from a design (traced, computed once, on first use) ------------------

class Design:
    """The quantities of one design that constraints read (inside the compiled cost).

    Attributes:
        model: the design (a vehicle model).
        deflection: rms suspension deflection [m], shape (T, S, N).
        load_ratio: rms dynamic / static contact load, shape (T, S, N).
        static_load: static contact loads [N], shape (N,).
        contact: (bump, rebound) stop-contact probabilities of a nonlinear suspension's
            linearisation, each shape (T, S, N); None for a linear design.
        mean_deflection: mean deflection offset from the static position [m] (+: compressed),
            shape (T, S, N): a nonlinear suspension's ride height lost to asymmetric damping and
            stops (its linearisation's mean); 0 for a linear design.
        static: (q_s, static position s [m] (N,), hull sag [m], pitch trim [rad]), on first use.
        modes: (lowest hull-mode frequency [Hz], lowest wheel-mode damping ratio), on first use.
    """

    def __init__(self, model, deflection, load_ratio, static_load, contact=None, mean_deflection=None):
        self.model, self.deflection, self.load_ratio, self.static_load = model, deflection, load_ratio, static_load
        self.contact = contact
        self.mean_deflection = jnp.zeros_like(deflection) if mean_deflection is None else mean_deflection

    @functools.cached_property
    def static(self):
        return static_state(self.model)

    @functools.cached_property
    def modes(self):
        return lowest_modes(self.model)


def static_displacements(model, g: float = GRAVITY):
    """q_s with K q_s = static_load(g) [m, rad] (NaN where K is singular: no static equilibrium)."""
    stiffness = model.second_order_system().stiffness
    q = jnp.linalg.solve(stiffness, model.static_load(g))
    return q * jnp.where(jnp.all(jnp.isfinite(q)), 1.0, jnp.nan)


def static_contact_loads(model, g: float = GRAVITY):
    """Static load of each contact [N], shape (n_contacts,): -k_w q_s at its coordinate."""
    q = static_displacements(model, g)
    return -model.contact_stiffness() * q[jnp.asarray(model.contact_coordinates)]


def _coordinate_or_none(model, name):
    names = [c.name for c in model.coordinates]
    return names.index(name) if name in names else None


def static_state(model, g: float = GRAVITY):
    """(q_s, static position s_i [m] (spring compression from the rebound stop, N,), hull sag [m]
    (drop of the coordinate ``hull_bounce``, positive down), pitch trim [rad] (``hull_pitch``; NaN
    for a model without one))."""
    q = static_displacements(model, g)
    s_pos = -(model.suspension_deflection_matrix() @ q)
    ib, ip = _coordinate_or_none(model, "hull_bounce"), _coordinate_or_none(model, "hull_pitch")
    sag = -q[ib] if ib is not None else jnp.asarray(jnp.nan)
    trim = q[ip] if ip is not None else jnp.asarray(jnp.nan)
    return q, s_pos, sag, trim


def lowest_modes(model):
    """(lowest natural frequency of the hull modes [Hz], lowest damping ratio of the other modes).

    Every eigenvalue of the first-order form; a mode is a hull mode when more than half its
    kinetic energy is in the hull coordinates (``hull_energy_share``). Differentiable in the
    frequencies and damping ratios (distinct eigenvalues)."""
    fx = state_space_of(model).F_X
    lam = jnp.linalg.eigvals(fx)
    _, vec = jnp.linalg.eig(jax.lax.stop_gradient(fx))  # same LAPACK call: the same order
    mass = jax.lax.stop_gradient(model.second_order_system().mass)
    is_hull = hull_energy_share(model, mass, vec[0::2, :]) > 0.5  # position rows of the interleaved state
    mag = jnp.abs(lam)
    moving = mag > 0  # a rigid-body mode (lambda = 0) has no damping ratio: 0
    zeta = jnp.where(moving, -jnp.real(lam) / jnp.where(moving, mag, 1.0), 0.0)
    freq = mag / (2 * jnp.pi)
    return (jnp.min(jnp.where(is_hull, freq, jnp.inf)), jnp.min(jnp.where(is_hull, jnp.inf, zeta)))


# -- the base ------------------------------------------------------------------------------------

def _status(kind, wheel, value, limit, margin, met, speed, terrain, offset=0.0):

    return ConstraintStatus(kind, wheel, value, limit, margin, met, speed, terrain, offset=offset)


def _state(it):
    return "met     " if it.met else "VIOLATED"


def _binding(it) -> str:

    return " (binding)" if it.met and it.margin < BINDING_MARGIN else ""


def _worst(arr, i, speeds, at=None):
    """(worst value over terrains and speeds of column i, its speed [m/s], its terrain index), and
    where ``at`` (an array of the same shape) is given, its value there."""
    flat = arr[..., i]
    t, s = np.unravel_index(int(np.argmax(flat)), flat.shape)
    out = float(flat[t, s]), float(speeds[s]), int(t)
    return out if at is None else (*out, float(np.asarray(at)[t, s, i]))


KINDS: dict = {}
"""ConstraintStatus kind -> the constraint class whose ``line`` prints it (every subclass that
declares ``kinds`` is entered when it is defined)."""


class Constraint:
    """Base of the tuning constraints (see the module docstring).

    Class attributes: ``keyword`` (the :class:`TuningProblem` keyword, also the data key of the
    limit and the checkpoint's settings key), ``flag`` (the ``trackride tune`` option, whose value
    :meth:`from_cli` turns into the keyword's; the parser declares it without importing JAX),
    ``kinds`` (the :class:`ConstraintStatus` kinds it reports),
    ``needs`` (``"static"`` or ``"modes"``: what of the design it reads besides the response) and
    ``report_rank`` (the order of the report's sections).
    """

    keyword: str = ""
    flag: str = ""
    kinds: tuple = ()
    needs: str | None = None
    report_rank: int = 0
    unit: str = ""

    limit: object = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for kind in cls.__dict__.get("kinds", ()):  # a subclass of one's own prints its rows too
            KINDS[kind] = cls

    # -- construction
    @classmethod
    def from_keyword(cls, value, n_wheels: int):
        """The constraint of the keyword's value (None: no constraint); validated."""
        return None if value is None else cls(value, n_wheels=n_wheels)

    @classmethod
    def from_cli(cls, value):
        """The keyword's value from the parsed flag (None: not set)."""
        return value

    def prepare(self, model, problem) -> "Constraint":
        """A copy bound to the problem's model (shapes, sigmas); raises for a model it cannot read."""
        return self

    # -- compiled cost
    def arrays(self) -> dict:
        """The limit(s) as data of the compiled cost (name -> value)."""
        return {self.keyword: self.limit}

    def ratios(self, data, design) -> list:
        """The dimensionless ratios g (met where g <= 1), one array per hinge sum (traced)."""
        raise NotImplementedError

    def worst(self, data, design):
        """The worst ratio over every item (for the optimiser's history), scalar (traced)."""
        return jnp.max(jnp.stack([jnp.max(g) for g in self.ratios(data, design)]))

    # -- report
    def report(self, metrics, speeds) -> list:
        """The :class:`ConstraintStatus` rows of the design of ``metrics`` (numpy)."""
        raise NotImplementedError

    @classmethod
    def line(cls, item, sigmas) -> str:
        """The report's line of one row (wheels and terrains numbered from 1)."""
        raise NotImplementedError

    def setting(self):
        """The limit as a plain Python value (checkpoint settings)."""
        return float(self.limit) if np.ndim(self.limit) == 0 else [float(x) for x in np.asarray(self.limit)]

    def _structure(self):
        """What of the constraint is structure of the compiled cost (its limits are data): ()."""
        return ()

    def __eq__(self, other):
        return type(self) is type(other) and self._structure() == other._structure()

    def __hash__(self):
        return hash((type(self).__name__, self._structure()))

    def __repr__(self):
        return f"{type(self).__name__}({self.setting()!r})"


def _per_wheel(name, value, unit, n):
    """A positive limit, scalar or one per wheel ((n,), checked once the model is known)."""
    if n is None:  # not yet bound to a model: a scalar or any 1-D array
        shape = np.shape(value) if np.ndim(value) == 1 else None
        return np.asarray(_positive(name, value, unit, shape=shape), dtype=float)
    return np.broadcast_to(_positive(name, value, unit, shape=(n,)), (n,)).astype(float)


def _scalar(name, value, unit):
    return float(_positive(name, value, unit))


def _wheel_line(cls_what, it, unit):
    return (f"{_state(it)} wheel {it.label or it.wheel + 1}: {cls_what} {it.value:.4g}{unit} <= {it.limit:.4g}{unit}, "
            f"margin {100 * it.margin:+.2f} % (worst at {it.speed:g} m/s, terrain {it.terrain + 1}){_binding(it)}")


# -- response constraints (every terrain and speed, per wheel) ---------------------------------------

def _mean_offset(metrics):
    """The metrics' mean deflection offsets [m] (T, S, N), zeros for a linear problem's metrics."""
    mean = getattr(metrics, "mean_deflection", None)
    return np.zeros_like(np.asarray(metrics.deflection)) if mean is None else np.asarray(mean)


class TravelLimit(Constraint):
    """Suspension travel: ``|mu_d,i| + z sigma_d,i <= L_i`` at every terrain and speed, mu_d the mean
    deflection offset from the static position (0 for linear springs and dampers; a nonlinear
    suspension's linearisation moves it: asymmetric damping pulls the wheel down or up), so the
    z-sigma excursion on the side the mean has moved to stays inside the travel.

    Args:
        limit: L [m], > 0, scalar or one per wheel.
        sigmas: z (default 3: the 3-sigma deflection stays inside the travel).
    """

    keyword, flag, kinds, unit, report_rank = "travel_limit", "--travel-limit", ("travel",), "m", 0

    def __init__(self, limit, sigmas: float = 3.0, *, n_wheels=None):
        self.limit = _per_wheel("travel_limit", limit, "m", n_wheels)
        self.sigmas = float(sigmas)

    def prepare(self, model, problem):
        return TravelLimit(self.limit, self.sigmas, n_wheels=model.n_wheels)

    def arrays(self):
        return {"travel_limit": self.limit, "travel_sigmas": self.sigmas}

    def ratios(self, data, design):
        return [(jnp.abs(design.mean_deflection) + data["travel_sigmas"] * design.deflection) / data["travel_limit"]]

    def report(self, metrics, speeds):
        out = []
        mu = _mean_offset(metrics)
        demand = np.abs(mu) + self.sigmas * np.asarray(metrics.deflection)
        for i in range(self.limit.size):
            v, sp, t, offset = _worst(demand, i, speeds, mu)
            lim = float(self.limit[i])
            out.append(_status("travel", i, v, lim, 1.0 - v / lim, v <= lim, sp, t, offset))
        return out

    @classmethod
    def line(cls, it, sigmas):
        z = f"{sigmas[0]:.3g}-sigma travel"
        return _wheel_line(f"|mean| + {z} (mean {it.offset:+.3g} m)" if it.offset else z, it, "m")


class WheelLoadLimit(Constraint):
    """Road holding: ``sigma_F,i <= f F_static,i`` (rms dynamic contact load through k_w against
    the design's static load) at every terrain and speed.

    Args:
        limit: f, > 0 (dimensionless).
    """

    keyword, flag, kinds, unit, report_rank = "load_fraction", "--load-fraction", ("wheel_load",), "", 1

    def __init__(self, limit, *, n_wheels=None):
        self.limit = _scalar("load_fraction", limit, "dimensionless")

    def ratios(self, data, design):
        return [design.load_ratio / data["load_fraction"]]

    def report(self, metrics, speeds):
        out = []
        for i in range(np.shape(metrics.load_ratio)[-1]):
            v, sp, t = _worst(metrics.load_ratio, i, speeds)
            lim = self.limit
            out.append(_status("wheel_load", i, v, lim, 1.0 - v / lim, v <= lim, sp, t))
        return out

    @classmethod
    def line(cls, it, sigmas):
        return _wheel_line("rms dynamic / static load", it, "")


# -- modal constraints (once per design) ---------------------------------------------------------------

class _LowerLimit(Constraint):
    needs = "modes"
    what = ("", "")

    def __init__(self, limit, *, n_wheels=None):
        self.limit = _scalar(self.keyword, limit, self.unit or "dimensionless")

    @classmethod
    def from_cli(cls, value):
        return value or None  # 0: no limit

    def report(self, metrics, speeds):
        v, lim = float(getattr(metrics, self.kinds[0])), self.limit
        return [_status(self.kinds[0], -1, v, lim, 1.0 - lim / v, v >= lim, math.nan, -1)]

    @classmethod
    def line(cls, it, sigmas):
        what, unit = cls.what
        return (f"{_state(it)} {what} {it.value:.4g}{unit} >= {it.limit:.4g}{unit}, "
                f"margin {100 * it.margin:+.2f} %{_binding(it)}")


class HullFrequencyLimit(_LowerLimit):
    """The lowest hull-mode natural frequency >= ``limit`` [Hz]. 0.5 Hz keeps the hull modes out of
    the motion-sickness band of ISO 2631-1 Annex D (0.1-0.5 Hz), the limit ``trackride tune``
    sets by default."""

    keyword, flag, kinds, unit, report_rank = "min_hull_frequency", "--min-hull-frequency", ("hull_frequency",), "Hz", 5
    what = ("lowest hull-mode frequency", " Hz")

    def ratios(self, data, design):
        return [data["min_hull_frequency"] / design.modes[0]]


class WheelDampingLimit(_LowerLimit):
    """The lowest wheel-mode damping ratio >= ``limit`` (0 < limit < 1)."""

    keyword, flag, kinds, report_rank = "min_wheel_damping", "--min-wheel-damping", ("wheel_damping",), 6
    what = ("lowest wheel-mode damping ratio", "")

    def __init__(self, limit, *, n_wheels=None):
        super().__init__(limit)
        if not self.limit < 1:
            raise InvalidParameterError(f"min_wheel_damping must lie in (0, 1), got {limit!r}")

    @classmethod
    def from_cli(cls, value):
        return value

    def ratios(self, data, design):
        return [data["min_wheel_damping"] / design.modes[1]]


# -- static constraints (the equilibrium under gravity) --------------------------------------------------

class StopTravel(Constraint):
    """Travel between the stops measured from the static position s_i (the spring's compression from
    its rebound stop, preload included): bump side ``mu_d,i + z sigma_d,i + s_i <= T_i``, rebound side
    ``z sigma_d,i - mu_d,i <= s_i``, so soft springs that sag into the bump travel are penalised
    (mu_d: the mean deflection offset of a nonlinear suspension's linearisation, + compressed; 0
    for a linear one).

    Args:
        limit: T [m], wheel travel from the rebound stop to the bump stop, scalar or one per wheel.
        sigmas: z per stop (default 3).
    """

    keyword, flag, kinds, unit, report_rank, needs = "total_travel", "--total-travel", ("bump", "rebound"), "m", 2, \
        "static"

    def __init__(self, limit, sigmas: float = 3.0, *, n_wheels=None):
        self.limit = _per_wheel("total_travel", limit, "m", n_wheels)
        self.sigmas = float(sigmas)

    def prepare(self, model, problem):
        return StopTravel(self.limit, self.sigmas, n_wheels=model.n_wheels)

    def arrays(self):
        return {"total_travel": self.limit, "stop_sigmas": self.sigmas}

    def ratios(self, data, design):
        # the wheel's static position above its rebound stop, s [m]; both sides written as g <= 1
        # without a division by s
        s_pos = design.static[1]
        t_tot, z, mu = data["total_travel"], data["stop_sigmas"], design.mean_deflection
        return [(mu + z * design.deflection + s_pos) / t_tot, 1.0 + (z * design.deflection - mu - s_pos) / t_tot]

    def report(self, metrics, speeds):
        out = []
        s_pos = np.asarray(metrics.static_position)
        z, mu = self.sigmas, _mean_offset(metrics)
        for i in range(self.limit.size):
            tt = float(self.limit[i])
            # bump side: mu + z sigma + s <= T
            v, sp, t, offset = _worst(mu + z * metrics.deflection + s_pos, i, speeds, mu)
            out.append(_status("bump", i, v, tt, 1.0 - v / tt, v <= tt, sp, t, offset))
            v, sp, t, offset = _worst(z * metrics.deflection - mu, i, speeds, mu)  # rebound side: z sigma - mu <= s
            lim = float(s_pos[i])
            out.append(_status("rebound", i, v, lim, (lim - v) / tt, v <= lim, sp, t, offset))
        return out

    @classmethod
    def line(cls, it, sigmas):
        z = f"{sigmas[1]:.3g}-sigma"
        mean = f" (mean {it.offset:+.3g} m)" if it.offset else ""
        what = (f"{'mean + ' if it.offset else ''}{z} + static position (bump stop){mean}" if it.kind == "bump"
                else f"{z}{' - mean' if it.offset else ''} travel to the rebound stop (static position){mean}")
        return _wheel_line(what, it, "m")


class _StaticUpperLimit(Constraint):
    needs = "static"
    what = ("", "")

    def __init__(self, limit, *, n_wheels=None):
        self.limit = _scalar(self.keyword, limit, self.unit)

    def report(self, metrics, speeds):
        v, lim = abs(float(getattr(metrics, self.kinds[0]))), self.limit
        return [_status(self.kinds[0], -1, v, lim, 1.0 - v / lim, v <= lim, math.nan, -1)]

    @classmethod
    def line(cls, it, sigmas):
        what, unit = cls.what
        return (f"{_state(it)} {what} {it.value:.4g}{unit} <= {it.limit:.4g}{unit}, "
                f"margin {100 * it.margin:+.2f} %{_binding(it)}")


class HullSagLimit(_StaticUpperLimit):
    """The static drop of the C.G. (ride height) <= ``limit`` [m]."""

    keyword, flag, kinds, unit, report_rank = "max_hull_sag", "--max-hull-sag", ("hull_sag",), "m", 3
    what = ("static hull sag at the C.G.", " m")

    def ratios(self, data, design):
        return [design.static[2] / data["max_hull_sag"]]


class PitchTrimLimit(_StaticUpperLimit):
    """abs(static pitch trim) <= ``limit`` [rad] (a model with a ``hull_pitch`` coordinate)."""

    keyword, flag, kinds, unit, report_rank = "max_pitch_trim", "--max-pitch-trim", ("pitch_trim",), "rad", 4
    what = ("static pitch trim", " rad")

    def prepare(self, model, problem):
        if _coordinate_or_none(model, "hull_pitch") is None:
            raise InvalidParameterError(f"max_pitch_trim needs a 'hull_pitch' coordinate; {type(model).__name__} "
                                        f"has {[c.name for c in model.coordinates]}")
        return self

    def ratios(self, data, design):
        return [jnp.abs(design.static[3]) / data["max_pitch_trim"]]


# -- nonlinear suspension (the statistical linearisation's stop contact) -------------------------------------

class StopContactLimit(Constraint):
    """Stop contact: the probability that a wheel is on its bump (rebound) stop at a given instant
    is at most ``limit`` at every terrain and speed, for a problem with a nonlinear suspension
    (``TuningProblem(suspension=...)``) that has the stop.

    The probability is that of the Gaussian response of the statistical linearisation: with the
    deflection d ~ N(mu_d, sigma_d^2) (its mean offset included) and the stop's clearance delta,
    P = Phi((mu_d - delta) / sigma_d) for a bump stop and Phi(-(mu_d + delta) / sigma_d) for a
    rebound stop (Roberts & Spanos, "Random Vibration and Statistical Linearization", ch. 5).
    The ratio penalised is P / limit per wheel and stop.

    Args:
        limit: the largest contact probability, 0 < limit < 1.
    """

    keyword, flag, kinds, unit, report_rank = ("max_stop_contact", "--max-stop-contact",
                                               ("bump_stop_contact", "rebound_stop_contact"), "", 0)
    needs = "linearisation"

    def __init__(self, limit, *, n_wheels=None):
        self.limit = _scalar("max_stop_contact", limit, "probability")
        if not self.limit < 1:
            raise InvalidParameterError(f"max_stop_contact must lie in (0, 1) (a probability), got {limit!r}")
        self.sides = ("bump", "rebound")

    @classmethod
    def from_cli(cls, value):
        return value or None  # 0: no limit

    def prepare(self, model, problem):
        suspension = getattr(problem, "suspension", None)
        if suspension is None:
            raise InvalidParameterError("max_stop_contact needs a nonlinear suspension with a stop (TuningProblem("
                                        "suspension=NonlinearSuspension(..., bump_stop=..., rebound_stop=...)); the "
                                        "problem has none")
        sides = tuple(side for side in ("bump", "rebound") if getattr(suspension, f"{side}_stop") is not None)
        if not sides:
            raise InvalidParameterError("max_stop_contact needs a bump or rebound stop in the suspension; it has "
                                        "neither")
        out = StopContactLimit(self.limit)
        out.sides = sides
        return out

    def ratios(self, data, design):
        bump, rebound = design.contact
        by_side = {"bump": bump, "rebound": rebound}
        return [by_side[side] / data["max_stop_contact"] for side in self.sides]

    def report(self, metrics, speeds):
        out = []
        for side in self.sides:
            p = np.asarray(getattr(metrics, f"{side}_contact"))
            for i in range(p.shape[-1]):
                v, sp, t = _worst(p, i, speeds)
                lim = self.limit
                out.append(_status(f"{side}_stop_contact", i, v, lim, 1.0 - v / lim, v <= lim, sp, t))
        return out

    @classmethod
    def line(cls, it, sigmas):
        side = it.kind.split("_")[0]
        return _wheel_line(f"{side}-stop contact probability", it, "")

    def _structure(self):
        return self.sides


CONSTRAINT_TYPES = (TravelLimit, WheelLoadLimit, HullFrequencyLimit, WheelDampingLimit, StopTravel, HullSagLimit,
                    PitchTrimLimit, StopContactLimit)
"""Every constraint class, in the order the keywords' constraints enter the penalty."""



def hinge_penalty(constraints, data, design):
    """sum over constraints (in order) and items of max(0, g - 1 + m)^2 (unweighted; traced)."""
    total = None
    for c in constraints:
        for g in c.ratios(data, design):
            h = jnp.sum(jnp.maximum(g - 1.0 + data["margin"], 0.0) ** 2)
            total = h if total is None else total + h
    return jnp.asarray(0.0) if total is None else total


__all__ = ["Constraint", "TravelLimit", "WheelLoadLimit", "HullFrequencyLimit", "WheelDampingLimit", "StopTravel",
           "HullSagLimit", "PitchTrimLimit", "StopContactLimit", "CONSTRAINT_TYPES", "KINDS", "Design", "hinge_penalty"]
