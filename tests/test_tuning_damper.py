"""Damper-curve tuning through the package's one tuning path (TuningProblem with a nonlinear
suspension): the cost against its definition computed through the public linearisation and metric
functions, its gradient against central differences of that eager cost, the stop-contact
constraint against scipy's Gaussian tail of a covariance from scipy's Lyapunov solver, a short
tuning run, and the ``trackride tune`` round trip of a vehicle file with a [suspension] table.

Every problem here has one structure (three wheels, two speeds, bump and rebound stops, a rebound
knee, the bounce measure, the bump and rebound slopes tuned, the slope bounds of ``tune_damper``),
so the cost, its gradient and the Adam step are each compiled once for the file.
"""

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import csv_lines, scipy_augmented_forcing, vehicle_n3
from scipy import stats
from scipy.linalg import solve_continuous_lyapunov

import trackride_jax as tr
from trackride_jax import io as tio
from trackride_jax.analysis import tuning as tu
from trackride_jax.analysis._damper_tuning import damper_problem

VEHICLE = vehicle_n3().replace(c_s=[12000.0, 8000.0, 9000.0])
TERRAIN = tr.Terrain(0.0025, 1.5)  # 5 cm rms
SPEEDS = (4.0, 10.0)
CLEARANCE = 0.10  # m, both stops
KNEE, BLOWOFF = 0.5, 0.4  # rebound knee [m/s] and blow-off slope / low-speed slope
LIMIT = 0.1  # the stop-contact limit: the baseline's bump contact is 0.114 at 10 m/s
PENALTY, MARGIN = 100.0, 0.01  # tune_damper's penalty weight; the problem's default margin


def curve(c_bump, c_rebound):
    """The suspension of the tests with these low-speed slopes, built afresh (blow-off 0.4 x c_rebound)."""
    c_rebound = np.asarray(c_rebound, dtype=float)
    damper = tr.DamperCurve(c_bump=c_bump, c_rebound=c_rebound, v_knee_rebound=KNEE,
                            c_rebound_blowoff=BLOWOFF * c_rebound)
    return tr.NonlinearSuspension(damper, tr.BumpStop(CLEARANCE, 5e5), tr.ReboundStop(CLEARANCE, 5e5))


SUSPENSION = curve([7500.0] * 3, [22500.0] * 3)  # 1:3, mean slope 15 kN s/m


@pytest.fixture(scope="module")
def problem():
    return damper_problem(VEHICLE, SUSPENSION, TERRAIN, SPEEDS, max_contact_probability=LIMIT, penalty=PENALTY)


def eager_cost(c_bump, c_rebound, baseline_objective=None):
    """The documented cost from the public functions alone: the linearisation at each speed, the rms
    bounce of each equivalent vehicle, and the hinge penalty on the contact probabilities."""
    lin = tr.linearise(VEHICLE, curve(c_bump, c_rebound), TERRAIN, SPEEDS)
    bounce = [float(tr.rms_hull_accelerations(eq, TERRAIN, v).bounce)
              for eq, v in zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS)]
    objective = float(np.mean(np.square(bounce)))
    p = np.concatenate([np.asarray(lin.bump_contact_probability), np.asarray(lin.rebound_contact_probability)])
    penalty = PENALTY * float(np.sum(np.maximum(p / LIMIT - 1 + MARGIN, 0.0) ** 2))
    return objective / (baseline_objective or objective) + penalty, objective


