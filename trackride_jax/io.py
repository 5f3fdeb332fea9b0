"""Files at the edge of the package: TOML vehicle files and atomically written outputs.

Vehicle files are TOML with the :class:`~trackride_jax.Vehicle` field names at top level, SI
units (an optional ``name`` string is allowed)::

    name = "paper vehicle"
    hull_mass = 25000.0            # kg, half-vehicle sprung mass
    hull_pitch_inertia = 190890.0  # kg m^2
    wheel_mass = 450.0             # kg, scalar or one value per wheel
    wheel_x = [-1.727, -0.859, 0.01, 0.835, 1.67, 2.48, 3.29]  # m from the C.G., rearwards +
    k_s = 115675.0                 # N/m
    c_s = 22520.0                  # N s/m
    k_w = 918000.0                 # N/m
    k_tt = 65672.0                 # N/m
    lags = [0.0, 0.848, 1.717, 2.542, 3.377, 4.187, 4.997]  # m, optional
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from ._errors import InvalidParameterError
from .model._vehicle import VEHICLE_FIELDS, Vehicle

_REQUIRED = tuple(f for f in VEHICLE_FIELDS if f != "lags")


class VehicleFileError(InvalidParameterError):
    """A vehicle file that cannot be read or describes an invalid vehicle."""


def load_vehicle(path) -> Vehicle:
    """Read a vehicle from a TOML file (format in the module docstring).

    Raises:
        VehicleFileError: unreadable or malformed file, unknown or missing field, or a field
            with an invalid value; the message names the file and the field.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise VehicleFileError(f"vehicle file {path}: cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise VehicleFileError(f"vehicle file {path}: not valid TOML ({exc})") from None
    data.pop("name", None)
    unknown = sorted(set(data) - set(VEHICLE_FIELDS))
    if unknown:
        raise VehicleFileError(
            f"vehicle file {path}: unknown field(s) {unknown}; valid fields are {list(VEHICLE_FIELDS)}")
    missing = [f for f in _REQUIRED if f not in data]
    if missing:
        raise VehicleFileError(f"vehicle file {path}: missing field(s) {missing}")
    for name, value in data.items():
        values = value if isinstance(value, list) else [value]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise VehicleFileError(
                f"vehicle file {path}: field '{name}' must be a number or a list of numbers "
                f"[{VEHICLE_FIELDS[name][1]}], got {value!r}")
    try:
        return Vehicle(**data)
    except InvalidParameterError as exc:
        raise VehicleFileError(f"vehicle file {path}: {exc}") from None


def _toml_value(value) -> str:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(repr(float(v)) for v in arr) + "]"


def vehicle_to_toml(vehicle: Vehicle, name: str | None = None) -> str:
    """The TOML text of a (concrete) vehicle, readable by :func:`load_vehicle`."""
    lines = []
    if name:
        lines.append(f"name = {name!r}".replace("'", '"'))
    for field, value in vehicle.to_dict().items():
        unit = VEHICLE_FIELDS[field][1]
        lines.append(f"{field} = {_toml_value(value)}  # {unit}")
    return "\n".join(lines) + "\n"


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file in the same folder, then rename.

    An interrupted write leaves the previous file (or none), never half of one.
    """
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path, data: bytes) -> None:
    """Bytes version of :func:`atomic_write_text`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_vehicle(path, vehicle: Vehicle, name: str | None = None) -> None:
    """Write a vehicle as TOML, atomically."""
    atomic_write_text(path, vehicle_to_toml(vehicle, name))


def csv_text(header, rows) -> str:
    """CSV text from a header and rows of numbers (full float64 precision)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    return buf.getvalue()


def write_csv(path, header, rows) -> None:
    """Write a CSV file atomically (see :func:`csv_text`)."""
    atomic_write_text(path, csv_text(header, rows))


def save_figure(fig, path, dpi: int = 120) -> None:
    """Save a matplotlib figure as PNG atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
