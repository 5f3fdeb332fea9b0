"""The 3-D two-track vehicle: hull bounce, pitch and roll on N road wheels per side.

Conventions (used by every function of this module and of ``model._two_track_terrain``):

* Axes from the hull centre of gravity: x rearwards +, y to the right +, z up + (a right-handed
  frame). ``wheel_x[i]`` is the x of road-wheel station i [m] (the same on both sides, leading
  station first, strictly increasing, as :class:`~trackride_jax.Vehicle`'s ``wheel_x``).
* Track gauge B [m]: the distance between the two track centre lines. The left track runs at
  y = -B/2, the right one at y = +B/2, and each suspension unit acts on the hull at its track's
  centre line.
* q = [y_h, theta_h, phi_h, y_L1, y_R1, y_L2, y_R2, ..., y_LN, y_RN]: hull bounce y_h [m] (up +),
  hull pitch theta_h [rad] and hull roll phi_h [rad], then the wheel heights [m] (up +), left and
  right wheel of each station next to each other. The vertical displacement of the hull point
  (x, y) is y_h + x theta_h + y phi_h (small angles): theta_h > 0 lifts the rear (the 2+N
  model's sign, so the pitch-plane numbers carry over), phi_h > 0 lifts the right side (a
  right-handed rotation about the rearward x axis).
* Suspension deflection of unit (side s, station i), compression +:
  d = y_h + x_i theta_h + y_s phi_h - y_si, y_s = -B/2 (left) or +B/2 (right); spring
  k_s d, damper c_s d', contact force k_w (h - y_si) (more load +), h the terrain height under
  the wheel (up +).
* Contacts (terrain inputs) in the order of q's wheels, L1, R1, L2, R2, ...: labels ``"L1"``
  (leading left wheel), ``"R1"``, ...; track 0 = left, 1 = right. Each contact's lag is its
  station's distance behind the leading station, so the lags are non-decreasing with a zero
  step from each left wheel to the right wheel beside it (the covariance kernels accept it:
  that exponential is the identity).
* Per-unit parameters (wheel_mass, k_s, c_s, k_w, preload) are stored in contact order,
  shape (2N,). The constructor takes a scalar (every unit), an (N,) array (one value per
  station, the same on both sides: a left/right-symmetric vehicle, the default), a (2, N)
  array (left row, right row) or a (2N,) array in contact order. ``k_tt`` (track tension,
  the chain of adjacent wheels of one side as in the 2+N model) is per side, shape (2,).
  A :class:`~trackride_jax.NonlinearSuspension`'s per-wheel values for this model are per
  unit and may be given in the same four ways (``unit_value_shapes``).

Masses: ``hull_mass``, ``hull_pitch_inertia`` and ``hull_roll_inertia`` are the whole hull's.
The 2+N :class:`~trackride_jax.Vehicle` is one side of a vehicle (its ``hull_mass`` is one
side's share of the hull), so the two-track vehicle made of two such sides
(:func:`from_pitch_plane`) has hull mass 2 m_h and pitch inertia 2 I_h and the same wheels on
each side; on identical tracks (coherence 1) it moves exactly as the 2+N model (every
per-side quantity equal) and does not roll.

Accelerations at a hull-fixed station (x, y, z) [m] from the C.G. (small angles, rigid hull;
the roll and pitch axes pass through the C.G.):

* vertical a_z = y_h'' + x theta_h'' + y phi_h'';
* lateral (to the right +) a_y = -z phi_h'' + g phi_h, as an accelerometer fixed to the hull
  reads it: the rotation moves the point sideways by -z phi_h, and the tilted sensor axis
  takes the share g phi_h of gravity;
* fore-aft (rearwards +) a_x = -z theta_h'' + g theta_h (in the forward-positive sense:
  z theta_h'' - g theta_h).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InvalidParameterError, format_value, is_concrete, require_x64
from ._protocol import (
    Contact,
    Coordinate,
    ParameterSpec,
    SecondOrderSystem,
    VehicleModel,
    coordinate_rows,
    register_vehicle_model,
    state_space_of,
)

GRAVITY = 9.80665  # [m/s^2], standard gravity (as model._system)

TWO_TRACK_FIELDS: dict[str, ParameterSpec] = {
    "hull_mass": ParameterSpec("scalar", "kg", "sprung (hull) mass of the whole vehicle"),
    "hull_pitch_inertia": ParameterSpec("scalar", "kg m^2", "hull pitch moment of inertia about the C.G."),
    "hull_roll_inertia": ParameterSpec("scalar", "kg m^2", "hull roll moment of inertia about the C.G."),
    "gauge": ParameterSpec("scalar", "m", "track gauge B: distance between the track centre lines"),
    "wheel_x": ParameterSpec("station", "m", "station position a_i from the C.G., positive rearwards"),
    "wheel_mass": ParameterSpec("wheel", "kg", "road-wheel assembly mass per unit"),
    "k_s": ParameterSpec("wheel", "N/m", "suspension (torsion bar) stiffness per unit"),
    "c_s": ParameterSpec("wheel", "N s/m", "suspension damping per unit"),
    "k_w": ParameterSpec("wheel", "N/m", "wheel + track-pad stiffness per unit"),
    "k_tt": ParameterSpec("side", "N/m", "track-tension spring rate between adjacent wheels, per side"),
    "lags": ParameterSpec("station", "m", "distance of each station behind the leading station"),
    "preload": ParameterSpec("wheel", "N", "suspension spring force at the rebound stop, per unit"),
}
_UNIT_FIELDS = ("wheel_mass", "k_s", "c_s", "k_w", "preload")
HULL_DOF = 3  # y_h, theta_h, phi_h


def _as_f64(name, value):
    try:
        return jnp.asarray(value, dtype=jnp.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be a number or an array of numbers, got {value!r}") from exc


def _per_unit(name, value, n):
    """A per-unit value as shape (2N,) in contact order (L1, R1, L2, R2, ...)."""
    arr = _as_f64(name, value)
    if arr.ndim == 0:
        return jnp.broadcast_to(arr, (2 * n,))
    if arr.shape == (n,):
        return jnp.repeat(arr, 2)
    if arr.shape == (2, n):
        return arr.T.reshape(-1)
    if arr.shape == (2 * n,):
        return arr
    raise InvalidParameterError(
        f"{name} must be a scalar, one value per station (length {n}), a (2, {n}) array (left row, right row) "
        f"or {2 * n} values in contact order (L1, R1, ...), got shape {arr.shape}")


@register_vehicle_model
class TwoTrackVehicle(VehicleModel):
    """Design parameters of the 3-D two-track tracked-vehicle ride model (SI units).

    A rigid hull bouncing, pitching and rolling on two tracks of N road wheels each; every
    wheel with its own mass, suspension spring and damper and track-pad stiffness, and the
    2+N model's track-tension chain on each side. Conventions in the module docstring.

    Build with keywords; per-unit values may be a scalar, one value per station (both sides
    alike, the default symmetric vehicle) or a (2, N) array (left row, right row)::

        TwoTrackVehicle(hull_mass=50000.0, hull_pitch_inertia=381780.0, hull_roll_inertia=59333.0,
                        gauge=2.7, wheel_x=[-1.727, -0.859, 0.01, 0.835, 1.67, 2.48, 3.29],
                        wheel_mass=450.0, k_s=115675.0, c_s=22520.0, k_w=918000.0, k_tt=65672.0)

    Args:
        hull_mass: whole-vehicle sprung mass [kg], > 0.
        hull_pitch_inertia: hull pitch inertia about the C.G. [kg m^2], > 0.
        hull_roll_inertia: hull roll inertia about the C.G. [kg m^2], > 0.
        gauge: track gauge B [m], > 0 (distance between the track centre lines).
        wheel_x: station positions a_i [m] from the C.G., rearwards +, leading first, strictly
            increasing, shape (N,), N >= 2.
        wheel_mass: road-wheel assembly mass [kg], > 0, per unit.
        k_s: suspension stiffness [N/m], >= 0, per unit.
        c_s: suspension damping [N s/m], >= 0, per unit.
        k_w: wheel + track-pad stiffness [N/m], >= 0, per unit.
        k_tt: track-tension spring rate between adjacent wheels [N/m], >= 0: a scalar (both
            sides) or (left, right).
        lags: distance of each station behind the leading one [m], non-decreasing, >= 0,
            shape (N,); None (default): ``wheel_x - wheel_x[0]``.
        preload: suspension spring force at the rebound stop [N], >= 0, per unit; None: 0 N.
        stations: named hull stations, name -> (x, y, z) [m] from the C.G. (x rearwards +, y to
            the right +, z up +), e.g. ``{"driver": (-2.2, -0.6, 0.6)}`` (a vehicle file's
            ``[stations]`` table); the output functions take the names as ``station=``. Static
            (not a parameter: PyTree auxiliary data, kept by ``replace``). None: none.

    Raises:
        InvalidParameterError: a value is non-physical or a shape wrong (values checked when
            concrete; inside ``jit``/``vmap``/``grad`` only shapes).
    """

    model_name = "two_track"
    parameters = TWO_TRACK_FIELDS
    optional_parameters = ("lags", "preload")
    suspension_parameters = ("k_s", "c_s")
    parameter_kinds = {"scalar": 0, "wheel": 1, "station": 1, "side": 1}
    n_tracks = 2
    station_axes = 3  # stations are (x, y, z) [m]

    def __init__(self, *, hull_mass, hull_pitch_inertia, hull_roll_inertia, gauge, wheel_x, wheel_mass, k_s, c_s,
                 k_w, k_tt, lags=None, preload=None, stations=None):
        require_x64()
        object.__setattr__(self, "_stations", _check_named_stations(stations))
        wheel_x = _as_f64("wheel_x", wheel_x)
        if wheel_x.ndim != 1 or wheel_x.shape[0] < 2:
            raise InvalidParameterError(
                f"wheel_x must be a 1-D array of N >= 2 station positions [m], got shape {wheel_x.shape}")
        n = wheel_x.shape[0]
        fields: dict[str, Any] = {"wheel_x": wheel_x}
        for name, value in (("hull_mass", hull_mass), ("hull_pitch_inertia", hull_pitch_inertia),
                            ("hull_roll_inertia", hull_roll_inertia), ("gauge", gauge)):
            arr = _as_f64(name, value)
            if arr.ndim != 0:
                raise InvalidParameterError(f"{name} must be a scalar [{TWO_TRACK_FIELDS[name].unit}], "
                                            f"got shape {arr.shape}")
            fields[name] = arr
        for name, value in (("wheel_mass", wheel_mass), ("k_s", k_s), ("c_s", c_s), ("k_w", k_w),
                            ("preload", preload)):
            fields[name] = None if value is None else _per_unit(name, value, n)
        tt = _as_f64("k_tt", k_tt)
        if tt.ndim == 0:
            tt = jnp.broadcast_to(tt, (2,))
        if tt.shape != (2,):
            raise InvalidParameterError(f"k_tt must be a scalar or (left, right) [N/m], got shape {tt.shape}")
        fields["k_tt"] = tt
        if lags is not None:
            lags = _as_f64("lags", lags)
            if lags.shape != (n,):
                raise InvalidParameterError(f"lags must have one value per station (length {n}), got shape {lags.shape}")
        fields["lags"] = lags
        for name in TWO_TRACK_FIELDS:
            object.__setattr__(self, name, fields[name])
        if is_concrete(self):
            self.validate()

    # -- PyTree: the named stations are static auxiliary data ----------------------------------
    def tree_flatten(self):
        return tuple(getattr(self, f) for f in self.parameters), self._stations

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = super().tree_unflatten(None, children)
        object.__setattr__(obj, "_stations", aux if aux is not None else ())
        return obj

    @property
    def named_stations(self) -> dict[str, tuple[float, float, float]]:
        """The named hull stations, name -> (x, y, z) [m] from the C.G. (static)."""
        return dict(self._stations)

    # -- layout --------------------------------------------------------------------------------
    @property
    def n_stations(self) -> int:
        """N, the number of road-wheel stations per side (static)."""
        return self.wheel_x.shape[-1]

    @property
    def n_wheels(self) -> int:
        """2N, the number of suspension units (road wheels on both sides) (static)."""
        return 2 * self.n_stations

    @property
    def coordinates(self) -> tuple[Coordinate, ...]:
        """q = [y_h, theta_h, phi_h, y_L1, y_R1, ..., y_LN, y_RN] (module docstring)."""
        hull = (Coordinate("hull_bounce", "m", True, "y_h [m]"), Coordinate("hull_pitch", "rad", True, "theta_h [rad]"),
                Coordinate("hull_roll", "rad", True, "phi_h [rad]"))
        return hull + tuple(Coordinate(f"wheel_{lab}", "m", False, f"y_{lab} [m]") for lab in self.wheel_labels)

    @property
    def wheel_labels(self) -> tuple[str, ...]:
        """The per-wheel labels ``("L1", "R1", "L2", "R2", ...)``, side and station number (1 = leading)."""
        return tuple(f"{s}{i + 1}" for i in range(self.n_stations) for s in ("L", "R"))

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """One contact per wheel in q's order; track 0 = left, 1 = right."""
        return tuple(Contact(lab, "left" if lab[0] == "L" else "right", 0 if lab[0] == "L" else 1, HULL_DOF + k)
                     for k, lab in enumerate(self.wheel_labels))

    @property
    def wheel_sides(self) -> jax.Array:
        """y_s / (B/2) per contact: -1 left, +1 right, shape (2N,) (a constant)."""
        return jnp.tile(jnp.array([-1.0, 1.0]), self.n_stations)

    # -- physics -------------------------------------------------------------------------------
    def second_order_system(self) -> SecondOrderSystem:
        """M, C, K, B: M = diag(m, I_theta, I_phi, m_w), C = T^T diag(c_s) T,
        K = T^T diag(k_s) T + diag(0, 0, 0, k_w) + k_tt,side L_path per side, B = [0; diag(k_w)]."""
        return SecondOrderSystem(*_two_track_matrices(self))

    @property
    def lag_distances(self) -> jax.Array:
        """The distance of each contact behind the leading station [m], shape (2N,), each station's
        lag twice (left, right)."""
        lags = self.wheel_x - self.wheel_x[..., :1] if self.lags is None else self.lags
        return jnp.repeat(lags, 2, axis=-1)

    def contact_positions(self) -> jax.Array:
        """(x, y) of each contact [m], shape (2N, 2): (a_i, -B/2) left, (a_i, +B/2) right."""
        x = jnp.repeat(self.wheel_x, 2, axis=-1)
        return jnp.stack([x, 0.5 * self.gauge * self.wheel_sides], axis=-1)

    def static_load(self, g: float) -> jax.Array:
        """-[m g, 0, 0, m_w g] + T^T P [N, N m] (z up +; P the preload)."""
        zero = jnp.zeros(())
        force = -jnp.concatenate([jnp.stack([self.hull_mass * g, zero, zero]), self.wheel_mass * g])
        if self.preload is not None:
            force = force + two_track_deflection_matrix(self).T @ self.preload
        return force

    def suspension_deflection_matrix(self) -> jax.Array:
        """T, shape (2N, 2N+3): d = y_h + a_i theta_h + y_s phi_h - y_si [m] (compression +)."""
        return two_track_deflection_matrix(self)

    def contact_stiffness(self) -> jax.Array:
        """k_w per contact [N/m], shape (2N,)."""
        return self.k_w

    def station_vertical_rows(self, x, y=None) -> jax.Array:
        """Rows (k, 2N+3): y_h + x theta_h + y phi_h at hull points x [m] (rearwards +), y [m]
        (to the right +; None: the centre line); x and y broadcast against each other."""
        x = jnp.atleast_1d(jnp.asarray(x, dtype=jnp.float64))
        y = jnp.zeros_like(x) if y is None else jnp.atleast_1d(jnp.asarray(y, dtype=jnp.float64))
        x, y = jnp.broadcast_arrays(x, y)
        rows = jnp.zeros((x.shape[0], self.n_coordinates))
        return rows.at[:, 0].set(1.0).at[:, 1].set(x).at[:, 2].set(y)

    # -- checks and helpers --------------------------------------------------------------------
    def validate(self) -> None:
        """Check the values: masses, inertias and gauge positive and finite; stiffness, damping,
        preload and k_tt non-negative and finite; wheel_x finite, strictly increasing; lags finite,
        >= 0, non-decreasing. Raises InvalidParameterError naming the parameter."""
        def check(name, arr, ok, requirement):
            if not np.all(ok):
                raise InvalidParameterError(f"{name} must be {requirement}, got {format_value(arr)}")
        for name in ("hull_mass", "hull_pitch_inertia", "hull_roll_inertia", "gauge", "wheel_mass"):
            arr = np.asarray(getattr(self, name))
            check(name, arr, np.isfinite(arr) & (arr > 0), f"positive and finite [{TWO_TRACK_FIELDS[name].unit}]")
        for name in ("k_s", "c_s", "k_w", "k_tt", "preload"):
            if getattr(self, name) is None:
                continue
            arr = np.asarray(getattr(self, name))
            check(name, arr, np.isfinite(arr) & (arr >= 0), f"non-negative and finite [{TWO_TRACK_FIELDS[name].unit}]")
        x = np.asarray(self.wheel_x)
        check("wheel_x", x, np.isfinite(x), "finite [m]")
        check("wheel_x", x, np.diff(x, axis=-1) > 0, "strictly increasing (leading station first) [m]")
        if self.lags is not None:
            lags = np.asarray(self.lags)
            check("lags", lags, np.isfinite(lags) & (lags >= 0), "non-negative and finite [m]")
            check("lags", lags, np.diff(lags, axis=-1) >= 0, "non-decreasing (leading station first) [m]")

    def is_symmetric(self) -> bool:
        """True when the left and right units have equal values (and k_tt the same on both sides):
        the vehicle is left/right symmetric (concrete values only)."""
        if not is_concrete(self):
            raise InvalidParameterError("is_symmetric needs a concrete vehicle (call it outside jit)")
        for name in _UNIT_FIELDS:
            value = getattr(self, name)
            if value is not None:
                arr = np.asarray(value).reshape(np.shape(value)[:-1] + (self.n_stations, 2))
                if not np.array_equal(arr[..., 0], arr[..., 1]):
                    return False
        tt = np.asarray(self.k_tt)
        return bool(np.array_equal(tt[..., 0], tt[..., 1]))

    def unit_value_shapes(self) -> tuple[tuple[int, ...], ...]:
        """A per-unit value of an element outside the model (a nonlinear suspension's) may be given
        as the constructor takes the per-unit parameters: a scalar, (N,) (one value per station,
        both sides alike), (2, N) (left row, right row) or (2N,) (contact order L1, R1, ...)."""
        n = self.n_stations
        return ((), (n,), (2, n), (2 * n,))

    def unit_values(self, value) -> jax.Array:
        """A per-unit value in one of :meth:`unit_value_shapes` as shape (2N,) in contact order."""
        return _per_unit("value", value, self.n_stations)

    def side_values(self, name: str) -> jax.Array:
        """A per-unit parameter as (..., 2, N): left row, right row."""
        value = getattr(self, name)
        return jnp.swapaxes(value.reshape(value.shape[:-1] + (self.n_stations, 2)), -1, -2)

    def replace(self, **changes) -> "TwoTrackVehicle":
        """A copy with the given parameters changed (same keywords as the constructor; the named
        stations are kept unless ``stations=`` is given)."""
        stations = changes.pop("stations", self.named_stations)
        return type(self)(**self.parameters_with(changes), stations=stations)

    def __repr__(self) -> str:
        parts = []
        for name in TWO_TRACK_FIELDS:
            value = getattr(self, name)
            if value is not None:
                parts.append(f"{name}={format_value(value) if is_concrete(value) else '<traced>'}")
        return "TwoTrackVehicle(" + ", ".join(parts) + ")"


