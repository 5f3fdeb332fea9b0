"""Warnings where the linear stationary model is out of its range or a result is doubtful.

* Wheel lift-off: the model keeps every wheel in contact (a linear tyre/track spring that
  pulls as well as pushes). With the dynamic wheel load Gaussian, the share of time it
  exceeds the static load - when a real wheel would unload - is
  P = erfc(1 / (sqrt(2) r)) / 2 for r = rms dynamic / static load. Above
  :data:`LIFT_OFF_PROBABILITY` (r ~ 0.32, the 3-sigma point) the linear result is flagged.
* Lightly damped modes: the rms of a mode grows like 1 / sqrt(zeta); below
  :data:`LIGHT_DAMPING` (zeta = 0.05) the result hangs on a damping value that is rarely known
  that well (no physical damper on a wheel, or a data error).
"""

from __future__ import annotations

import math

import numpy as np

LIFT_OFF_PROBABILITY = 1.35e-3  # P(Z > 3) for a standard normal Z
LIGHT_DAMPING = 0.05


def lift_off_probability(ratio):
    """Share of time the Gaussian dynamic wheel load exceeds the static one, for ratio = rms dynamic / static."""
    from scipy.special import erfc

    r = np.asarray(ratio, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(r > 0, 0.5 * erfc(1.0 / (math.sqrt(2.0) * np.where(r > 0, r, 1.0))), 0.0)


def ride_warnings(vehicle, speeds=None, wheel_load_ratio=None) -> list[str]:
    """Sentences flagging wheel lift-off (from ``wheel_load_ratio``, shape (S, N)) and lightly
    damped modes of ``vehicle`` (concrete). Wheels are numbered from 1 (the leading wheel)."""
    from ..outputs._metrics import modal_analysis

    out = []
    if wheel_load_ratio is not None:
        ratio = np.atleast_2d(np.asarray(wheel_load_ratio, dtype=float))
        p = lift_off_probability(ratio)
        bad = np.nonzero(np.max(p, axis=0) > LIFT_OFF_PROBABILITY)[0]
        if bad.size:
            s, w = np.unravel_index(np.argmax(ratio), ratio.shape)
            at = f" at {float(np.asarray(speeds).reshape(-1)[s]):g} m/s" if speeds is not None else ""
            out.append(f"wheel lift-off: wheel(s) {', '.join(str(i + 1) for i in bad)} exceed their static load "
                       f"dynamically more than {100 * LIFT_OFF_PROBABILITY:.2g} % of the time (rms dynamic / static "
                       f"load up to {ratio.max():.3g} on wheel {w + 1}{at}, {100 * p.max():.3g} % of the time); "
                       f"the linear model keeps the wheels in contact, so results there are out of its range")
    table = modal_analysis(vehicle)
    light = np.nonzero(np.asarray(table.damping_ratio) < LIGHT_DAMPING)[0]
    if light.size:
        k = light[np.argmin(np.asarray(table.damping_ratio)[light])]
        out.append(f"lightly damped modes: {light.size} mode(s) with damping ratio below {LIGHT_DAMPING:g} (lowest "
                   f"{table.damping_ratio[k]:.3g}, {table.kind[k]} at {table.natural_frequency_hz[k]:.3g} Hz); "
                   f"their response grows like 1/sqrt(zeta), so check the damping data")
    return out
