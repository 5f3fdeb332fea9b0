"""``trackride terrain fit``: a terrain file fitted to a measured profile (terrain.toml, psd_fit.png)."""

from __future__ import annotations

import re

from .._errors import InvalidParameterError

UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254, "ft": 0.3048}
_HEADER_UNITS = {**{u: u for u in UNITS}, "km": "km", "um": "um", "inch": "in", "inches": "in", "feet": "ft"}
"""Unit words a profile column name may end with -> the unit's name (the option's where it has one)."""


def header_unit(column: str):
    """The unit a profile column name states, or None: its last word when that is a length unit
    (``elevation_mm``, ``elevation [mm]``, ``height (in)``, ``distance_km`` -> mm, mm, in, km)."""
    words = [w for w in re.split(r"[^A-Za-z]+", column.lower()) if w]
    return _HEADER_UNITS.get(words[-1]) if len(words) >= 2 else None


def header_warnings(header, distance_unit: str, elevation_unit: str) -> list[str]:
    """Sentences where the profile's header names a unit other than the one in use."""
    out = []
    for column, (what, used) in zip(header, (("distance", distance_unit), ("elevation", elevation_unit))):
        unit = header_unit(column)
        if unit is not None and unit != used:
            how = (f"give --{what}-unit {unit}" if unit in UNITS else
                   f"--{what}-unit offers {', '.join(UNITS)}: convert the column")
            out.append(f"the profile's {what} column {column!r} names the unit {unit}, but it is read in {used} "
                       f"(--{what}-unit {used}); {how}")
    return out


def _pair(text, option):
    try:
        lo, hi = (float(p) for p in text.split(","))
    except ValueError:
        raise InvalidParameterError(f"{option} must be 'n1,n2' [cycles/m], got {text!r}") from None
    return lo, hi


def cmd_terrain(args) -> int:
    """Run ``trackride terrain fit``: read, fit, write the terrain file and the plot."""
    import sys
    from pathlib import Path

    from .. import io as tio
    from ..model._profile_fit import fit_profile

    distance, elevation = tio.load_profile(args.profile, distance_unit=UNITS[args.distance_unit],
                                           elevation_unit=UNITS[args.elevation_unit])
    band = _pair(args.band, "--band") if args.band else None
    fit = fit_profile(distance, elevation, band=band, segment_length=args.segment)
    for line in header_warnings(tio.profile_header(args.profile), args.distance_unit, args.elevation_unit):
        print(f"warning: {line}", file=sys.stderr)
    for line in fit.warnings:
        print(f"warning: {line}; if so, give --elevation-unit", file=sys.stderr)
    out = Path(args.out)
    name = Path(args.profile).stem
    from ._common import uninterrupted

    with uninterrupted():  # both files or neither
        tio.save_terrain(out / f"{name}.toml", fit.terrain, name=f"fitted to {Path(args.profile).name}")
        tio.save_figure(fit.plot(), out / f"{name}_psd_fit.png")
    print(f"# {args.profile}: {fit.length:g} m at {fit.spacing:g} m spacing; fitted over "
          f"{fit.band[0]:.4g}-{fit.band[1]:.4g} cycles/m with {len(fit.terrain.a)} "
          f"{'correlated (signed, with their noise intensity)' if fit.terrain.noise_intensity() is not None else 'independent'} components")
    from ..model._iso8608 import ISO_CLASSES

    above_h = fit.gd_n0 >= 2.0 * ISO_CLASSES["H"]  # rougher than the roughest class (see the warning)
    class_words = "above ISO 8608 class H" if above_h else f"ISO 8608 class {fit.iso_class}"
    print(f"# G(n0 = 0.1 cycles/m) = {fit.gd_n0:.4g} m^3 ({class_words}); rms relative fit error "
          f"{fit.fit_error:.3g} against a Welch scatter of {fit.scatter:.3g}")
    w_lo, w_hi = fit.edge_slopes
    print(f"# outside the band the fit continues at its edge slopes (n^-{w_lo:.2f} down to {fit.flat_below:.3g} "
          f"cycles/m = 1 / the profile's length, flat below; n^-{w_hi:.2f} above); the band is kept in the file: "
          f"take roughness over it (trackride mobility --band {fit.band[0]:.4g},{fit.band[1]:.4g}) or detrended "
          f"(--detrend-length M)")
    print(f"# written to {out}/{name}.toml and {name}_psd_fit.png")
    return 0


def add_parser(subparsers):
    """Register ``trackride terrain`` (action ``fit``) on an argparse ``subparsers`` object."""
    p = subparsers.add_parser("terrain", help="fit a terrain file to a measured profile (TOML + PSD plot)")
    p.add_argument("action", choices=("fit",), help="fit: fit a terrain model to a profile CSV")
    p.add_argument("profile", help="CSV with a header and two columns: distance, elevation")
    p.add_argument("--distance-unit", default="m", choices=tuple(UNITS), help="unit of the distance column (default m)")
    p.add_argument("--elevation-unit", default="m", choices=tuple(UNITS),
                   help="unit of the elevation column (default m)")
    p.add_argument("--band", help="spatial-frequency band 'n1,n2' [cycles/m] to fit (default: the measured range)")
    p.add_argument("--segment", type=float, help="Welch segment length [m] (default 1/8 of the profile)")
    p.add_argument("--out", default="terrain", help="output directory (default terrain)")
    p.set_defaults(func=cmd_terrain, out_kind="dir")
    return p
