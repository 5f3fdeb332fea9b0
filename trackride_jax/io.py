"""Files at the edge of the package: TOML vehicle files and atomically written outputs.

Vehicle files are TOML with the model's parameter names (its schema, ``model.parameters``) at
top level, SI units, an optional ``name`` string and an optional ``model`` key naming the model
(a registered :class:`~trackride_jax.VehicleModel`'s ``model_name``; default ``"pitch_plane"``,
the 2+N :class:`~trackride_jax.Vehicle`, whose fields are)::

    name = "paper vehicle"
    model = "pitch_plane"          # optional
    hull_mass = 25000.0            # kg, half-vehicle sprung mass
    hull_pitch_inertia = 190890.0  # kg m^2
    wheel_mass = 450.0             # kg, scalar or one value per wheel
    wheel_x = [-1.727, -0.859, 0.01, 0.835, 1.67, 2.48, 3.29]  # m from the C.G., rearwards +
    k_s = 115675.0                 # N/m
    c_s = 22520.0                  # N s/m
    k_w = 918000.0                 # N/m
    k_tt = 65672.0                 # N/m
    lags = [0.0, 0.848, 1.717, 2.542, 3.377, 4.187, 4.997]  # m, optional
    preload = 30000.0              # N, optional: spring force at the rebound stop (default 0)

An optional ``[suspension]`` table holds nonlinear suspension elements (read by
:func:`load_suspension`, ignored by :func:`load_vehicle`; see ``model._suspension_elements``)::

    [suspension.damper]            # piecewise-linear damper curve, replaces c_s
    c_bump = 11260.0               # N s/m, bump (compression) slope
    c_rebound = 33780.0            # N s/m, rebound (extension) slope
    v_knee_rebound = 0.5           # m/s, optional blow-off knee (default inf: none)
    c_rebound_blowoff = 8000.0     # N s/m, optional slope beyond the knee
    [suspension.bump_stop]         # optional
    clearance = 0.1                # m of compression from the static position
    rate = 5.0e5                   # N/m at contact
    progression = 0.0              # N/m^2, optional

Terrain files are TOML too, with a ``model`` key and that model's fields (SI units; an
optional ``name``)::

    model = "first_order"          # Terrain: sigma2 [m^2], alpha [rad/m]
    sigma2 = 0.01
    alpha = 1.5

    model = "iso8608"              # ISO8608Terrain: class (A-H) or gd_n0 [m^3], waviness, band
    class = "D"                    # or gd_n0 = 1.024e-3
    waviness = 2.0                 # or [w1, w2]
    band = [0.05, 3.0]             # cycles/m, optional (default 0.01-3)

    model = "exponential"          # ExponentialTerrain: c [m^2], a [rad/m], one value per component
    c = [0.004, 0.0005]
    a = [0.3, 2.5]
    # noise_intensity = [[...], ...]  # m^2 rad/m, (K, K), optional: correlated (signed) components
    # band = [0.0195, 1.25]        # cycles/m, optional: the band a fitted spectrum follows

A ``[coherence]`` table makes the terrain two-track (:class:`~trackride_jax.TwoTrackTerrain`, for
a two-track vehicle): both tracks have the spectrum above, and the coherence between them is::

    [coherence]
    model = "isotropic"            # or "identical", "independent", "ammon_bormann"
    gauge = 2.7                    # m, the track gauge (the vehicle's)
    # waviness = 2.0               # isotropic, optional (default: an ISO 8608 terrain's slope)
    # omega_p = 3.0, p = 1.3, w = 2.0, a = 1.0   # ammon_bormann (a optional, default 1)
    # tolerance = 0.005            # optional: the fits' largest relative PSD error

A two-track vehicle file (``model = "two_track"``, :class:`~trackride_jax.TwoTrackVehicle`) gives
per-unit values as a scalar, one value per station (both sides alike) or ``[[left], [right]]``,
and may name hull stations in a ``[stations]`` table (``driver = [x, y, z]`` [m] from the C.G.:
x rearwards +, y to the right +, z up +), which the output functions take by name.
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import io
import os
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from ._errors import InvalidParameterError
from .model._protocol import VEHICLE_MODELS, is_vehicle_model, vehicle_model_class
from .model._vehicle import Vehicle

DEFAULT_VEHICLE_MODEL = Vehicle.model_name
"""The model a vehicle file without a ``model`` key describes (the 2+N pitch-plane model)."""


def _all_numbers(value, nested: bool = False) -> bool:
    """True for a TOML number or a list of numbers (a TOML boolean is not a number); ``nested``:
    also a list of such lists (a two-track vehicle's [[left], [right]])."""
    values = value if isinstance(value, list) else [value]
    if nested and values and all(isinstance(v, list) for v in values):
        return all(v and _all_numbers(v) for v in values)
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _read_text(path: Path, what: str, error) -> str:
    """The text of a UTF-8 input file, newlines made ``\\n``; errors name the file and, for bytes that
    are not UTF-8 (a file saved as Latin-1 or Windows-1252), the first one's offset, line and column."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{what} {path}: cannot be read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        start = raw.rfind(b"\n", 0, exc.start) + 1  # the bytes before exc.start are valid UTF-8
        line = raw.count(b"\n", 0, exc.start) + 1
        column = len(raw[start:exc.start].decode("utf-8")) + 1
        raise error(f"{what} {path}: not UTF-8 text: byte 0x{raw[exc.start]:02x} at byte offset {exc.start} "
                    f"(line {line}, column {column}: {exc.reason}); save the file as UTF-8") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # as Path.read_text's universal newlines


def _read_toml(path: Path, what: str, error) -> dict:
    """The TOML table of a vehicle or terrain file, its optional ``name`` dropped; errors name the file."""
    text = _read_text(path, what, error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {path}: not valid TOML ({exc})") from None
    data.pop("name", None)
    return data


def file_label(path) -> str:
    """A short label for a vehicle or terrain file in legends and tables: its ``name`` string when
    it has a non-empty one, else the file name without its suffix. The file is not checked here
    (an unreadable file, or one that is not TOML, gives the file name)."""
    path = Path(path)
    try:
        name = tomllib.loads(_read_text(path, "file", InvalidParameterError)).get("name")
    except (InvalidParameterError, tomllib.TOMLDecodeError):
        name = None
    return name.strip() if isinstance(name, str) and name.strip() else path.stem


class VehicleFileError(InvalidParameterError):
    """A vehicle file that cannot be read or describes an invalid vehicle."""


class TerrainFileError(InvalidParameterError):
    """A terrain file that cannot be read or describes an invalid terrain model."""


TERRAIN_FILE_MODELS = {
    "first_order": {"sigma2": "m^2", "alpha": "rad/m"},
    "iso8608": {"class": "A-H", "gd_n0": "m^3", "waviness": "1", "band": "cycles/m", "tolerance": "1"},
    "exponential": {"c": "m^2", "a": "rad/m", "noise_intensity": "m^2 rad/m", "band": "cycles/m"},
}
"""Terrain-file ``model`` -> its fields and units."""


def load_terrain(path):
    """Read a terrain model from a TOML file (format in the module docstring): a single-track
    terrain model, or with a ``[coherence]`` table a :class:`~trackride_jax.TwoTrackTerrain` (both
    tracks with the file's single-track spectrum, the coherence between them).

    Raises:
        TerrainFileError: unreadable, not UTF-8 or malformed file, unknown model or field, missing
            field, or an invalid value; the message names the file and the field (or the position).
    """
    path = Path(path)
    data = _read_toml(path, "terrain file", TerrainFileError)
    coherence = data.pop("coherence", None)
    single = _single_terrain(path, data)
    if coherence is None:
        return single
    return _two_track_terrain(path, single, coherence)


COHERENCE_FILE_FIELDS = {"model": "name", "gauge": "m", "waviness": "1", "omega_p": "rad/m m^a", "p": "1", "w": "1",
                         "a": "1", "tolerance": "1"}
"""Fields of a terrain file's ``[coherence]`` table (a two-track terrain) and their units."""


def _two_track_terrain(path, single, table):
    """The :class:`~trackride_jax.TwoTrackTerrain` of a terrain file's ``[coherence]`` table."""
    from .model._two_track_terrain import COHERENCE_MODELS, AmmonBormannCoherence, IsotropicCoherence, TwoTrackTerrain

    if not isinstance(table, dict):
        raise TerrainFileError(f"terrain file {path}: coherence must be a table ([coherence] with model and gauge), "
                               f"got {table!r}")
    unknown = sorted(set(table) - set(COHERENCE_FILE_FIELDS))
    if unknown:
        raise TerrainFileError(f"terrain file {path}: unknown field(s) {unknown} in [coherence]; valid fields are "
                               f"{list(COHERENCE_FILE_FIELDS)}")
    model = table.get("model")
    if model not in COHERENCE_MODELS:
        raise TerrainFileError(f"terrain file {path}: [coherence] model must be one of {list(COHERENCE_MODELS)}, "
                               f"got {model!r}")
    if "gauge" not in table:
        raise TerrainFileError(f"terrain file {path}: [coherence] needs gauge, the track gauge [m] (the vehicle's)")
    for name, value in table.items():
        if name != "model" and not (_all_numbers(value) and not isinstance(value, list)):
            raise TerrainFileError(f"terrain file {path}: [coherence] field {name!r} must be a number "
                                   f"[{COHERENCE_FILE_FIELDS[name]}], got {value!r}")
    own = {"isotropic": ("waviness",), "ammon_bormann": ("omega_p", "p", "w", "a")}.get(model, ())
    stray = sorted(set(table) - {"model", "gauge", "tolerance", *own})
    if stray:
        raise TerrainFileError(f"terrain file {path}: [coherence] field(s) {stray} do not belong to model {model!r}")
    try:
        if model == "isotropic":
            coherence = IsotropicCoherence(table.get("waviness"))
        elif model == "ammon_bormann":
            missing = [f for f in ("omega_p", "p", "w") if f not in table]
            if missing:
                raise TerrainFileError(f"terrain file {path}: [coherence] model 'ammon_bormann' needs {missing}")
            coherence = AmmonBormannCoherence(table["omega_p"], table["p"], table["w"], table.get("a", 1.0))
        else:
            coherence = COHERENCE_MODELS[model]()
        kw = {"tolerance": table["tolerance"]} if "tolerance" in table else {}
        return TwoTrackTerrain(single, coherence, gauge=table["gauge"], **kw)
    except TerrainFileError:
        raise
    except (InvalidParameterError, TypeError, ValueError) as exc:
        raise TerrainFileError(f"terrain file {path}: [coherence]: {exc}") from None


def _single_terrain(path, data):
    """The single-track terrain model of a terrain file's top-level fields."""
    from .model._exponential import ExponentialTerrain
    from .model._iso8608 import ISO8608Terrain
    from .model._terrain import Terrain

    model = data.pop("model", None)
    if model not in TERRAIN_FILE_MODELS:
        raise TerrainFileError(f"terrain file {path}: model must be one of {list(TERRAIN_FILE_MODELS)}, got {model!r}")
    fields = TERRAIN_FILE_MODELS[model]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise TerrainFileError(f"terrain file {path}: unknown field(s) {unknown} for model {model!r}; valid fields "
                               f"are {['name', 'model', *fields]}")
    required = {"first_order": ("sigma2", "alpha"), "exponential": ("c", "a"), "iso8608": ()}[model]
    missing = [f for f in required if f not in data]
    if model == "iso8608" and ("class" in data) == ("gd_n0" in data):
        missing.append("class or gd_n0 (exactly one)")
    if missing:
        raise TerrainFileError(f"terrain file {path}: missing field(s) {missing} for model {model!r}")
    for name, value in data.items():  # the numeric fields, named by the file's own words before any conversion
        if name in ("name", "class", "noise_intensity"):
            continue
        if value == [] or not _all_numbers(value):
            raise TerrainFileError(f"terrain file {path}: field {name!r} must be a number or a non-empty list of "
                                   f"numbers, got {value!r}")
    q = data.get("noise_intensity")
    if q is not None and not (isinstance(q, list) and all(isinstance(r, list) for r in q)):
        raise TerrainFileError(f"terrain file {path}: field 'noise_intensity' must be a list of rows (a K x K "
                               f"matrix) [m^2 rad/m], got {q!r}")
    try:
        if model == "first_order":
            return Terrain(data["sigma2"], data["alpha"])
        if model == "exponential":
            return ExponentialTerrain(data["c"], data["a"], q, band=data.get("band"))
        kw = {k: data[k] for k in ("waviness", "band", "tolerance") if k in data}
        return ISO8608Terrain(data["class"] if "class" in data else data["gd_n0"], **kw)
    except (InvalidParameterError, TypeError, ValueError) as exc:
        raise TerrainFileError(f"terrain file {path}: {exc}") from None


def profile_header(path) -> list[str]:
    """The column names of a CSV profile's header line (stripped; ``[]`` for an empty file).

    Raises:
        TerrainFileError: the file cannot be read.
    """
    path = Path(path)
    try:
        with path.open() as f:
            first = f.readline()
    except OSError as exc:
        raise TerrainFileError(f"profile file {path}: cannot be read ({exc.strerror})") from None
    return [p.strip() for p in first.split(",")] if first.strip() else []


PROFILE_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254, "ft": 0.3048}
"""Length units a profile's columns may be given in, by name -> metres per unit (the inch and the
foot as defined in 1959: 0.0254 m and 0.3048 m)."""


def _metres_per_unit(name, unit) -> float:
    """A unit as metres per unit: a name of ``PROFILE_UNITS`` or a positive finite number."""
    if isinstance(unit, str):
        if unit not in PROFILE_UNITS:
            raise InvalidParameterError(f"{name} must be a unit name {list(PROFILE_UNITS)} or metres per unit (a "
                                        f"positive number), got {unit!r}")
        return PROFILE_UNITS[unit]
    try:
        value = float(unit)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a unit name {list(PROFILE_UNITS)} or metres per unit (a "
                                    f"positive number), got {unit!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise InvalidParameterError(f"{name} must be positive and finite (metres per unit, e.g. 1e-3 or 'mm'), "
                                    f"got {unit!r}")
    return value


def load_profile(path, distance_unit=1.0, elevation_unit=1.0):
    """(distance [m], elevation [m]) from a CSV profile: a header line, then two numeric columns
    (distance, elevation), each in its unit: a name of ``PROFILE_UNITS`` (``"mm"``) or metres per
    unit (e.g. 1e-3 for mm).

    Raises:
        TerrainFileError: unreadable or not UTF-8 file, wrong column count, non-numeric or missing
            values (the message names the file and the line).
        InvalidParameterError: a unit that is not a known name or a positive number.
    """
    factors = _metres_per_unit("distance_unit", distance_unit), _metres_per_unit("elevation_unit", elevation_unit)
    data = _profile_columns(path, (2,))
    return data[:, 0] * factors[0], data[:, 1] * factors[1]


def load_course_profile(path, distance_unit=1.0, elevation_unit=1.0):
    """(distance [m] (n,), elevation [m] (n,) or (n, 2)) from a CSV course: a header line, then
    distance and one elevation column (one track) or two (left and right track), in the units of
    :func:`load_profile`. Raises as :func:`load_profile`."""
    factors = _metres_per_unit("distance_unit", distance_unit), _metres_per_unit("elevation_unit", elevation_unit)
    data = _profile_columns(path, (2, 3))
    elevation = data[:, 1] if data.shape[1] == 2 else data[:, 1:]
    return data[:, 0] * factors[0], elevation * factors[1]


def _profile_columns(path, counts):
    """The numeric rows of a CSV profile with one of ``counts`` columns (every row the same)."""
    path = Path(path)
    lines = _read_text(path, "profile file", TerrainFileError).splitlines()
    rows, width = [], None
    what = "2 columns (distance, elevation)" if counts == (2,) else \
        "2 or 3 columns (distance, elevation [, second track])"
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) not in counts:
            raise TerrainFileError(f"profile file {path}, line {k}: expected {what}, got {len(parts)}")
        if width is not None and len(parts) != width:
            raise TerrainFileError(f"profile file {path}, line {k}: expected {width} columns as above, got {len(parts)}")
        width = len(parts)
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise TerrainFileError(f"profile file {path}, line {k}: not a number in {line.strip()!r}") from None
    if not rows:
        raise TerrainFileError(f"profile file {path}: no data rows after the header")
    return np.asarray(rows)