RESERVED_STATION_NAMES = ("cg", "leading_wheel", "trailing_wheel")


def _check_named_stations(stations) -> tuple:
    """The named stations as a hashable tuple ((name, (x, y, z)), ...) [m]; InvalidParameterError
    for a bad name (empty, or one of the package's own station names) or position (not 3 finite numbers)."""
    if stations is None:
        return ()
    if not isinstance(stations, dict):
        raise InvalidParameterError(f"stations must be a mapping name -> (x, y, z) [m], got {type(stations).__name__}")
    out = []
    for name, value in stations.items():
        if not isinstance(name, str) or not name or name in RESERVED_STATION_NAMES:
            raise InvalidParameterError(f"stations: a station name must be a non-empty string other than "
                                        f"{list(RESERVED_STATION_NAMES)}, got {name!r}")
        try:
            xyz = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            xyz = np.zeros(0)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise InvalidParameterError(f"stations: {name!r} must be (x, y, z), three finite numbers [m] from the "
                                        f"C.G., got {value!r}")
        out.append((name, tuple(float(v) for v in xyz)))
    return tuple(out)


@jax.jit
def two_track_deflection_matrix(vehicle: TwoTrackVehicle) -> jax.Array:
    """T, shape (2N, 2N+3): d = T q, d_si = y_h + a_i theta_h + y_s phi_h - y_si [m] (compression +)."""
    n2 = vehicle.n_wheels
    x = jnp.repeat(vehicle.wheel_x, 2)
    y = 0.5 * vehicle.gauge * vehicle.wheel_sides
    return jnp.concatenate([jnp.ones((n2, 1)), x[:, None], y[:, None], -jnp.eye(n2)], axis=1)


