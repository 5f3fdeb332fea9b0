"""A Monte-Carlo time simulation agrees with the exact formulation, not with eq. (12)."""

import numpy as np

import trackride_jax as tr


def test_monte_carlo_agrees_with_exact_not_with_eq12():
    v, terrain = tr.paper_vehicle(), tr.Terrain(0.01, 1.5)
    speed = 10.0
    mc = tr.monte_carlo_rms(v, terrain, speed, runs=8, duration=40.0, dt=2e-3, seed=1)
    exact = np.asarray(tr.rms_hull_accelerations(v.replace(lags=mc.lags_used), terrain, speed))
    paper = np.asarray(tr.rms_hull_accelerations(v, terrain, speed, formulation="paper"))
    assert np.all(mc.ci_low <= exact) and np.all(exact <= mc.ci_high), (mc, exact)
    assert np.all(paper > mc.ci_high), (mc, paper)  # eq. (12) lies far outside the interval
    assert np.all(mc.ci_high / mc.ci_low < 1.1)  # the interval is tight enough to tell them apart
    # the rounding of lags to the distance grid is tiny
    np.testing.assert_allclose(mc.lags_used, v.lag_distances, atol=0.5 * speed * 2e-3 + 1e-12)


def test_monte_carlo_is_reproducible_and_time_history_shapes():
    v, terrain = tr.paper_vehicle(), tr.Terrain(0.01, 1.5)
    a = tr.monte_carlo_rms(v, terrain, 5.0, runs=2, duration=3.0, burn_in=1.0, dt=2e-3, seed=4)
    b = tr.monte_carlo_rms(v, terrain, 5.0, runs=2, duration=3.0, burn_in=1.0, dt=2e-3, seed=4)
    np.testing.assert_array_equal(a.per_run_mean_square, b.per_run_mean_square)
    hist = tr.simulate_time_history(v, terrain, 5.0, duration=1.0, burn_in=0.5, dt=2e-3)
    assert hist.outputs.shape == (500, 2) and hist.terrain.shape == (500, 7)
    # every wheel reads the same profile: wheel 2 sees wheel 1's input lags[1]/V later
    shift = int(round(float(hist.lags_used[1]) / (5.0 * 2e-3)))
    np.testing.assert_array_equal(hist.terrain[shift:, 1], hist.terrain[:-shift, 0])
