"""Text of the sensitivity report: plain-language sentences and the Markdown report.

Pure text from a :class:`~trackride_jax.Sensitivities` result (no jax, no files); the numbers
and rankings come from ``trackride_jax.analysis._sensitivity``.
"""

from __future__ import annotations

import numpy as np

from .._errors import InvalidParameterError
from ..model._vehicle import SUSPENSION_FIELDS as _SUSPENSION_FIELDS
from ..analysis._sensitivity import (GEOMETRY_FIELDS, JACOBIAN_HEADER, RankedParameter, Sensitivities,
                                     _bands_with_speeds, rank_parameters)

# Words for sentences: field -> phrase.
_PHRASES = {
    "hull_mass": "the hull mass",
    "hull_pitch_inertia": "the hull pitch inertia",
    "wheel_mass": "the wheel mass",
    "wheel_x": "the distance from the C.G.",
    "k_s": "the suspension stiffness k_s",
    "c_s": "the suspension damping c_s",
    "k_w": "the wheel/track-pad stiffness k_w",
    "k_tt": "the track-tension spring rate k_tt",
    "lags": "the lag distance",
    "sigma2": "the terrain variance sigma2",
    "alpha": "the terrain coefficient alpha",
}


# -- words -------------------------------------------------------------------------------------

def parameter_phrase(field: str, wheel: int | None) -> str:
    """Words for a parameter: ``"the suspension stiffness k_s at wheel 7"``, ``"the hull mass"``."""
    phrase = _PHRASES.get(field, field)
    return f"{phrase} at wheel {wheel}" if wheel is not None else phrase


def _effect_words(rp: RankedParameter) -> str:
    if rp.min_elasticity > 0:
        return "raising it increases the output"
    if rp.max_elasticity < 0:
        return "raising it decreases the output"
    return "the direction of its effect changes across the band"


def _band_head(name, lo, hi) -> str:
    """A band in a table head: ``"low 1-6 m/s"``, or just ``"20-22 m/s"`` when that is its name."""
    span = f"{lo:g}-{hi:g} m/s"
    return span if name == span else f"{name} {span}"


def _band_title(band) -> str:
    name, lo, hi = band
    span = f"{lo:g}-{hi:g} m/s"
    return f"In the {span} band" if name == span else f"In the {span} ({name}) band"


def parameter_count_words(result: Sensitivities) -> str:
    """``"47 parameters (45 design, 14 of them geometry; 2 terrain)"``: one count, used in every report line."""
    fields = result.parameter_fields
    terrain = sum(f in result.terrain_parameters for f in fields)
    geometry = sum(f in GEOMETRY_FIELDS for f in fields)
    return (f"{len(fields)} parameters ({len(fields) - terrain} design, {geometry} of them geometry; "
            f"{terrain} terrain)")


def summary_sentences(result: Sensitivities, bands=None, include_terrain: bool = False) -> list:
    """A short plain-language summary generated from the numbers, one sentence per item.

    A first sentence says what was computed; then, for every output and every band with
    computed speeds, the parameter with the largest mean abs(elasticity) over the band (ranked
    as :func:`rank_parameters`), its signed mean elasticity and the direction of its effect
    (from the sign of the elasticity at every speed of the band); when that parameter is not a
    suspension setting, the most influential per-wheel ``k_s`` or ``c_s`` as well (which wheel
    to tune). Bands that contain none of the speeds are named in a closing sentence.

    Returns:
        list of sentences (str), each ending with a full stop.
    """
    used, table = _bands_with_speeds(result, bands)
    sub = result._replace(bands=table)
    lo, hi = float(np.min(result.speeds)), float(np.max(result.speeds))
    sentences = [f"Sensitivities of {len(result.outputs)} output(s) at {len(result.speeds)} speed(s) "
                 f"({lo:g}-{hi:g} m/s) to {parameter_count_words(result)} (wheel 1 = leading wheel); an "
                 f"elasticity is the % change of the output per 1 % increase of the parameter, averaged over "
                 f"the speed band."]
    for o, label in enumerate(result.outputs):
        desc = result.output_descriptions[o]
        for band in used:
            best = rank_parameters(sub, label, band[0], 1, include_terrain)
            if not best or not np.isfinite(best[0].mean_abs_elasticity):
                sentences.append(f"{_band_title(band)}, {desc} has no finite elasticity.")
                continue
            b = best[0]
            if b.mean_abs_elasticity == 0.0:
                sentences.append(f"{_band_title(band)}, {desc} does not depend on any ranked parameter.")
                continue
            text = (f"{_band_title(band)}, {desc} is most sensitive to {parameter_phrase(b.field, b.wheel)} "
                    f"(elasticity {b.mean_elasticity:+.2f}: {_effect_words(b)})")
            if b.field not in _SUSPENSION_FIELDS:
                susp = rank_parameters(sub, label, band[0], 1, False, _SUSPENSION_FIELDS)
                if susp and np.isfinite(susp[0].mean_abs_elasticity) and susp[0].mean_abs_elasticity > 0:
                    s = susp[0]
                    text += (f"; of the suspension settings, {parameter_phrase(s.field, s.wheel)} matters most "
                             f"(elasticity {s.mean_elasticity:+.2f}: {_effect_words(s)})")
            sentences.append(text + ".")
    empty = [b for b in table if b not in used]
    if empty:
        sentences.append("No speeds were computed in " + ", ".join(
            f"the {lo_:g}-{hi_:g} m/s ({name}) band" for name, lo_, hi_ in empty) + ".")
    return sentences