def terrain_to_toml(terrain, name: str | None = None) -> str:
    """The TOML text of a concrete terrain model, readable by :func:`load_terrain`
    (``Terrain``, ``ISO8608Terrain``; any other model is written by its exponential components)."""
    from .model._iso8608 import ISO8608Terrain
    from .model._terrain import Terrain

    lines = [f"name = {name!r}".replace("'", '"')] if name else []
    if type(terrain) is Terrain:
        lines += ['model = "first_order"', f"sigma2 = {_toml_value(terrain.sigma2)}  # m^2",
                  f"alpha = {_toml_value(terrain.alpha)}  # rad/m"]
    elif isinstance(terrain, ISO8608Terrain):
        lines += ['model = "iso8608"', f"gd_n0 = {_toml_value(terrain.gd_n0)}  # m^3 at n0 = 0.1 cycles/m",
                  f"waviness = {_toml_value(terrain.waviness)}", f"band = {_toml_value(terrain.band)}  # cycles/m",
                  f"tolerance = {_toml_value(terrain._shape[2])}"]
    else:
        c, a = terrain.exponential_components()
        if np.iscomplexobj(c) or np.iscomplexobj(a):
            raise InvalidParameterError(f"{type(terrain).__name__} has oscillatory (complex) components, which a "
                                        f"terrain file cannot hold; save the model it was built from instead")
        lines += ['model = "exponential"', f"c = {_toml_value(np.atleast_1d(c))}  # m^2",
                  f"a = {_toml_value(np.atleast_1d(a))}  # rad/m"]
        q = terrain.noise_intensity()
        if q is not None:
            rows = ",\n    ".join(_toml_value(row) for row in np.asarray(q))
            lines.append(f"noise_intensity = [\n    {rows},\n]  # m^2 rad/m: correlated components")
        band = getattr(terrain, "band", None)
        if band is not None:
            lines.append(f"band = {_toml_value(band)}  # cycles/m: the band the spectrum follows")
    return "\n".join(lines) + "\n"