def _track_chain(n):
    """The Laplacian of a chain of n wheels (paper eq. 4's track-tension springs), (n, n)."""
    chain = jnp.diag(jnp.concatenate([jnp.ones(1), 2.0 * jnp.ones(n - 2), jnp.ones(1)]))
    return chain - jnp.eye(n, k=1) - jnp.eye(n, k=-1)


@jax.jit
def _two_track_matrices(vehicle: TwoTrackVehicle):
    """(mass (n_q,), damping, stiffness (n_q, n_q), inputs (n_q, 2N)) in SI units."""
    n = vehicle.n_stations
    n2 = 2 * n
    t = two_track_deflection_matrix(vehicle)
    mass = jnp.concatenate([jnp.stack([vehicle.hull_mass, vehicle.hull_pitch_inertia, vehicle.hull_roll_inertia]),
                            vehicle.wheel_mass])
    damping = t.T @ (vehicle.c_s[:, None] * t)
    stiffness = t.T @ (vehicle.k_s[:, None] * t)
    chain = _track_chain(n)
    # wheels interleaved L1, R1, ...: side s's chain acts on the indices s, s + 2, ...
    left = jnp.kron(chain, jnp.array([[1.0, 0.0], [0.0, 0.0]]))
    right = jnp.kron(chain, jnp.array([[0.0, 0.0], [0.0, 1.0]]))
    wheel_block = jnp.diag(vehicle.k_w) + vehicle.k_tt[0] * left + vehicle.k_tt[1] * right
    stiffness = stiffness.at[HULL_DOF:, HULL_DOF:].add(wheel_block)
    inputs = jnp.concatenate([jnp.zeros((HULL_DOF, n2)), jnp.diag(vehicle.k_w)], axis=0)
    return mass, damping, stiffness, inputs