def test_the_cost_is_the_linearised_bounce_and_the_contact_penalty(problem):
    assert problem.parameter_names == ("c_bump[1]", "c_bump[2]", "c_bump[3]", "c_rebound[1]", "c_rebound[2]",
                                       "c_rebound[3]")
    base_cost, base_objective = eager_cost([7500.0] * 3, [22500.0] * 3)
    m = problem.baseline_metrics
    assert m.penalty > 1  # the baseline violates the contact limit: the penalty's gradient is tested below
    assert m.cost == pytest.approx(base_cost, rel=1e-9)
    assert problem.baseline_comfort == pytest.approx(base_objective, rel=1e-10)
    np.testing.assert_allclose(m.comfort[0] ** 2, [float(tr.rms_hull_accelerations(eq, TERRAIN, v).bounce) ** 2
                                                   for eq, v in zip(tr.unstack_vehicles(
                                                       tr.linearise(VEHICLE, SUSPENSION, TERRAIN,
                                                                    SPEEDS).equivalent_vehicle), SPEEDS)], rtol=1e-9)
    # another design: the values map to the slopes, the blow-off keeps its ratio to c_rebound
    values = np.array([6000.0, 9000.0, 8000.0, 15000.0, 30000.0, 20000.0])
    susp = jax.device_get(problem.suspension_from_values(values))
    np.testing.assert_array_equal(susp.damper.c_bump, values[:3])
    np.testing.assert_allclose(susp.damper.c_rebound_blowoff, BLOWOFF * values[3:], rtol=1e-15)
    got = problem.evaluate(problem.vehicle_from_values(values), susp).cost
    assert got == pytest.approx(eager_cost(values[:3], values[3:], base_objective)[0], rel=1e-9)


def test_the_gradient_matches_central_differences_of_the_eager_cost(problem):
    # the gradient of tune's own compiled evaluation (the program every step of tune_damper below
    # runs), in the box map's unconstrained position u; d cost / d log p = g / (span sigmoid(u) (1 - sigmoid(u)))
    from trackride_jax.analysis.tuning import _optimiser as opt

    u = jnp.asarray(problem.initial_position())
    parts, g_u, gnorm, values = opt._evaluate_position(problem._fast_static, problem.data, u)
    g_u = np.asarray(g_u)
    assert float(gnorm) == pytest.approx(np.linalg.norm(g_u), rel=1e-12)
    sig = 1.0 / (1.0 + np.exp(-np.asarray(u)))
    grad = g_u / (np.asarray(problem.data["log_span"]) * sig * (1 - sig))
    x = np.log(np.asarray(values))
    _, base_objective = eager_cost(np.exp(x[:3]), np.exp(x[3:]))
    value = eager_cost(np.exp(x[:3]), np.exp(x[3:]), base_objective)[0]
    assert float(parts.cost) == pytest.approx(value, rel=1e-9)
    h = 1e-4
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        up, down = (eager_cost(np.exp(y[:3]), np.exp(y[3:]), base_objective)[0] for y in (x + e, x - e))
        fd = (up - down) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-6 * abs(value)), (i, grad[i], fd)


def test_the_stop_contact_constraint_is_the_gaussian_tail_of_the_linearised_response(problem):
    lin = tr.linearise(VEHICLE, SUSPENSION, TERRAIN, SPEEDS)
    m = problem.baseline_metrics
    rows = None
    for s, (eq, v) in enumerate(zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS)):
        f, g = scipy_augmented_forcing(eq, TERRAIN, v)  # the equivalent vehicle's covariance, scipy alone
        z = solve_continuous_lyapunov(f, -g)
        rows = np.asarray(tr.suspension_deflection_rows(eq))
        sigma = np.sqrt(np.einsum("oi,ij,oj->o", rows, z, rows))
        mu = np.asarray(lin.mean_deflection[s])
        np.testing.assert_allclose(m.bump_contact[0, s], stats.norm.cdf((mu - CLEARANCE) / sigma), rtol=1e-8)
        np.testing.assert_allclose(m.rebound_contact[0, s], stats.norm.cdf(-(mu + CLEARANCE) / sigma), rtol=1e-8)
    report = problem.constraint_report(m)
    items = [it for it in report.items if it.kind == "bump_stop_contact"]
    assert [it.wheel for it in items] == [0, 1, 2]
    for it in items:
        worst = float(np.max(m.bump_contact[0, :, it.wheel]))
        assert it.value == worst and it.limit == LIMIT and it.margin == pytest.approx(1 - worst / LIMIT)
        assert it.met == (worst <= LIMIT) and it.speed == SPEEDS[int(np.argmax(m.bump_contact[0, :, it.wheel]))]
    assert not report.all_met
    line = report.lines()[0]
    assert line.startswith("VIOLATED wheel 1: bump-stop contact probability") and "<= 0.1" in line


