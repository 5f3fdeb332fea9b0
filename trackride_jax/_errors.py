"""Exceptions raised by trackride_jax, and the helpers that decide when a value can be checked.

Every error about bad input is a :class:`ValueError` (or a subclass) whose message names the
parameter and the offending value, so callers can catch one type.
"""

from __future__ import annotations

import numpy as np

# jax is imported inside the functions that need it: the exception classes load without it (the
# ``trackride`` command's --help and its argument checks run before JAX is imported)


class InvalidParameterError(ValueError):
    """A parameter has a value that has no physical meaning (wrong sign, length, NaN, ...)."""


class NotStationaryError(ValueError):
    """The vehicle has no stationary random response (undamped, free or unstable mode)."""


class ModalIllConditionedError(InvalidParameterError):
    """``solver="modal"`` was asked for a design whose modes are nearly repeated (its closed form
    would lose accuracy there); ``solver="auto"`` (the default) handles such designs."""


class SolveInaccurateError(ValueError):
    """The stationary covariance of a design cannot be computed to float64 accuracy by the chosen
    method: the iterative refinement of its Lyapunov solve did not converge (a mode damped far too
    lightly for the size of the system matrix). ``solver="auto"`` (the default) takes the modal
    closed form wherever it is exact, which handles most such designs."""


class AllWavelengthRoughnessWarning(UserWarning):
    """A roughness over all wavelengths was taken of a terrain model that follows a spectrum over a
    band only (a fitted profile, an ISO 8608 spectrum): its variance outside the band is the fit's
    extension, not the data's or the standard's. Give a band or a detrending length instead
    (``band=`` / ``detrend_length=``; ``--band`` / ``--detrend-length`` on the command line)."""


class Float64Required(RuntimeError):
    """JAX is running with 64-bit floats disabled; trackride_jax refuses to compute in float32."""


def require_x64() -> None:
    """Raise :class:`Float64Required` unless ``jax_enable_x64`` is on.

    ``import trackride_jax`` switches it on; this check catches a user who switched it off
    again afterwards, so that no result is ever silently computed in float32.
    """
    import jax

    if not jax.config.jax_enable_x64:
        raise Float64Required(
            "trackride_jax computes in float64 only, but jax_enable_x64 is False. "
            "Call jax.config.update('jax_enable_x64', True) (import trackride_jax does this) "
            "and do not switch it off again."
        )


def is_concrete(*trees) -> bool:
    """True when no leaf of the given PyTrees is a JAX tracer (so its value can be checked)."""
    import jax

    for tree in trees:
        for leaf in jax.tree_util.tree_leaves(tree):
            if isinstance(leaf, jax.core.Tracer):
                return False
    return True


def format_value(value) -> str:
    """A short text form of a value for an error message."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        return repr(arr.item())
    if arr.size <= 12 and arr.ndim == 1:
        return "[" + ", ".join(repr(v.item()) for v in arr) + "]"
    return f"array of shape {arr.shape}"
