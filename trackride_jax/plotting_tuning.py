"""Old name of :mod:`trackride_jax.plotting` for the tuning figures (kept so that existing
scripts keep working)."""

from .plotting._tuning import plot_cost_history as plot_cost_history
from .plotting._tuning import plot_rms_before_after as plot_rms_before_after
from .plotting._tuning import plot_wheel_parameters as plot_wheel_parameters