def save_terrain(path, terrain, name: str | None = None) -> None:
    """Write a terrain file atomically (see :func:`trackride_jax.io.terrain_to_toml`)."""
    atomic_write_text(path, terrain_to_toml(terrain, name))


def load_vehicle(path) -> Vehicle:
    """Read a vehicle from a TOML file (format in the module docstring).

    Raises:
        VehicleFileError: unreadable, not UTF-8 or malformed file, unknown or missing field, or a
            field with an invalid value; the message names the file and the field (or the position).
    """
    path = Path(path)
    data = _read_toml(path, "vehicle file", VehicleFileError)
    data.pop("suspension", None)  # nonlinear elements: load_suspension reads them
    model = data.pop("model", DEFAULT_VEHICLE_MODEL)
    try:
        cls = vehicle_model_class(model)
    except InvalidParameterError:
        raise VehicleFileError(f"vehicle file {path}: unknown model {model!r}; known models are "
                               f"{sorted(VEHICLE_MODELS)} (a model of your own is known once its class, "
                               "decorated with @register_vehicle_model, is defined in the process that reads "
                               "the file: in Python, not through the trackride command)") from None
    extra = {}
    if "stations" in data:  # named hull stations (x, y, z) [m], for a model whose stations are points
        stations = data.pop("stations")
        if getattr(cls, "station_axes", 1) != 3:
            raise VehicleFileError(f"vehicle file {path}: a [stations] table is for a model with stations (x, y, z) "
                                   f"(model = \"two_track\"); model {model!r} takes stations as x along the hull")
        if not isinstance(stations, dict):
            raise VehicleFileError(f"vehicle file {path}: stations must be a table of name = [x, y, z] [m], "
                                   f"got {stations!r}")
        for name, value in stations.items():
            if not (isinstance(value, list) and len(value) == 3 and _all_numbers(value)):
                raise VehicleFileError(f"vehicle file {path}: station {name!r} must be [x, y, z], three numbers [m] "
                                       f"from the C.G. (x rearwards +, y to the right +, z up +), got {value!r}")
        extra["stations"] = stations
    schema = cls.parameters
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise VehicleFileError(
            f"vehicle file {path}: unknown field(s) {unknown}; valid fields are {['name', 'model', *schema]}")
    missing = [f for f in schema if f not in cls.optional_parameters and f not in data]
    if missing:
        raise VehicleFileError(f"vehicle file {path}: missing field(s) {missing}")
    per_side = getattr(cls, "n_tracks", 1) == 2
    for name, value in data.items():
        if not _all_numbers(value, nested=per_side):
            raise VehicleFileError(
                f"vehicle file {path}: field '{name}' must be a number or a list of numbers "
                f"{'(or [[left], [right]]) ' if per_side else ''}[{schema[name].unit}], got {value!r}")
    try:
        return cls(**data, **extra)
    except InvalidParameterError as exc:
        raise VehicleFileError(f"vehicle file {path}: {exc}") from None


