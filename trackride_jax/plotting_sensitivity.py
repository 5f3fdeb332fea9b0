"""Old name of :mod:`trackride_jax.plotting` for the sensitivity figures (kept so that existing
scripts keep working)."""

from .plotting._sensitivity import SUSPENSION_FIELDS as SUSPENSION_FIELDS
from .plotting._sensitivity import plot_elasticity_heatmap as plot_elasticity_heatmap
from .plotting._sensitivity import plot_elasticity_heatmaps as plot_elasticity_heatmaps
