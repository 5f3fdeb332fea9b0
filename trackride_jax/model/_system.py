"""State-space assembly of the 2+N model (paper eqs. 1-4, 7-11).

Generalised coordinates q = [y_h, theta_h, y_1 .. y_N] (m, rad, m). With the suspension
deflection d_i = y_h + a_i theta_h - y_i, the model is M q'' + C q' + K q = B h with

    M = diag(m_h, I_h, m_w1 .. m_wN)
    C = T^T diag(c_s) T,   K = T^T diag(k_s) T + diag(0, 0, k_w) + k_tt * L_path
    B = [0; 0; diag(k_w)]

where T (N x (2+N)) has rows [1, a_i, -e_i^T] (so T q = d) and L_path is the Laplacian of the
chain of wheels joined by the track-tension springs (eq. 4: T_r = k_tt (y_{i-1} - y_i) +
k_tt (y_{i+1} - y_i)). The state vector is eq. (7)'s interleaved
X = [y_h, y_h', theta_h, theta_h', y_1, y_1', ..., y_N, y_N'] (n_x = 2N + 4), the terrain
vector eq. (8)'s h = [h_1 .. h_N], and X' = F_X X + D_X h (eq. 9). The augmented state
X_a = [X; h] (n = 3N + 4) obeys eq. (11): X_a' = F X_a + sum_i D_i W(t - tau_i) with
F = [[F_X, D_X], [0, -alpha V I]] and D_i the unit vector of h_i.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._vehicle import Vehicle

GRAVITY = 9.80665  # [m/s^2], standard gravity


class StateSpace(NamedTuple):
    """The vehicle block of eq. (9): X' = F_X X + D_X h.

    Attributes:
        F_X: system matrix, shape (2N+4, 2N+4) [1/s and 1/s^2 entries].
        D_X: terrain input matrix, shape (2N+4, N) [1/s^2 on the wheel-velocity rows].
    """

    F_X: jax.Array
    D_X: jax.Array


def deflection_matrix(vehicle: Vehicle) -> jax.Array:
    """T, shape (N, N+2): suspension deflection d = T q, d_i = y_h + a_i theta_h - y_i [m]."""
    n = vehicle.n_wheels
    a = vehicle.wheel_x
    return jnp.concatenate([jnp.ones((n, 1)), a[:, None], -jnp.eye(n)], axis=1)


def mass_damping_stiffness(vehicle: Vehicle):
    """M (diagonal, as a vector), C, K and B of M q'' + C q' + K q = B h (SI units).

    Returns:
        (mass [kg, kg m^2], damping [N s/m], stiffness [N/m], input [N/m]) with shapes
        (N+2,), (N+2, N+2), (N+2, N+2), (N+2, N).
    """
    n = vehicle.n_wheels
    t = deflection_matrix(vehicle)
    mass = jnp.concatenate([jnp.stack([vehicle.hull_mass, vehicle.hull_pitch_inertia]), vehicle.wheel_mass])
    damping = t.T @ (vehicle.c_s[:, None] * t)
    chain = jnp.diag(jnp.concatenate([jnp.ones(1), 2.0 * jnp.ones(n - 2), jnp.ones(1)]))
    chain = chain - jnp.eye(n, k=1) - jnp.eye(n, k=-1)
    wheel_block = jnp.diag(vehicle.k_w) + vehicle.k_tt * chain
    stiffness = t.T @ (vehicle.k_s[:, None] * t)
    stiffness = stiffness.at[2:, 2:].add(wheel_block)
    inputs = jnp.concatenate([jnp.zeros((2, n)), jnp.diag(vehicle.k_w)], axis=0)
    return mass, damping, stiffness, inputs


def _interleave(n_dof: int) -> jax.Array:
    """Index map from [q; q'] ordering to eq. (7)'s interleaved [q_0, q_0', q_1, q_1', ...]."""
    idx = jnp.arange(n_dof)
    return jnp.stack([idx, idx + n_dof], axis=1).reshape(-1)


def vehicle_state_space(vehicle: Vehicle) -> StateSpace:
    """F_X and D_X of eq. (9) for any N >= 2 (independent of speed and terrain)."""
    mass, damping, stiffness, inputs = mass_damping_stiffness(vehicle)
    nq = mass.shape[0]
    a_std = jnp.block([[jnp.zeros((nq, nq)), jnp.eye(nq)],
                       [-stiffness / mass[:, None], -damping / mass[:, None]]])
    b_std = jnp.concatenate([jnp.zeros_like(inputs), inputs / mass[:, None]], axis=0)
    p = _interleave(nq)
    return StateSpace(a_std[p][:, p], b_std[p])


def augmented_system(vehicle: Vehicle, terrain, speed):
    """F and the stacked D_i of eq. (11) at speed V [m/s].

    Returns:
        (F, D): F of shape (n, n), n = 3N + 4, and D of shape (n, N) whose column i is D_i.
    """
    fx, dx = vehicle_state_space(vehicle)
    n = vehicle.n_wheels
    beta = terrain.alpha * speed
    f = jnp.block([[fx, dx], [jnp.zeros((n, fx.shape[0])), -beta * jnp.eye(n)]])
    d = jnp.concatenate([jnp.zeros((fx.shape[0], n)), jnp.eye(n)], axis=0)
    return f, d


# Indices of named states in X (eq. 7) -------------------------------------------------------
HULL_BOUNCE, HULL_BOUNCE_RATE, HULL_PITCH, HULL_PITCH_RATE = 0, 1, 2, 3


def wheel_position_index(i):
    """Index of y_i (road wheel i, 0-based) in X."""
    return 4 + 2 * i


def state_labels(n_wheels: int) -> list[str]:
    """Names of the augmented state X_a = [X; h] in order, with units."""
    labels = ["y_h [m]", "dy_h/dt [m/s]", "theta_h [rad]", "dtheta_h/dt [rad/s]"]
    for i in range(n_wheels):
        labels += [f"y_{i + 1} [m]", f"dy_{i + 1}/dt [m/s]"]
    labels += [f"h_{i + 1} [m]" for i in range(n_wheels)]
    return labels


def hull_acceleration_rows(vehicle: Vehicle) -> jax.Array:
    """Output rows c (shape (2, 3N+4)) with hull bounce [m/s^2] and pitch [rad/s^2] acceleration = c X_a.

    These are rows 2 and 4 of F (eqs. 13-14); their terrain columns are zero because the
    terrain acts on the wheels only.
    """
    fx, dx = vehicle_state_space(vehicle)
    rows = jnp.concatenate([fx, dx], axis=1)
    return rows[jnp.array([HULL_BOUNCE_RATE, HULL_PITCH_RATE])]


def static_wheel_loads(vehicle: Vehicle, g: float = GRAVITY) -> jax.Array:
    """Static vertical load on each road wheel [N], shape (N,): the model's equilibrium under gravity.

    Solves K q_s = -[m_h g, 0, m_w g] (y positive up) and returns the contact force
    -k_wi y_i,s, so the loads add up to the total weight (m_h + sum m_wi) g.
    """
    _, _, stiffness, _ = mass_damping_stiffness(vehicle)
    weight = jnp.concatenate([jnp.stack([vehicle.hull_mass * g, jnp.zeros(())]), vehicle.wheel_mass * g])
    q_static = jnp.linalg.solve(stiffness, -weight)
    return -vehicle.k_w * q_static[2:]