def load_suspension(path):
    """Read the ``[suspension]`` table of a vehicle file as a :class:`~trackride_jax.NonlinearSuspension`.

    Raises:
        VehicleFileError: unreadable file, no ``[suspension]`` table, or a bad entry in it (the
            message names the file and the entry); per-wheel lengths are checked against the
            vehicle's wheels by :func:`~trackride_jax.linearise`.
    """
    from .model._suspension_elements import suspension_from_table

    path = Path(path)
    data = _read_toml(path, "vehicle file", VehicleFileError)
    if "suspension" not in data:
        raise VehicleFileError(f"vehicle file {path}: no [suspension] table (e.g. [suspension.damper] with c_bump "
                               "and c_rebound [N s/m])")
    try:
        return suspension_from_table(data["suspension"])
    except InvalidParameterError as exc:
        raise VehicleFileError(f"vehicle file {path}: {exc}") from None


def _toml_value(value) -> str:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(repr(float(v)) for v in arr) + "]"


def vehicle_to_toml(vehicle: Vehicle, name: str | None = None, suspension=None) -> str:
    """The TOML text of a (concrete) vehicle, readable by :func:`load_vehicle` (and with a
    ``suspension``, a :class:`~trackride_jax.NonlinearSuspension`, its ``[suspension]`` table,
    readable by :func:`load_suspension`).

    Raises:
        InvalidParameterError: ``vehicle`` is not a vehicle model (e.g. the arguments of
            :func:`save_vehicle` swapped: it takes the path first) or is a stack of designs.
    """
    if not is_vehicle_model(vehicle):
        raise InvalidParameterError(
            f"vehicle must be a vehicle model (trackride_jax.Vehicle or another VehicleModel), got "
            f"{type(vehicle).__name__} {vehicle!r:.60}; save_vehicle takes (path, vehicle)")
    if vehicle.batch_shape:
        raise InvalidParameterError(
            f"vehicle must be one design to write as a file, got a stack of designs of shape {vehicle.batch_shape}")
    lines = []
    if name:
        lines.append(f"name = {name!r}".replace("'", '"'))
    lines.append(f'model = "{vehicle.model_name}"')
    for field, value in vehicle.to_dict().items():
        unit = vehicle.parameters[field].unit
        lines.append(f"{field} = {_toml_value(value)}  # {unit}")
    stations = getattr(vehicle, "named_stations", {})
    if stations:
        lines += ["", "[stations]  # (x, y, z) m from the C.G.: x rearwards +, y to the right +, z up +"]
        lines += [f"{name} = {_toml_value(xyz)}" for name, xyz in stations.items()]
    text = "\n".join(lines) + "\n"
    if suspension is not None:
        from .model._suspension_elements import suspension_to_toml

        text += suspension_to_toml(suspension)
    return text


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file in the same folder, then rename.

    An interrupted write leaves the previous file (or none), never half of one.
    """
    atomic_write_bytes(path, text.encode())


class OutputPathError(InvalidParameterError):
    """An output path that cannot be written (named with the option it came from)."""


def _is_standard_output(path: Path) -> bool:
    """True when ``path`` (following links) is the file this process's standard output is open on,
    e.g. /dev/stdout or /proc/self/fd/1 redirected to a file: written as ``-``, never replaced."""
    import sys

    try:
        return os.path.samestat(os.stat(path), os.fstat(sys.stdout.fileno()))
    except (OSError, ValueError, AttributeError):  # no such file, or no real stdout (captured)
        return False


def _through_links(path: Path) -> Path:
    """The file a symlink chain ends at (a link to a regular file keeps being a link: the file it
    names is replaced atomically, not the link); ``path`` itself when it is no link."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _is_special(path: Path) -> bool:
    """True for an existing non-regular, non-directory target (FIFO, character device, or a
    symlink to one, e.g. /dev/stdout): written in place, never replaced."""
    try:
        return path.exists() and not path.is_file() and not path.is_dir()
    except OSError:
        return False