# -- output rows on X_a = [X; h] (register each as an OutputSpec's ``rows(vehicle, stations)``) --

def _augmented_rows(vehicle):
    fx, dx = state_space_of(vehicle)
    return jnp.concatenate([fx, dx], axis=-1)  # row r: dX_r/dt on X_a


def hull_rate_rows(vehicle: TwoTrackVehicle) -> jax.Array:
    """Rows (3, n_x + 2N): y_h'' [m/s^2], theta_h'' [rad/s^2], phi_h'' [rad/s^2] on X_a."""
    rows = _augmented_rows(vehicle)
    return rows[jnp.array([vehicle.velocity_index(d) for d in range(HULL_DOF)])]


def roll_acceleration_row(vehicle: TwoTrackVehicle) -> jax.Array:
    """Row (1, n_x + 2N): hull roll acceleration phi_h'' [rad/s^2] (right side up +)."""
    return hull_rate_rows(vehicle)[2:3]


def _station_xyz(stations):
    """(k, 3) (x, y, z) [m] from (k, 3), (k, 2) or (k, 1) positions, or a (k,) array of x on the centre line."""
    s = jnp.asarray(stations, dtype=jnp.float64)
    if s.ndim == 1:  # the 2+N registry's stations: x only
        s = s[:, None]
    if s.ndim != 2 or s.shape[-1] not in (1, 2, 3):
        raise InvalidParameterError(f"stations must be (k, 3) positions (x, y, z) [m] (or (k,) x only), "
                                    f"got shape {s.shape}")
    return jnp.concatenate([s, jnp.zeros(s.shape[:-1] + (3 - s.shape[-1],))], axis=-1)