def test_travel_limits_add_the_mean_offset_of_the_linearisation(problem):
    """The metrics carry the linearisation's mean deflection offsets (against ``linearise``), and both
    travel constraints measure the excursion from the static position as mean + z sigma: the
    3-sigma travel |mu| + 3 sigma, the stop travel's bump side mu + 3 sigma + s and rebound side
    3 sigma - mu, with sigma from scipy's Lyapunov solve of each equivalent vehicle."""
    from trackride_jax.analysis.tuning._constraints import Design

    lin = tr.linearise(VEHICLE, SUSPENSION, TERRAIN, SPEEDS)
    m = problem.baseline_metrics
    mu = np.asarray(lin.mean_deflection)  # (S, N): the 1:3 damper jacks the hull down (compressed, 2.6-3.2 cm)
    assert np.all(mu > 0.01)
    np.testing.assert_allclose(m.mean_deflection[0], mu, rtol=1e-9)
    sigma = []
    for eq, v in zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS):
        f, g = scipy_augmented_forcing(eq, TERRAIN, v)
        z = solve_continuous_lyapunov(f, -g)
        rows = np.asarray(tr.suspension_deflection_rows(eq))
        sigma.append(np.sqrt(np.einsum("oi,ij,oj->o", rows, z, rows)))
    sigma = np.array(sigma)
    demand = np.max(np.abs(mu) + 3 * sigma, axis=0)  # per wheel, worst speed
    travel = tr.TravelLimit(0.2, n_wheels=3)
    worst = np.argmax(np.abs(mu) + 3 * sigma, axis=0)
    for i, (it, want) in enumerate(zip(travel.report(m, np.asarray(SPEEDS)), demand)):
        assert it.value == pytest.approx(want, rel=1e-8)
        assert it.offset == pytest.approx(mu[worst[i], i], rel=1e-9)  # the mean the value includes
        line = tr.ConstraintReport((it,), True, ()).lines()[0]
        assert f"|mean| + 3-sigma travel (mean {mu[worst[i], i]:+.3g} m)" in line, line
    design = Design(VEHICLE, jnp.asarray(m.deflection), jnp.asarray(m.load_ratio), jnp.asarray(m.static_load),
                    mean_deflection=jnp.asarray(m.mean_deflection))
    ratio = np.asarray(travel.ratios(travel.arrays(), design)[0])[0]
    np.testing.assert_allclose(ratio, (np.abs(mu) + 3 * sigma) / 0.2, rtol=1e-8)
    stops = tr.StopTravel(0.3, n_wheels=3)
    s_pos = np.asarray(tr.static_equilibrium(VEHICLE).suspension_compression)
    bump, rebound = (np.asarray(r)[0] for r in stops.ratios(stops.arrays(), design))
    np.testing.assert_allclose(bump, (mu + 3 * sigma + s_pos) / 0.3, rtol=1e-8)
    np.testing.assert_allclose(rebound, 1 + (3 * sigma - mu - s_pos) / 0.3, rtol=1e-8)


def curve_with_knee(c_rebound, v_knee_rebound):
    """The tests' suspension (1:3, bump 7.5 kN s/m) with these rebound slopes and knees."""
    c_rebound = np.asarray(c_rebound, dtype=float)
    damper = tr.DamperCurve(c_bump=[7500.0] * 3, c_rebound=c_rebound, v_knee_rebound=v_knee_rebound,
                            c_rebound_blowoff=BLOWOFF * c_rebound)
    return tr.NonlinearSuspension(damper, tr.BumpStop(CLEARANCE, 5e5), tr.ReboundStop(CLEARANCE, 5e5))


