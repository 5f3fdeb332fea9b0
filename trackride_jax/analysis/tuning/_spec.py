"""The specification of a tuning problem: the mission (speeds and time shares), the measure names,
the default bounds and speeds."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..._errors import InvalidParameterError
from ..._validate import check_speed_values
from ..._validate import check_weights as _weights
from ._measures import MEASURES as MEASURES  # re-exported: the names of the combined measures
from ._measures import make_measure

PARAMETRISATIONS = ("independent", "shared", "grouped")
OPTIMIZERS = ("adam", "lbfgs")
DEFAULT_K_BOUNDS = (5.0e4, 5.0e5)  # N/m: brackets the paper's 85-146 kN/m torsion bars
DEFAULT_C_BOUNDS = (2.0e3, 1.0e5)  # N s/m: brackets the paper's 22.5 kN s/m dampers
DEFAULT_KNEE_BOUNDS = (0.02, 5.0)  # m/s: a tuned damper knee velocity, wide: from a valve that opens almost at
# once to one that stays shut at every deflection rate a wheel reaches (the problem's bounds to set for a real valve)
DEFAULT_SPEEDS = tuple(float(v) for v in range(1, 19))  # m/s, the paper's range
MEASURE_UNITS = {"hull": "m/s^2", "iso": "m/s^2", "absorbed_power": "W"}
ISO_SEAT_PITCH_FACTOR = 0.40
"""k_e [m/rad]: the ISO 2631-1:1997 multiplying factor for rotational (pitch, r_y) vibration on the
supporting seat surface when judging comfort (clause 8.2; the standard gives 0.63 m/rad for roll
and 0.20 m/rad for yaw there), with the We weighting. Pass it as ``iso_pitch_factor`` to add
pitch to the ``"iso"`` measure. The value is the standard's as stated in its comfort clause; the
text of the standard itself is not in this repository."""


def measure_unit(measure) -> str:
    """Unit of a comfort measure's reported value: one of :data:`MEASURES`, a registry output or a
    :class:`~trackride_jax.analysis.tuning.Measure` (the registry's unit for a registry output)."""
    return make_measure(measure).unit


def measure_description(measure, n_stations: int = 1) -> str:
    """What a comfort measure's reported value is, in words: one of :data:`MEASURES`, or a registry
    output (its ``description``, and how its rows combine: the root mean square over the wheels or
    the ``n_stations`` stations, the mean for a mean-square output; a ``reduce="max"`` output is
    its largest row). The unit is :func:`measure_unit`'s."""
    return make_measure(measure).description(n_stations)


ADAM_B2 = 0.9  # short memory of the squared gradient: the huge penalty gradients of an infeasible start fade fast
STOP_REASONS = ("max_steps", "gtol", "ftol", "callback", "interrupted", "non_finite", "line_search")


# -- validation helpers -----------------------------------------------------------------------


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
        check_speed_values(speeds)  # the check of every public function's speeds
        object.__setattr__(self, "speeds", speeds)
        object.__setattr__(self, "shares", _weights("weights", self.weights, speeds.size))

    def __hash__(self):
        return hash((self.speeds.tobytes(), self.shares.tobytes()))

    def __eq__(self, other):
        return (isinstance(other, MissionProfile) and np.array_equal(self.speeds, other.speeds)
                and np.array_equal(self.shares, other.shares))