def station_vertical_acceleration_rows(vehicle: TwoTrackVehicle, stations) -> jax.Array:
    """Rows (k, n_x + 2N): a_z = y_h'' + x theta_h'' + y phi_h'' [m/s^2] at hull points (x, y, z) [m].

    ``stations``: (k, 3) (x, y, z) from the C.G. (x rearwards +, y right +, z up +); a (k,) array
    is read as x on the centre line at z = 0 (what the 2+N registry passes).
    """
    s = _station_xyz(stations)
    r = hull_rate_rows(vehicle)
    return r[0][None, :] + s[:, 0:1] * r[1][None, :] + s[:, 1:2] * r[2][None, :]


def station_lateral_acceleration_rows(vehicle: TwoTrackVehicle, stations, g: float = GRAVITY) -> jax.Array:
    """Rows (k, n_x + 2N): a_y = -z phi_h'' + g phi_h [m/s^2] (to the right +) at (x, y, z) [m], as a
    hull-fixed accelerometer reads it (the roll's sideways motion of the point and gravity on the
    tilted axis); g [m/s^2]."""
    s = _station_xyz(stations)
    roll = coordinate_rows(vehicle, jnp.eye(vehicle.n_coordinates)[2:3])
    return -s[:, 2:3] * roll_acceleration_row(vehicle) + g * roll