def _probe_directory(directory: Path, option: str, shown) -> None:
    """Create ``directory`` (and parents) if needed and check a file can be created in it."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputPathError(f"{option}: {shown} is not a directory") from None
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot create directory {directory} ({exc.strerror})") from None
    if not directory.is_dir():
        raise OutputPathError(f"{option}: {shown} is not a directory")
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".trackride-probe-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot write into {directory} ({exc.strerror})") from None


def check_output_file(path, option: str = "--out"):
    """Check, before any work, that a single output file can be written; returns the target.

    ``"-"`` is standard output (returned as ``"-"``), and so is a path that is the file standard
    output is open on (``/dev/stdout`` redirected to a file); an existing FIFO or character device
    (or a symlink to one) is written in place; a symlink to a regular file keeps being a link (the
    file it names is what is replaced); otherwise the file is written atomically and its folder
    must exist or be creatable and be writable. Raises :class:`OutputPathError` naming ``option``.
    """
    if str(path) == "-" or _is_standard_output(Path(path)):
        return "-"
    target = _through_links(Path(path))
    if _is_special(target):
        if not os.access(target, os.W_OK):
            raise OutputPathError(f"{option}: {target} is not writable")
        return target
    if target.is_dir():
        raise OutputPathError(f"{option}: {target} is a directory; give a file name (or - for standard output)")
    _probe_directory(target.parent, option, target.parent)
    return target


def check_output_dir(path, option: str = "--out") -> Path:
    """Check, before any work, that an output directory exists or can be created and is writable.

    Raises :class:`OutputPathError` naming ``option`` (e.g. an existing file, ``-``, /proc).
    """
    if str(path) == "-":
        raise OutputPathError(f"{option}: this command writes several files, so {option} must be a directory "
                              "('-', standard output, is for the single-file outputs of `trackride rms`)")
    target = Path(path)
    _probe_directory(target, option, target)
    return target


def _write_all(stream, data: bytes) -> None:
    """Write all of ``data`` to a binary stream (a pipe, a FIFO, standard output) and flush it.

    An unbuffered stream's ``write`` (``sys.stdout.buffer`` under ``PYTHONUNBUFFERED=1`` or
    ``python -u``: the raw file) returns the bytes the kernel took when the reader of a pipe
    leaves in the middle or a signal interrupts it (73 728 of 600 000 bytes here, no error), so one
    call could end a command with status 0 and half its CSV; the loop writes the rest, and the next
    write raises ``BrokenPipeError`` (status 141 in the CLI)."""
    view = memoryview(data)
    while view:
        written = stream.write(view)
        if not written:  # 0 (or None: a non-blocking stream that took nothing): never loop on it
            raise BrokenPipeError(32, "the output stream took no more data")
        view = view[written:]
    stream.flush()


def atomic_write_bytes(path, data: bytes) -> None:
    """Bytes version of :func:`atomic_write_text`.

    ``"-"`` writes to standard output, as does a path that is the file standard output is open
    on (``/dev/stdout`` redirected to a file: writing the link's target by rename would replace
    /dev/stdout itself); an existing FIFO or character device (or a symlink to one) is written
    in place and never replaced; a symlink to a regular file stays a link (its target is replaced).
    """
    if str(path) == "-" or _is_standard_output(Path(path)):
        import sys

        sys.stdout.flush()
        _write_all(sys.stdout.buffer, data)
        return
    path = _through_links(Path(path))
    if _is_special(path):
        with open(path, "wb") as fh:
            _write_all(fh, data)
        return
    if path.is_dir():
        raise OutputPathError(f"cannot write {path}: it is a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputPathError(f"cannot write {path} ({exc.strerror})") from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        staged = _FILE_SET.get()
        if staged is None:
            os.replace(tmp, path)
        else:  # inside file_set(): renamed with the rest of the set
            earlier = staged.pop(path, None)
            if earlier is not None:  # the same file twice in one set: the last write wins
                with contextlib.suppress(OSError):
                    os.unlink(earlier)
            staged[path] = tmp
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


_FILE_SET: contextvars.ContextVar = contextvars.ContextVar("trackride_file_set", default=None)
"""The open :func:`file_set`'s staged files (final path -> temporary), or None outside one."""