def test_a_knee_velocity_is_tuned_through_the_linearisation():
    """``v_knee_rebound`` as a parameter, shared by the wheels, beside ``c_rebound`` per wheel: its value
    maps to the curve's knee within its own bounds [m/s]; the cost at another design equals the
    cost of that curve through the public ``linearise`` and ``rms_hull_accelerations``; the
    gradient of the cost in the knee matches central differences of that eager cost."""
    problem = tr.TuningProblem(VEHICLE, TERRAIN, tu.MissionProfile(np.asarray(SPEEDS)), measure="bounce",
                               suspension=SUSPENSION, parameters=("c_rebound", "v_knee_rebound"),
                               max_stop_contact=LIMIT, penalty_weight=PENALTY, knee_bounds=(0.1, 2.0),
                               parametrisation="grouped", groups=[[0], [1], [2]])
    assert problem.parameter_names[-3:] == ("v_knee_rebound[1]", "v_knee_rebound[2]", "v_knee_rebound[3]")
    assert problem.parameter_units[-1] == "m/s" and problem.parameter_units[0] == "N s/m"
    np.testing.assert_array_equal(problem.lower[-3:], 0.1)
    np.testing.assert_allclose(problem.initial_values[-3:], KNEE)

    def eager(x):  # the cost at log values x = [log c_rebound (3), log knee (3)], baseline-normalised
        c_r, knee = np.exp(x[:3]), np.exp(x[3:])
        lin = tr.linearise(VEHICLE, curve_with_knee(c_r, knee), TERRAIN, SPEEDS)
        bounce = [float(tr.rms_hull_accelerations(eq, TERRAIN, v).bounce)
                  for eq, v in zip(tr.unstack_vehicles(lin.equivalent_vehicle), SPEEDS)]
        p = np.concatenate([np.asarray(lin.bump_contact_probability), np.asarray(lin.rebound_contact_probability)])
        return np.mean(np.square(bounce)), PENALTY * float(np.sum(np.maximum(p / LIMIT - 1 + MARGIN, 0.0) ** 2))

    base = eager(np.log(problem.initial_values))[0]
    values = np.array([20000.0, 25000.0, 18000.0, 0.3, 0.8, 0.25])
    susp = jax.device_get(problem.suspension_from_values(values))
    np.testing.assert_array_equal(susp.damper.v_knee_rebound, values[3:])
    objective, penalty = eager(np.log(values))
    got = problem.evaluate(problem.vehicle_from_values(values), susp).cost
    assert got == pytest.approx(objective / base + penalty, rel=1e-9)
    value, grad = problem.objective_log_and_grad(np.log(values))  # d cost / d log values
    assert float(value) == pytest.approx(got, rel=1e-12)
    h = 1e-4
    for i in (3, 4, 5):
        e = np.zeros(6)
        e[i] = h
        up, down = (eager(np.log(values) + d) for d in (e, -e))
        fd = ((up[0] / base + up[1]) - (down[0] / base + down[1])) / (2 * h)
        assert float(grad[i]) == pytest.approx(fd, rel=1e-5, abs=1e-7), (i, float(grad[i]), fd)


def test_the_stop_contact_limit_and_the_parameters_are_refused_by_name():
    with pytest.raises(tr.InvalidParameterError, match="max_stop_contact needs a nonlinear suspension"):
        tu.TuningProblem(VEHICLE, TERRAIN, SPEEDS, max_stop_contact=0.05)
    with pytest.raises(tr.InvalidParameterError, match=r"max_stop_contact must lie in \(0, 1\)"):
        tr.StopContactLimit(1.5)
    with pytest.raises(tr.InvalidParameterError, match="max_stop_contact needs a bump or rebound stop"):
        tu.TuningProblem(VEHICLE, TERRAIN, SPEEDS, suspension=tr.NonlinearSuspension(SUSPENSION.damper),
                         max_stop_contact=0.05)
    with pytest.raises(tr.InvalidParameterError, match="c_bump_blowoff is tuned but v_knee_bump is infinite"):
        tu.TuningProblem(VEHICLE, TERRAIN, SPEEDS, suspension=SUSPENSION, parameters=("c_bump", "c_bump_blowoff"))
    with pytest.raises(tr.InvalidParameterError, match="need suspension=NonlinearSuspension"):
        tu.TuningProblem(VEHICLE, TERRAIN, SPEEDS, parameters=("k_s", "c_bump"))
    with pytest.raises(tr.InvalidParameterError, match="pareto_curve takes a problem with a linear damper"):
        tu.pareto_curve(damper_problem(VEHICLE, SUSPENSION, TERRAIN, SPEEDS), "travel", [0.2, 0.3])