def station_longitudinal_acceleration_rows(vehicle: TwoTrackVehicle, stations, g: float = GRAVITY) -> jax.Array:
    """Rows (k, n_x + 2N): a_x = -z theta_h'' + g theta_h [m/s^2] (rearwards +; forwards +:
    z theta_h'' - g theta_h) at (x, y, z) [m], as a hull-fixed accelerometer reads it; g [m/s^2]."""
    s = _station_xyz(stations)
    pitch = coordinate_rows(vehicle, jnp.eye(vehicle.n_coordinates)[1:2])
    return -s[:, 2:3] * hull_rate_rows(vehicle)[1:2] + g * pitch


def two_track_deflection_rows(vehicle: TwoTrackVehicle) -> jax.Array:
    """Rows (2N, n_x + 2N): suspension deflection per unit [m] (compression +), L1, R1, ..."""
    return coordinate_rows(vehicle, two_track_deflection_matrix(vehicle))


def two_track_wheel_load_rows(vehicle: TwoTrackVehicle) -> jax.Array:
    """Rows (2N, n_x + 2N): dynamic contact force k_w (h - y_si) per unit [N] (more load +), L1, R1, ..."""
    from ._protocol import contact_force_rows
    return contact_force_rows(vehicle)


def two_track_static_wheel_loads(vehicle: TwoTrackVehicle, g: float = GRAVITY) -> jax.Array:
    """Static load on each wheel [N], shape (2N,) (L1, R1, ...): -k_w y_si,s from K q_s = static_load."""
    _, _, stiffness, _ = _two_track_matrices(vehicle)
    q = jnp.linalg.solve(stiffness, vehicle.static_load(g))
    return -vehicle.k_w * q[HULL_DOF:]