def _cell(rp: RankedParameter | None) -> str:
    if rp is None:
        return ""
    return f"{rp.parameter} ({rp.mean_elasticity:+.3f})"


def sensitivity_report_markdown(result: Sensitivities, top: int = 5, bands=None,
                                include_terrain: bool = False, provenance=(), include_geometry: bool = False) -> str:
    """The sensitivity report as Markdown text.

    Sections: setup, summary (:func:`summary_sentences`), output values per band, and per
    output a table of the ``top`` parameters in each band (mean elasticity over the band in
    brackets), then the terrain elasticities. The full Jacobian belongs in a CSV
    (:func:`jacobian_rows`). ``provenance``: lines ("key: value") quoted at the top (the CLI
    gives the package version, command, vehicle file and hash, terrain, station, solver).
    """
    if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
        raise InvalidParameterError(f"top must be an integer >= 1, got {top!r}")
    used, table = _bands_with_speeds(result, bands)
    sub = result._replace(bands=table)
    terrain_text = ", ".join(f"{name} = {value:g} {unit}" for name, value, unit in
                             zip(result.terrain_parameters, result.terrain, result.terrain_units))
    out = []
    w = out.append
    w("# Ride sensitivity report\n")
    if provenance:
        w("".join(f"> - {line}\n" for line in provenance))
    w("## Setup\n")
    w(f"- Vehicle: N = {result.n_wheels} road wheels (wheel 1 = leading wheel); {parameter_count_words(result)}. "
      + ("Geometry (wheel positions, lag distances) is ranked too; the elasticity of a wheel close to the C.G. "
         "(small x) says little." if include_geometry else
         "The geometry (wheel positions, lag distances) is reported in jacobian.csv but not ranked: it is not a "
         "tuning knob, and the elasticity of a wheel close to the C.G. (small x) says little."))
    w(f"- Terrain: {terrain_text}; formulation: {result.formulation}.")
    w(f"- Speeds: {', '.join(f'{v:g}' for v in result.speeds)} m/s.")
    w(f"- Station of the station outputs: x = {result.station:g} m from the C.G. (rearwards +).")
    w("- Bands (closed intervals): " + "; ".join(_band_head(n, lo, hi) for n, lo, hi in table) + ".")
    w("- Elasticity = d ln y / d ln p = (dy/dp) p / y: the % change of the output per % change of the "
      "parameter (0 for a parameter at 0). Derivatives are exact (reverse-mode through the stationary "
      "covariance). Parameters are ranked by the mean |elasticity| over each band.\n")
    w("## Summary\n")
    for s in summary_sentences(result, bands=table, include_terrain=include_terrain):
        w(f"- {s}")
    w("")
    w("## Output values (mean over each band)\n")
    w("| output | unit | " + " | ".join(_band_head(n, lo, hi) for n, lo, hi in used) + " |")
    w("|---|---|" + "---|" * len(used))
    for o, label in enumerate(result.outputs):
        cells = [f"{np.mean(result.values[o][sub.band_speeds(b[0])]):.4g}" for b in used]
        w(f"| {label} | {result.output_units[o]} | " + " | ".join(cells) + " |")
    w("")
    for o, label in enumerate(result.outputs):
        w(f"## {label}: {result.output_descriptions[o]} [{result.output_units[o]}]\n")
        if not used:
            w("No band contains a computed speed.\n")
            continue
        ranks = {b[0]: rank_parameters(sub, label, b[0], top, include_terrain, include_geometry=include_geometry)
                 for b in used}
        w(f"Top {top} parameters by mean |elasticity| (signed mean elasticity in brackets).\n")
        w("| rank | " + " | ".join(_band_head(n, lo, hi) for n, lo, hi in used) + " |")
        w("|---|" + "---|" * len(used))
        for r in range(top):
            cells = [_cell(ranks[b[0]][r] if r < len(ranks[b[0]]) else None) for b in used]
            w(f"| {r + 1} | " + " | ".join(cells) + " |")
        if not include_terrain:
            terr = [rank_parameters(sub, label, b[0], 2, True, result.terrain_parameters) for b in used]
            cells = [", ".join(f"{rp.parameter} {rp.mean_elasticity:+.3f}" for rp in t) for t in terr]
            w("| terrain | " + " | ".join(cells) + " |")
        w("")
    w("## Files\n")
    w("- `jacobian.csv`: every output x speed x parameter with value, derivative and elasticity "
      f"(columns: {', '.join(JACOBIAN_HEADER)}).")
    w("- `heatmap_<output>.png`: elasticity of each output w.r.t. k_s and c_s, wheel x speed.")
    return "\n".join(out) + "\n"