def test_tune_damper_lowers_the_cost_into_the_contact_limit():
    out = tr.tune_damper(VEHICLE, SUSPENSION, TERRAIN, SPEEDS, steps=8, learning_rate=0.1,
                         max_contact_probability=LIMIT, penalty=PENALTY)
    assert out.loss.shape == (9,) and out.max_contact_probability[0] > LIMIT  # the start violates the limit ...
    assert out.result.cost < min(1.0, 0.5 * out.loss[0])  # below the start, and below its comfort alone
    # ... the tuned curve meets it, by the public linearisation of the returned curve
    p = max(np.max(out.linearisation.bump_contact_probability), np.max(out.linearisation.rebound_contact_probability))
    assert float(p) <= LIMIT and out.result.constraints.all_met
    assert float(p) == pytest.approx(out.max_contact_probability[out.result.best_step], rel=1e-9)
    d = out.suspension.damper
    np.testing.assert_allclose(d.c_rebound_blowoff, BLOWOFF * np.asarray(d.c_rebound), rtol=1e-14)  # not stale
    np.testing.assert_array_equal(d.c_bump_blowoff, d.c_bump)  # no bump knee: the default blow-off, the slope
    assert np.all(np.asarray(d.v_knee_rebound) == KNEE)


def captured_argv(vfile, out, lo, hi, steps=4):
    """``trackride tune`` on the tests' problem: the bounce measure, the slopes, tune_damper's bounds."""
    return ["tune", "--vehicle", str(vfile), "--speeds", "4,10", "--sigma2", "0.0025", "--measure", "bounce",
            "--parameters", "c_bump,c_rebound", "--c-bounds", f"{lo!r},{hi!r}", "--min-hull-frequency", "0",
            "--max-stop-contact", str(LIMIT), "--optimizer", "adam", "--steps", str(steps), "--out", str(out), "--quiet"]