# -- building from the 2+N model; the example vehicle ------------------------------------------

def from_pitch_plane(vehicle, gauge, hull_roll_inertia) -> TwoTrackVehicle:
    """The two-track vehicle made of two copies of a 2+N :class:`~trackride_jax.Vehicle` side.

    The 2+N vehicle is one side (its hull mass and pitch inertia are that side's share), so the
    whole hull has mass 2 m_h and pitch inertia 2 I_h; each side gets the 2+N wheels, springs,
    dampers, pads, track tension, lags and preload. On identical tracks the result moves exactly
    as the 2+N model (the symmetric half of the left/right split is that model), with no roll.

    Args:
        vehicle: a 2+N :class:`~trackride_jax.Vehicle` (one design).
        gauge: track gauge B [m], > 0.
        hull_roll_inertia: hull roll inertia about the C.G. [kg m^2], > 0.

    Returns:
        :class:`~trackride_jax.TwoTrackVehicle`, symmetric (one value per station on both sides).

    Example:
        >>> import trackride_jax as tr
        >>> v = tr.from_pitch_plane(tr.paper_vehicle(), gauge=2.7, hull_roll_inertia=59333.0)
        >>> v.wheel_labels[:2], float(v.hull_mass)
        (('L1', 'R1'), 50000.0)
    """
    return TwoTrackVehicle(hull_mass=2.0 * vehicle.hull_mass, hull_pitch_inertia=2.0 * vehicle.hull_pitch_inertia,
                           hull_roll_inertia=hull_roll_inertia, gauge=gauge, wheel_x=vehicle.wheel_x,
                           wheel_mass=vehicle.wheel_mass, k_s=vehicle.k_s, c_s=vehicle.c_s, k_w=vehicle.k_w,
                           k_tt=vehicle.k_tt, lags=vehicle.lags, preload=vehicle.preload)


PAPER_GAUGE = 2.7
"""Track gauge [m] of the example vehicle: the centre-line distance typical of tracked vehicles of
this class (module docs: docs/two_track.md)."""
PAPER_HULL_WIDTH = 3.2
PAPER_HULL_HEIGHT = 2.0
"""Envelope of the example hull [m] for its roll-inertia estimate (a uniform box, docs/two_track.md)."""


def paper_roll_inertia(hull_mass=50000.0, width=PAPER_HULL_WIDTH, height=PAPER_HULL_HEIGHT) -> float:
    """Roll inertia estimate [kg m^2] of a hull of mass [kg] as a uniform box of width x height [m]:
    m (width^2 + height^2) / 12 (the box's moment of inertia about its long axis)."""
    return float(hull_mass) * (width**2 + height**2) / 12.0