@contextlib.contextmanager
def file_set():
    """Write a set of output files all or nothing.

    Inside the block every atomic write of this module (:func:`atomic_write_bytes`,
    :func:`atomic_write_text`, :func:`write_csv`, :func:`save_figure`, :func:`save_vehicle`,
    :func:`save_terrain`) goes to a temporary file next to its target and stays there; when the
    block ends normally the temporaries are renamed into place, one rename per file; when it
    raises (an error while computing or writing a later file, a full disk, Ctrl-C) every
    temporary is removed and the targets are untouched. So a failure leaves the previous set of
    files (or none), never part of a new set. Standard output and special files (FIFOs, devices)
    are written at once, as outside a set. A set inside another joins the outer one. A file
    written in the block reads back its previous content until the block ends.
    """
    if _FILE_SET.get() is not None:  # nested: the outer set commits
        yield
        return
    staged: dict = {}
    token = _FILE_SET.set(staged)
    try:
        yield
    except BaseException:
        _FILE_SET.reset(token)
        _discard(staged.values())
        raise
    _FILE_SET.reset(token)
    items = list(staged.items())
    for k, (path, tmp) in enumerate(items):
        try:
            os.replace(tmp, path)
        except BaseException as exc:
            _discard(t for _, t in items[k:])
            if isinstance(exc, OSError):
                raise OutputPathError(f"cannot write {path} ({exc.strerror})") from None
            raise


def _discard(temporaries) -> None:
    for tmp in temporaries:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_vehicle(path, vehicle: Vehicle, name: str | None = None, suspension=None) -> None:
    """Write a vehicle (and optionally its nonlinear ``suspension`` table) as TOML, atomically."""
    atomic_write_text(path, vehicle_to_toml(vehicle, name, suspension))


def csv_text(header, rows, comments=()) -> str:
    """CSV text from a header and rows of numbers (full float64 precision), after ``# comment``
    lines (provenance: readers skip them with ``comment="#"`` in pandas, ``comments="#"`` in numpy)."""
    buf = io.StringIO()
    for line in comments:
        buf.write(f"# {line}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    return buf.getvalue()


def write_csv(path, header, rows, comments=()) -> None:
    """Write a CSV file atomically (see :func:`csv_text`)."""
    atomic_write_text(path, csv_text(header, rows, comments))


def save_figure(fig, path, dpi: int = 120) -> None:
    """Save a matplotlib figure as PNG atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
