"""Figures of the paper study. Every function returns a :class:`matplotlib.figure.Figure`.

Figures are built with :class:`matplotlib.figure.Figure` directly, not through ``pyplot``: no
GUI backend is selected, nothing is shown and no global figure registry is touched, so this
works on a machine without a display. Save with :func:`trackride_jax.io.save_figure`
(atomic PNG). The module imports matplotlib only; it computes nothing itself.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._errors import InvalidParameterError

_QUANTITY = {
    "bounce": ("hull bounce acceleration", "rms hull bounce acceleration [m/s$^2$]"),
    "pitch": ("hull pitch acceleration", "rms hull pitch acceleration [rad/s$^2$]"),
}
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
_MARKERS = ("o", "s", "^", "D", "v", "P")


def plot_paper_figure(result, quantity: str = "bounce") -> Figure:
    """The paper's Figure 2 (bounce) or Figure 3 (pitch) for all sigma2 x k_s cases.

    x axis: vehicle speed V [m/s]; y axis: rms hull bounce acceleration [m/s^2] or rms hull
    pitch acceleration [rad/s^2]. Colour = terrain variance sigma2 [m^2], marker = suspension
    stiffness k_s [N/m], solid = exact stationary covariance, dashed = eq. (12) as printed.

    Args:
        result: a :class:`~trackride_jax._paper_study.PaperStudy` (rms arrays shaped
            (sigma2, stiffness, speed)).
        quantity: ``"bounce"`` (m/s^2, Figure 2) or ``"pitch"`` (rad/s^2, Figure 3).

    Returns:
        The figure (not shown, not saved).

    Raises:
        InvalidParameterError: unknown ``quantity``.
    """
    if quantity not in _QUANTITY:
        raise InvalidParameterError(f"quantity must be one of {list(_QUANTITY)}, got {quantity!r}")
    title, ylabel = _QUANTITY[quantity]
    speeds = np.asarray(result.speeds)
    fig = Figure(figsize=(8.0, 5.5))
    ax = fig.add_subplot()
    for i, s2 in enumerate(result.sigma2s):
        colour = _COLOURS[i % len(_COLOURS)]
        for k, _ in enumerate(result.stiffnesses):
            marker = _MARKERS[k % len(_MARKERS)]
            for formulation, style in (("exact", "-"), ("paper", "--")):
                ax.plot(speeds, np.asarray(getattr(getattr(result, formulation), quantity))[i, k], style,
                        color=colour, marker=marker, markersize=4, linewidth=1.2,
                        markerfacecolor=colour if formulation == "exact" else "none")
    handles = [Line2D([], [], color=_COLOURS[i % len(_COLOURS)], label=f"$\\sigma^2$ = {s2:g} m$^2$")
               for i, s2 in enumerate(result.sigma2s)]
    handles += [Line2D([], [], color="0.3", marker=_MARKERS[k % len(_MARKERS)], linestyle="none",
                       label=f"$k_s$ = {ks:g} N/m") for k, ks in enumerate(result.stiffnesses)]
    handles += [Line2D([], [], color="0.3", linestyle="-", label="exact"),
                Line2D([], [], color="0.3", linestyle="--", label="eq. (12) as printed")]
    ax.legend(handles=handles, fontsize=8, ncol=3, loc="lower right")
    ax.set_xlabel("vehicle speed V [m/s]")
    ax.set_ylabel(ylabel)
    ax.set_title(f"rms {title}, alpha = {result.alpha:g} rad/m")
    ax.set_xlim(speeds.min(), speeds.max())
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    return fig


def plot_time_history(history, speed=None,
                      labels=("bounce acceleration [m/s$^2$]", "pitch acceleration [rad/s$^2$]")) -> Figure:
    """A simulated time history: terrain under the wheels and the hull accelerations.

    Top panel: terrain elevation h_i [m] under the leading and the last wheel against time
    [s]; one panel per output below (default hull bounce acceleration [m/s^2] and hull pitch
    acceleration [rad/s^2]), each with its sample rms as a dotted line.

    Args:
        history: a :class:`~trackride_jax._montecarlo.TimeHistory` (time [s], outputs
            (T, n_outputs), terrain (T, N) [m]).
        speed: vehicle speed V [m/s] for the title, optional.
        labels: y-axis label (with unit) of each output column.

    Returns:
        The figure (not shown, not saved).

    Raises:
        InvalidParameterError: fewer labels than output columns.
    """
    t = np.asarray(history.time)
    y = np.atleast_2d(np.asarray(history.outputs).T).T
    h = np.asarray(history.terrain)
    if len(labels) < y.shape[1]:
        raise InvalidParameterError(f"labels must name each of the {y.shape[1]} outputs, got {len(labels)}")
    fig = Figure(figsize=(9.0, 2.2 * (1 + y.shape[1])))
    axes = fig.subplots(1 + y.shape[1], 1, sharex=True)
    axes[0].plot(t, h[:, 0], linewidth=0.8, label="leading wheel")
    if h.shape[1] > 1:
        axes[0].plot(t, h[:, -1], linewidth=0.8, alpha=0.7, label="last wheel")
    axes[0].set_ylabel("terrain h [m]")
    axes[0].legend(fontsize=8, loc="upper right")
    for j, ax in enumerate(axes[1:]):
        rms = float(np.sqrt(np.mean(y[:, j] ** 2)))
        ax.plot(t, y[:, j], linewidth=0.6, color=_COLOURS[(j + 1) % len(_COLOURS)])
        ax.axhline(rms, color="k", linestyle=":", linewidth=0.8, label=f"sample rms {rms:.3g}")
        ax.axhline(-rms, color="k", linestyle=":", linewidth=0.8)
        ax.set_ylabel(labels[j])
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t [s]")
    title = "Simulated hull response on one terrain realisation"
    if speed is not None:
        title += f", V = {float(speed):g} m/s"
    axes[0].set_title(title)
    fig.tight_layout()
    return fig