def two_track_paper_vehicle(k_s=115675.0, c_s=22520.0, gauge=PAPER_GAUGE, hull_roll_inertia=None) -> TwoTrackVehicle:
    """The paper's 7-wheel vehicle (section 2.1) on both sides: ``model._two_track.from_pitch_plane`` of
    :func:`~trackride_jax.paper_vehicle`.

    Hull mass 2 x 25 000 kg, pitch inertia 2 x 190 890 kg m^2, the paper's wheels, springs,
    dampers, pads, track tension and printed lags on each side; gauge 2.7 m; roll inertia
    (default) the uniform-box estimate ``paper_roll_inertia`` of a 3.2 m wide, 2.0 m high
    hull, 59 333 kg m^2 (radius of gyration 1.09 m). Sources and reasoning: docs/two_track.md.

    Args:
        k_s, c_s: as :func:`~trackride_jax.paper_vehicle` (per station, both sides alike).
        gauge: track gauge [m].
        hull_roll_inertia: [kg m^2]; None: the estimate above.
    """
    from ._vehicle import paper_vehicle

    side = paper_vehicle(k_s=k_s, c_s=c_s)
    roll = paper_roll_inertia(2.0 * float(side.hull_mass)) if hull_roll_inertia is None else hull_roll_inertia
    return from_pitch_plane(side, gauge, roll)


# -- ISO 2631-1 and the outputs for the registry -----------------------------------------------

ISO2631_AXIS_MULTIPLIERS = {"health": (1.4, 1.4, 1.0), "comfort": (1.0, 1.0, 1.0)}
"""ISO 2631-1 (1997) multipliers k (x, y, z) of the frequency-weighted rms on a seat surface:
1.4 on the horizontal axes for health (its clause 7), 1 on every axis for comfort (clause 8)."""


def iso2631_vector_sum(a_wx, a_wy, a_wz, clause: str = "health"):
    """sqrt((k_x a_wx)^2 + (k_y a_wy)^2 + (k_z a_wz)^2) [m/s^2] of the Wd-weighted (x, y) and Wk-weighted
    (z) rms accelerations [m/s^2] (ISO 2631-1 vector sum; k from ``ISO2631_AXIS_MULTIPLIERS``:
    ``clause="health"`` 1.4, 1.4, 1 (its clause 7), ``"comfort"`` 1, 1, 1 (clause 8))."""
    if clause not in ISO2631_AXIS_MULTIPLIERS:
        raise InvalidParameterError(f"clause must be one of {list(ISO2631_AXIS_MULTIPLIERS)}, got {clause!r}")
    kx, ky, kz = ISO2631_AXIS_MULTIPLIERS[clause]
    return jnp.sqrt((kx * a_wx) ** 2 + (ky * a_wy) ** 2 + (kz * a_wz) ** 2)


TWO_TRACK_OUTPUT_ROWS = (
    # (name, description, unit, rows(vehicle, stations), per, filter): one OutputSpec each; stations (k, 3)
    ("roll", "rms hull roll acceleration", "rad/s^2", lambda v, s: roll_acceleration_row(v), "one", None),
    ("station_acceleration", "rms vertical hull acceleration at the station", "m/s^2",
     station_vertical_acceleration_rows, "station", None),
    ("wk_vertical", "ISO 2631-1 Wk-weighted rms vertical acceleration at the station", "m/s^2",
     station_vertical_acceleration_rows, "station", "wk"),
    ("lateral_acceleration", "rms lateral acceleration at the station (roll, hull-fixed)", "m/s^2",
     station_lateral_acceleration_rows, "station", None),
    ("wd_lateral", "ISO 2631-1 Wd-weighted rms lateral acceleration at the station", "m/s^2",
     station_lateral_acceleration_rows, "station", "wd"),
    ("longitudinal_acceleration", "rms fore-aft acceleration at the station (pitch, hull-fixed)", "m/s^2",
     station_longitudinal_acceleration_rows, "station", None),
    ("wd_longitudinal", "ISO 2631-1 Wd-weighted rms fore-aft acceleration at the station", "m/s^2",
     station_longitudinal_acceleration_rows, "station", "wd"),
    ("absorbed_power", "absorbed power (vertical) at the station", "W", station_vertical_acceleration_rows,
     "station", "absorbed_power"),
    ("deflection", "rms suspension deflection", "m", lambda v, s: two_track_deflection_rows(v), "wheel", None),
    ("wheel_load", "rms dynamic wheel load through k_w", "N", lambda v, s: two_track_wheel_load_rows(v), "wheel",
     None),
)
"""The two-track outputs as registry entries (``outputs._registry.OutputSpec`` fields): per-wheel ones
in contact order L1, R1, ... (labels ``vehicle.wheel_labels``); wheel-load ratio and lift-off divide
by :func:`two_track_static_wheel_loads`; the ISO vector sum combines ``wd_longitudinal``,
``wd_lateral`` and ``wk_vertical`` with :func:`iso2631_vector_sum`."""
