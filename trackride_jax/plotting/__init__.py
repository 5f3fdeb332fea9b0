"""Figures from the package's result objects; every function returns a matplotlib ``Figure``
(nothing is shown or written here: ``trackride_jax.io.save_figure`` writes one atomically)."""

from ._figures import plot_metric_vs_speed as plot_metric_vs_speed
from ._figures import plot_mobility_curves as plot_mobility_curves
from ._figures import plot_mode_shapes as plot_mode_shapes
from ._figures import plot_paper_figure as plot_paper_figure
from ._figures import plot_profile_fit as plot_profile_fit
from ._figures import plot_psd as plot_psd
from ._figures import plot_time_history as plot_time_history
from ._sensitivity import plot_elasticity_heatmap as plot_elasticity_heatmap
from ._sensitivity import plot_elasticity_heatmaps as plot_elasticity_heatmaps
from ._tuning import plot_cost_history as plot_cost_history
from ._tuning import plot_pareto_curve as plot_pareto_curve
from ._tuning import plot_rms_before_after as plot_rms_before_after
from ._tuning import plot_wheel_parameters as plot_wheel_parameters
