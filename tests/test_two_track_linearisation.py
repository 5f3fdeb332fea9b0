"""Statistical linearisation of nonlinear dampers and stops on the two-track model, each against an
independent computation: the 2+N linearisation on identical tracks, the linear two-track vehicle
for a linear damper curve, scipy quadrature of the Gaussian expectations at the response the public
two-track covariance gives, central differences of the gradients through the fixed point, and a
nonlinear time-domain simulation on two sampled profiles.

One vehicle layout (three stations a side) and one suspension structure (a damper with knees,
bump and rebound stops) throughout, so that the fixed point is compiled once per terrain.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import vehicle_n3
from scipy import integrate, stats

import trackride_jax as tr
from trackride_jax.model._two_track import (
    from_pitch_plane,
    hull_rate_rows,
    roll_acceleration_row,
    two_track_deflection_rows,
)
from trackride_jax.model._two_track_terrain import TwoTrackTerrain
from trackride_jax.outputs._linearisation import OK

SIDE = vehicle_n3()
GAUGE = 2.5
VEHICLE = from_pitch_plane(SIDE, GAUGE, 20000.0)
TERRAIN = tr.Terrain(0.0025, 1.5)  # sigma_h = 5 cm
INDEPENDENT = TwoTrackTerrain(TERRAIN, "independent", gauge=GAUGE)
SPEEDS = (6.0, 12.0)
SOLVER = tr.Auto(method="modal")  # the eager first pass of "auto", also under grad: one method compiled
FAR = 10.0  # m: a stop clearance never reached (the same pytree structure as the stops in contact)
KNEE_BUMP, KNEE_REBOUND = 0.4, 0.3  # m/s


def suspension(c_bump, c_rebound, blowoff=0.4, clearance=(0.04, 0.06), rate=(5e5, 4e5), progression=1e7):
    """Bilinear damper with blow-off beyond both knees (slope ``blowoff`` x the low-speed one) and two stops;
    values per station (N,) or per side (2, N)."""
    c_bump, c_rebound = jnp.asarray(c_bump, dtype=float), jnp.asarray(c_rebound, dtype=float)
    damper = tr.DamperCurve(c_bump=c_bump, c_rebound=c_rebound, v_knee_bump=KNEE_BUMP, v_knee_rebound=KNEE_REBOUND,
                            c_bump_blowoff=blowoff * c_bump, c_rebound_blowoff=blowoff * c_rebound)
    return tr.NonlinearSuspension(damper, tr.BumpStop(clearance[0], rate[0], progression),
                                  tr.ReboundStop(clearance[1], rate[1]))


SYMMETRIC = suspension([6000.0, 5000.0, 7000.0], [18000.0, 15000.0, 21000.0],
                       clearance=([0.04, 0.05, 0.04], 0.06))
# the left side 1:3, the right side 1:2 and softer: an asymmetric equivalent vehicle (the general solve)
ASYMMETRIC = suspension([[6000.0, 5000.0, 7000.0], [7000.0, 6000.0, 8000.0]],
                        [[18000.0, 15000.0, 21000.0], [14000.0, 12000.0, 16000.0]])


def test_per_unit_values_map_to_the_units_in_contact_order():
    """(N,): both sides alike; (2, N): left row, right row; (2N,): contact order L1, R1, ...; others refused."""
    x = np.array([1.0, 2.0, 3.0])
    lr = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    for given, units in ((x, [1, 1, 2, 2, 3, 3]), (lr, [1, 4, 2, 5, 3, 6]), (np.arange(6.0), np.arange(6.0)),
                         (7.0, [7.0] * 6)):
        susp = tr.NonlinearSuspension(tr.DamperCurve(c_bump=given, c_rebound=1.0))
        susp.check_wheels(VEHICLE)
        np.testing.assert_array_equal(susp.per_unit(VEHICLE).damper.c_bump, units)
        np.testing.assert_array_equal(susp.per_unit(VEHICLE).damper.c_rebound, np.ones(6))
    with pytest.raises(tr.InvalidParameterError, match="damper.c_bump.*shape \\(4,\\)"):
        tr.NonlinearSuspension(tr.DamperCurve(c_bump=np.ones(4), c_rebound=1.0)).check_wheels(VEHICLE)
    with pytest.raises(tr.InvalidParameterError, match="damper.c_bump"):  # the 2+N model takes no (2, N)
        tr.NonlinearSuspension(tr.DamperCurve(c_bump=lr, c_rebound=1.0)).check_wheels(SIDE.n_wheels)
    with pytest.raises(tr.InvalidParameterError, match="damper.c_bump"):
        tr.linearise(SIDE, tr.NonlinearSuspension(tr.DamperCurve(c_bump=lr, c_rebound=1.0)), TERRAIN, 6.0)


@pytest.fixture(scope="module")
def identical_pair():
    """The 2+N linearisation of one side and the two-track one of the vehicle of two such sides, on the
    single-track terrain (read by the two-track model as identical tracks, coherence 1)."""
    return (tr.linearise(SIDE, SYMMETRIC, TERRAIN, SPEEDS, tol=1e-12),
            tr.linearise(VEHICLE, SYMMETRIC, TERRAIN, SPEEDS, tol=1e-12))


def test_identical_tracks_reproduce_the_pitch_plane_linearisation(identical_pair):
    """Coherence 1: the symmetric subspace of the two-track model is the 2+N model (hull mass and pitch
    inertia twice one side's, ``from_pitch_plane``), so each side's c_eq, k_eq, mean deflection, rms
    deflection and rate and stop statistics are the 2+N ones per wheel, and the hull neither rolls nor
    sits rolled."""
    ref, lin = identical_pair
    assert np.all(np.asarray(lin.status) == OK) and np.all(np.asarray(ref.status) == OK)
    assert np.all(np.asarray(ref.bump_contact_probability) > 0.01)  # the stops and knees are in play
    assert np.all(np.asarray(ref.c_eq) < 0.5 * (np.array([6000.0, 5000.0, 7000.0]) + [18000.0, 15000.0, 21000.0]))
    sigma = np.asarray(ref.rms_deflection)
    for side in (slice(0, None, 2), slice(1, None, 2)):
        np.testing.assert_allclose(np.asarray(lin.c_eq)[:, side], ref.c_eq, rtol=1e-9)
        np.testing.assert_allclose(np.asarray(lin.k_eq)[:, side], ref.k_eq, rtol=1e-9, atol=1e-9 * 5e5)
        np.testing.assert_allclose(np.asarray(lin.mean_deflection)[:, side], ref.mean_deflection, rtol=0,
                                   atol=1e-9 * sigma.max())
        np.testing.assert_allclose(np.asarray(lin.rms_deflection)[:, side], sigma, rtol=1e-9)
        np.testing.assert_allclose(np.asarray(lin.rms_deflection_rate)[:, side], ref.rms_deflection_rate, rtol=1e-9)
        for name in ("bump_contact_probability", "rebound_contact_probability"):
            np.testing.assert_allclose(np.asarray(getattr(lin, name))[:, side], getattr(ref, name), rtol=0, atol=1e-9)
        for name in ("mean_force", "bump_stop_mean_force", "bump_stop_rms_force", "rebound_stop_rms_force"):
            scale = np.max(np.abs(np.asarray(getattr(ref, name))))
            np.testing.assert_allclose(np.asarray(getattr(lin, name))[:, side], getattr(ref, name), rtol=0,
                                       atol=1e-9 * scale)
        q = np.asarray(lin.mean_displacement)
        np.testing.assert_allclose(q[:, 3:][:, side], np.asarray(ref.mean_displacement)[:, 2:], rtol=0,
                                   atol=1e-9 * sigma.max())
    np.testing.assert_allclose(q[:, :2], np.asarray(ref.mean_displacement)[:, :2], rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(q[:, 2]) <= 1e-12)  # no mean roll
    assert lin.mean_displacement.shape == (2, VEHICLE.n_coordinates)


def _rate_rows(rows, n_x):
    """Deflection rows on X_a (positions at the even indices of X) moved to the velocities (odd)."""
    rows = np.asarray(rows)
    out = np.zeros_like(rows)
    out[:, 1:n_x:2] = rows[:, 0:n_x:2]
    return out


def _output_rows(v):
    return jnp.concatenate([roll_acceleration_row(v), hull_rate_rows(v)[:1], two_track_deflection_rows(v),
                            _rate_rows(two_track_deflection_rows(v), v.n_states)])


def test_a_linear_damper_without_contact_is_the_linear_two_track_vehicle():
    """A linear curve (left and right slopes differing) with stops out of reach: one iteration, no mean
    offset, and every rms output of the linear two-track vehicle with those slopes."""
    c = np.array([[12000.0, 8000.0, 9000.0], [10000.0, 9000.0, 11000.0]])
    susp = suspension(c, c, blowoff=1.0, clearance=(FAR, FAR))
    lin = tr.linearise(VEHICLE, susp, INDEPENDENT, SPEEDS, solver=SOLVER)
    assert np.all(np.asarray(lin.status) == OK) and np.all(np.asarray(lin.iterations) == 1)
    np.testing.assert_allclose(lin.c_eq, np.broadcast_to(c.T.reshape(-1), (2, 6)), rtol=1e-15)  # (2, N) -> L1, R1, ..
    assert np.all(np.asarray(lin.k_eq) == 0.0) and np.all(np.asarray(lin.mean_deflection) == 0.0)
    linear = VEHICLE.replace(c_s=c)
    rows = _output_rows(linear)
    ref = np.asarray(tr.rms_outputs(linear, INDEPENDENT, SPEEDS, rows))
    got = np.stack([np.asarray(tr.rms_outputs(eq, INDEPENDENT, v, rows))
                    for eq, v in zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS)])
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(lin.rms_deflection, ref[:, 2:8], rtol=1e-12)
    np.testing.assert_allclose(lin.rms_deflection_rate, ref[:, 8:], rtol=1e-12)
    assert np.all(ref[:, 0] > 0)  # the independent tracks roll the hull


def _gauss(f, mu, s, points):
    """E[f(X)], X ~ N(mu, s^2), by adaptive quadrature split at the kinks (scipy alone)."""
    edges = [-np.inf, *sorted(p for p in points if np.isfinite(p)), np.inf]
    return sum(integrate.quad(lambda x: f(x) * stats.norm.pdf(x, mu, s), lo, hi, epsabs=0, epsrel=1e-12,
                              limit=200)[0] for lo, hi in zip(edges[:-1], edges[1:]))


def _unit_values(x):
    """(2, N) or (N,) values of the test suspensions as (2N,) in contact order, written out here."""
    x = np.asarray(x, dtype=float)
    return np.repeat(x, 2) if x.ndim == 1 else x.T.reshape(-1)


@pytest.fixture(scope="module")
def independent():
    return tr.linearise(VEHICLE, ASYMMETRIC, INDEPENDENT, SPEEDS, solver=SOLVER)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_fixed_point_on_independent_tracks_is_self_consistent(independent):
    """At the fixed point, the Gaussian expectations by scipy quadrature at the response of the
    equivalent vehicle (sigma_d, sigma_v from ``two_track_output_variance``, the mean from the
    linearisation) give back c_eq = E[f'(v)], k_eq = E[f_stop'(d)], and the mean satisfies the static
    equilibrium K mu_q = -T^T E[f] (scipy quadrature of E[f], numpy solve)."""
    lin = independent
    assert np.all(np.asarray(lin.status) == OK)
    d = ASYMMETRIC.damper
    cb, cr = _unit_values(d.c_bump), _unit_values(d.c_rebound)
    k_s = np.asarray(VEHICLE.k_s)
    mass, _, stiffness, _ = (np.asarray(x) for x in VEHICLE.second_order_system())
    t = np.asarray(VEHICLE.suspension_deflection_matrix())
    for i, v in enumerate(SPEEDS):
        c_eq, k_eq = np.asarray(lin.c_eq[i]), np.asarray(lin.k_eq[i])
        eq = VEHICLE.replace(c_s=c_eq, k_s=k_s + k_eq)
        rows = two_track_deflection_rows(eq)
        var = np.asarray(tr.two_track_output_variance(eq, INDEPENDENT, [v], np.concatenate(
            [rows, _rate_rows(rows, eq.n_states)])))[0]
        sigma_d, sigma_v = np.sqrt(var[:6]), np.sqrt(var[6:])
        np.testing.assert_allclose(lin.rms_deflection[i], sigma_d, rtol=1e-12)
        mu_q = np.asarray(lin.mean_displacement[i])
        mu_d = t @ mu_q
        mean_force = np.zeros(6)
        for u in range(6):
            def damper(x, u=u):
                if x >= 0:
                    return cb[u] * min(x, KNEE_BUMP) + 0.4 * cb[u] * max(x - KNEE_BUMP, 0.0)
                return -(cr[u] * min(-x, KNEE_REBOUND) + 0.4 * cr[u] * max(-x - KNEE_REBOUND, 0.0))

            def slope(x, u=u):
                if x >= 0:
                    return cb[u] if x < KNEE_BUMP else 0.4 * cb[u]
                return cr[u] if x > -KNEE_REBOUND else 0.4 * cr[u]

            def stops(x):
                xb, xr = max(x - 0.04, 0.0), max(-x - 0.06, 0.0)
                return 5e5 * xb + 0.5 * 1e7 * xb * xb - 4e5 * xr

            def stop_rate(x):
                xb, xr = max(x - 0.04, 0.0), max(-x - 0.06, 0.0)
                return (5e5 + 1e7 * xb if xb > 0 else 0.0) + (4e5 if xr > 0 else 0.0)

            v_kinks, d_kinks = [0.0, KNEE_BUMP, -KNEE_REBOUND], [0.04, -0.06]
            assert abs(c_eq[u] - _gauss(slope, 0.0, sigma_v[u], v_kinks)) <= 1e-8 * c_eq[u]
            assert abs(k_eq[u] - _gauss(stop_rate, mu_d[u], sigma_d[u], d_kinks)) <= 1e-8 * k_s[u]
            mean_force[u] = _gauss(damper, 0.0, sigma_v[u], v_kinks) + _gauss(stops, mu_d[u], sigma_d[u], d_kinks)
        np.testing.assert_allclose(lin.mean_force[i], mean_force, rtol=1e-8, atol=1e-9 * np.abs(mean_force).max())
        expected = -np.linalg.solve(stiffness, t.T @ mean_force)
        np.testing.assert_allclose(mu_q, expected, rtol=0, atol=1e-8 * np.abs(expected).max())
        assert np.all(np.asarray(lin.bump_contact_probability[i]) > 1e-3)  # the stops are in play
        left, right = c_eq[0::2], c_eq[1::2]
        assert np.all(np.abs(left - right) > 100.0)  # the sides differ: the general (not split) solve


def test_gradients_through_the_fixed_point_match_central_differences(independent):
    """d (rms roll, rms bounce) / d (rebound slope scale, k_s scale) at 12 m/s through the fixed point
    (implicit function theorem) against central differences of eager linearisations (the programs of
    the tests above: the same shapes)."""
    c_b2, c_r2 = np.asarray(ASYMMETRIC.damper.c_bump), np.asarray(ASYMMETRIC.damper.c_rebound)  # (2, N)

    def outputs(p):
        susp = suspension(c_b2, p[0] * c_r2)
        vehicle = VEHICLE.replace(k_s=p[1] * VEHICLE.k_s)
        lin = tr.linearise(vehicle, susp, INDEPENDENT, SPEEDS, solver=SOLVER)
        eq = jax.tree.map(lambda x: x[1], lin.equivalent_vehicle)  # the design at SPEEDS[1]
        return tr.rms_outputs(eq, INDEPENDENT, SPEEDS[1], _output_rows(eq), solver=SOLVER)[:2]

    p0 = np.array([1.0, 1.0])
    value = np.asarray(outputs(p0))
    eq = jax.tree.map(lambda x: x[1], independent.equivalent_vehicle)
    np.testing.assert_allclose(value, np.asarray(tr.rms_outputs(eq, INDEPENDENT, SPEEDS[1], _output_rows(eq)))[:2],
                               rtol=1e-14)
    jac = np.asarray(jax.jacrev(outputs)(jnp.asarray(p0)))
    h = 1e-5
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (np.asarray(outputs(p0 + e)) - np.asarray(outputs(p0 - e))) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-6, atol=1e-8 * value.max())
    assert np.all(np.abs(jac) > 1e-3 * value[:, None])  # every derivative is felt


def test_linearised_rms_against_a_nonlinear_simulation_on_independent_tracks():
    """``simulate_nonlinear`` on two profiles (the mean and the difference one, independent): its linear
    runs agree with the exact covariance of the equivalent vehicle (4 standard errors), and the
    nonlinear / linear ratio of the same runs with the 2+N bound for symmetric stops of moderate rate
    (docs/nonlinear.md: 1.5 %) plus 4 standard errors. 8 runs of 30 s (dt 2 ms) at 12 m/s."""
    c = np.array([[12000.0, 8000.0, 9000.0], [10000.0, 9000.0, 11000.0]])
    susp = suspension(c, c, blowoff=1.0, clearance=(0.05, 0.05), rate=(5e5, 5e5), progression=0.0)
    lin = jax.tree.map(lambda x: x[1], tr.linearise(VEHICLE, susp, INDEPENDENT, SPEEDS, solver=SOLVER))
    p = np.asarray(lin.bump_contact_probability)
    assert 0.03 <= p.min() and p.max() <= 0.3  # the stops are engaged
    sim = tr.simulate_nonlinear(VEHICLE, susp, INDEPENDENT, SPEEDS[1], linearisation=lin, runs=8, duration=30.0)
    eq = lin.equivalent_vehicle
    exact = np.asarray(tr.rms_outputs(eq, INDEPENDENT, SPEEDS[1], _output_rows(eq)))
    se = sim.standard_error
    assert abs(sim.linear_roll_rms - exact[0]) <= 4 * se["linear_roll_rms"]
    assert abs(sim.linear_bounce_rms - exact[1]) <= 4 * se["linear_bounce_rms"]
    assert np.all(np.abs(sim.linear_deflection_std - exact[2:8]) <= 4 * se["linear_deflection_std"])
    for name in ("roll_rms", "bounce_rms", "pitch_rms", "deflection_std", "deflection_rate_std"):
        r, s = sim.ratio[name]
        assert np.all(np.abs(r - 1) <= 0.015 + 4 * s), (name, r, s)


def test_a_per_side_suspension_round_trips_through_a_vehicle_file(tmp_path):
    """A (2, N) damper field (left row, right row) is written in contact order and read back as the same
    per-unit values of the two-track vehicle; the file's other fields round-trip exactly."""
    from trackride_jax import io as tio

    v = tr.two_track_paper_vehicle()
    n = v.n_stations
    c_bump = np.stack([np.linspace(5000.0, 6000.0, n), np.linspace(7000.0, 8000.0, n)])
    susp = tr.NonlinearSuspension(tr.DamperCurve(c_bump=c_bump, c_rebound=15000.0, v_knee_rebound=0.4,
                                                 c_rebound_blowoff=6000.0),
                                  tr.BumpStop(np.stack([np.full(n, 0.08), np.full(n, 0.09)]), 5e5))
    path = tmp_path / "v.toml"
    tio.save_vehicle(path, v, suspension=susp)
    back = tr.load_suspension(path)
    for a, b in zip(jax.tree.leaves(susp.per_unit(v)), jax.tree.leaves(back.per_unit(v))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    rows = np.asarray(back.per_unit(v).damper.c_bump).reshape(n, 2).T  # contact order -> (left row, right row)
    np.testing.assert_array_equal(rows, c_bump)


# -- tuning a damper curve on the two-track model ----------------------------------------------------

def test_a_damper_curve_is_tuned_on_two_tracks_through_the_public_linearisation():
    """TuningProblem with a nonlinear suspension on the two-track model: the baseline's per-speed
    roll comfort, rms and mean deflections and stop-contact probabilities against the public
    linearisation and ``ride_metric`` of its equivalent vehicles, with one curve per station on
    both sides (the symmetric split) and per side (the general solve); for the symmetric problem
    the gradient in the unconstrained position against central differences of the eager cost, and
    a short run that lowers the cost and keeps both sides alike."""
    from trackride_jax.analysis.tuning import _optimiser

    speeds = np.asarray(SPEEDS)
    for susp, sides in ((SYMMETRIC, "symmetric"), (ASYMMETRIC, "per_side")):
        problem = tr.TuningProblem(VEHICLE, INDEPENDENT, SPEEDS, suspension=susp, sides=sides, measure="roll",
                                   max_stop_contact=0.05, min_hull_frequency=None)
        m = problem.baseline_metrics
        lin = tr.linearise(VEHICLE, susp, INDEPENDENT, speeds)
        roll = [float(np.asarray(tr.ride_metric(eq, INDEPENDENT, v, "roll")).reshape(-1)[0])
                for eq, v in zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS)]
        np.testing.assert_allclose(m.comfort[0], roll, rtol=1e-8)
        np.testing.assert_allclose(m.deflection[0], lin.rms_deflection, rtol=1e-8)
        np.testing.assert_allclose(m.mean_deflection[0], lin.mean_deflection, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(m.bump_contact[0], lin.bump_contact_probability, rtol=1e-7, atol=1e-14)
        np.testing.assert_allclose(m.rebound_contact[0], lin.rebound_contact_probability, rtol=1e-7, atol=1e-14)
        assert float(np.max(lin.bump_contact_probability)) > 0.05  # the contact limit binds at the baseline
    assert problem.parameter_names[:2] == ("k_s[L1]", "k_s[R1]") and problem.n_params == 18
    assert not problem.static.split  # the per-side curve: the general solve

    problem = tr.TuningProblem(VEHICLE, INDEPENDENT, SPEEDS, suspension=SYMMETRIC, measure="roll",
                               max_stop_contact=0.05, min_hull_frequency=None)
    assert problem.static.split and problem.parameter_names[0] == "k_s[1]" and problem.n_params == 9
    fast = problem._fast_static
    u = np.asarray(problem.initial_position())
    parts, grad, _, _ = _optimiser._evaluate_position(fast, problem.data, jnp.asarray(u))

    def eager(x):
        values = problem.values_in_bounds(x)
        return problem.evaluate(problem.vehicle_from_values(values), problem.suspension_from_values(values)).cost

    assert float(parts.cost) == pytest.approx(eager(u), rel=1e-9)
    h = 1e-4
    for i in range(problem.n_params):
        e = np.zeros(problem.n_params)
        e[i] = h
        fd = (eager(u + e) - eager(u - e)) / (2 * h)
        assert float(grad[i]) == pytest.approx(fd, rel=1e-5, abs=1e-6 * float(parts.cost)), (i, float(grad[i]), fd)
    result = tr.tune(problem, max_steps=8)
    assert result.cost < problem.baseline_metrics.cost
    d = result.suspension.damper
    np.testing.assert_array_equal(np.asarray(d.c_bump)[0::2], np.asarray(d.c_bump)[1::2])
    np.testing.assert_array_equal(np.asarray(d.c_rebound)[0::2], np.asarray(d.c_rebound)[1::2])