def test_cli_tunes_the_damper_curve_of_a_vehicle_file_and_writes_it_back(tmp_path, capsys, problem):
    from trackride_jax.cli import _tune as ct
    from trackride_jax.cli import main

    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, VEHICLE, name="three wheels, 1:3 damper", suspension=SUSPENSION)
    out = tmp_path / "run"
    lo, hi = problem.c_bounds  # tune_damper's bounds: the same compiled step as the test above
    rc = main(captured_argv(vfile, out, lo, hi))
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "not used here" not in captured.err  # the command reads the table itself
    assert "damper curve" in captured.out and "bump-stop contact probability" in captured.out
    for name in ct.FILES:
        assert (out / name).stat().st_size > 0, name
    # the tuned file carries the tuned [suspension] table: it reads back, its design costs what the history says
    tuned = tio.load_suspension(out / "tuned_vehicle.toml")
    vehicle = tio.load_vehicle(out / "tuned_vehicle.toml")
    ckpt = json.loads((out / "checkpoint.json").read_text())
    np.testing.assert_array_equal(np.concatenate([tuned.damper.c_bump, tuned.damper.c_rebound]), ckpt["values"])
    ratio = np.asarray(tuned.damper.c_rebound) / np.asarray(tuned.damper.c_bump)  # the range the docs validate: 1-4
    assert ("outside the 1 to 4" in captured.out) == bool(np.any((ratio > 4) | (ratio < 1))), (ratio, captured.out)
    np.testing.assert_allclose(tuned.damper.c_rebound_blowoff, BLOWOFF * np.asarray(tuned.damper.c_rebound),
                               rtol=1e-14)
    np.testing.assert_allclose(vehicle.c_s, 0.5 * (np.asarray(tuned.damper.c_bump) + tuned.damper.c_rebound),
                               rtol=1e-15)  # the linear part: the curve's mean low-speed slope
    np.testing.assert_array_equal(vehicle.k_s, VEHICLE.k_s)
    rows = list(csv.reader(csv_lines(out / "history.csv")))
    rows_header = rows[0]
    assert rows_header[-1] == "max_stop_contact"
    history = np.array(rows[1:], dtype=float)
    again = tu.TuningProblem(VEHICLE, TERRAIN, SPEEDS, measure="bounce", suspension=SUSPENSION,
                             parameters=("c_bump", "c_rebound"), max_stop_contact=LIMIT, c_bounds=(lo, hi))
    m = again.evaluate(vehicle, tuned)
    assert m.cost == pytest.approx(history[:, 1].min(), rel=1e-10)
    assert float(max(m.bump_contact.max(), m.rebound_contact.max())) == pytest.approx(
        history[np.argmin(history[:, 1]), -1], rel=1e-10)
    header = next(csv.reader(csv_lines(out / "metrics.csv")))
    assert header[-3:] == ["baseline_max_stop_contact", "tuned_max_stop_contact", "terrain_model"]
    back = tio.load_suspension(out / "checkpoint_vehicle.toml")
    np.testing.assert_array_equal(back.damper.c_bump, tuned.damper.c_bump)
    # --resume continues the damper-curve run (the checkpoint's settings carry the baseline curve)
    assert main(captured_argv(vfile, out, lo, hi, steps=6) + ["--resume"]) == 0, capsys.readouterr().err
    rows = list(csv.reader(csv_lines(out / "history.csv")))
    assert rows[0] == rows_header and [int(r[0]) for r in rows[1:]] == list(range(7))
    np.testing.assert_array_equal(np.array(rows[1:5], dtype=float), history[:4])  # the first run's steps 0-3 kept


def test_cli_damper_flags_are_refused_where_they_do_not_apply(tmp_path, capsys):
    from trackride_jax.cli import main

    plain = tmp_path / "plain.toml"
    tio.save_vehicle(plain, VEHICLE)
    assert main(["tune", "--vehicle", str(plain), "--damper", "curve", "--steps", "0", "--out",
                 str(tmp_path / "a")]) == 2
    assert "--damper curve needs a --vehicle file with a [suspension] table" in capsys.readouterr().err
    assert main(["tune", "--vehicle", str(plain), "--max-stop-contact", "0.05", "--steps", "0", "--out",
                 str(tmp_path / "b")]) == 2
    assert "--max-stop-contact needs --damper curve" in capsys.readouterr().err
    table = tmp_path / "table.toml"
    tio.save_vehicle(table, VEHICLE, suspension=SUSPENSION)
    assert main(["tune", "--vehicle", str(table), "--c-s", "9000", "--steps", "0", "--out", str(tmp_path / "c")]) == 2
    assert "--c-s 9000 sets a linear damper" in capsys.readouterr().err


def test_linear_problem_tunes_a_subset_of_its_fields():
    p = tu.TuningProblem(VEHICLE, TERRAIN, (3.0, 8.0, 14.0), parameters=("c_s",), travel_limit=0.33)
    assert p.parameter_names == ("c_s[1]", "c_s[2]", "c_s[3]")
    design = p.vehicle_from_values([1e4, 2e4, 3e4])
    np.testing.assert_array_equal(design.k_s, VEHICLE.k_s)
    np.testing.assert_array_equal(design.c_s, [1e4, 2e4, 3e4])
    assert jnp.asarray(p.initial_values).shape == (3,)
